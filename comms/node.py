"""Process shell of the air-to-air channel (``python -m comms.node``).

In the CHANNEL phase of tick k it reads every vehicle's truth of tick k and
every companion's ``radio/tx`` of tick k-1 (what it transmitted after
deciding), steps the channel's model (`comms.channel`: every link's RSSI and
which frames get through), and publishes to each receiver's ``radio/rx`` what
its radio delivered (`comms.channel_wire`: LINK_RSSI, the delivered frames,
LINK_REMOTE_RSSI, ADSB_VEHICLE), and the true link table on ``<prefix>/links``
for the recorder. Scripted PARAM_SETs on ``<prefix>/channel/rx`` change the
channel's environment, blockage and antenna losses (`comms.params`). Only links of
the scenario topology exist.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Mapping

from comms import channel_wire, params, random_streams
from comms.channel import Channel
from comms.codec import DecodeStats, Encoder, decode, scan
from comms.dialect import swarmlink as mav
from comms.geo import home_of
from comms.keys import COMMS_NODE, Keys, companion_node, vehicle_node
from comms.lockstep import MASTER_NODE, Phase
from comms.params import CHANNEL_SYSID
from comms.process import node_main
from comms.scenario import Scenario
from comms.units import param_text

log = logging.getLogger(__name__)


class CommsNode:
    phases = frozenset({Phase.CHANNEL})

    def __init__(self, scn: Scenario, keys: Keys) -> None:
        self.scn = scn
        self.keys = keys
        self.name = COMMS_NODE
        self.channel = Channel(scn)
        self.rng = random_streams.stream(scn.run.seed, 0, random_streams.CHANNEL)
        self.inputs = {}
        for s in scn.sysids:
            self.inputs[keys.truth(s)] = (vehicle_node(s), Phase.SENSE)
            self.inputs[keys.radio_tx(s)] = (companion_node(s), Phase.DECIDE)
        self.inputs[keys.channel_rx] = (MASTER_NODE, None)  # unstamped: scripted changes
        self.outputs = {Phase.CHANNEL: tuple(keys.radio_rx(s) for s in scn.sysids)
                        + (keys.links,)}
        self.encoder = Encoder(CHANNEL_SYSID, mav.MAV_COMP_ID_TELEMETRY_RADIO)
        self.stats = DecodeStats()
        self.home = home_of(scn.world)
        self.antenna_id = {(v.sysid, m.peer): i + 1 for v in scn.vehicles
                           for i, m in enumerate(v.antennas)}

    def step(self, tick: int, phase: Phase, t_s: float,
             inputs: Mapping[str, bytes]) -> dict[str, bytes]:
        keys = self.keys
        for msg in decode(inputs.get(keys.channel_rx, b""), self.stats):
            self._control(msg)
        truths = channel_wire.truths_from(
            {s: inputs.get(keys.truth(s), b"") for s in self.scn.sysids}, self.stats)
        # a radio forwards bytes: the frames are only delimited and checked, not decoded
        sent = {s: [raw for _id, raw in scan(inputs.get(keys.radio_tx(s), b""), self.stats)]
                for s in self.scn.sysids}
        table, masks = self.channel.step(truths, {s: len(f) for s, f in sent.items()}, self.rng)
        per_rx = channel_wire.deliveries(table, sent, masks, self.channel.rev, self.antenna_id,
                                         self.encoder, t_s, self.scn.sysids)
        for rx, frame in channel_wire.traffic_reports(truths, self.scn.onboard.sense_m,
                                                      self.scn.world.airspace.torus_m,
                                                      self.home, self.encoder):
            per_rx[rx].append(frame)
        out = {keys.radio_rx(s): b"".join(per_rx[s]) for s in self.scn.sysids}
        out[keys.links] = table.to_bytes()
        return out

    def _control(self, msg) -> None:
        """PARAM_SET addressed to the channel (`comms.params`)."""
        if msg.get_type() != "PARAM_SET" or msg.target_system not in (0, CHANNEL_SYSID):
            return
        name = param_text(msg.param_id)
        change = params.parse(name, msg.param_value)
        if change is None:
            log.warning("channel: unknown parameter %r", name)
        elif isinstance(change, params.BlockageSet):
            if change.index < len(self.channel.zones):
                self.channel.set_blockage(change.index, change.enabled)
        elif isinstance(change, params.AntennaLossSet):
            if not self.channel.set_antenna_loss(change.sysid, change.peer, change.loss_db):
                log.warning("channel: no link %d-%d for %s", change.sysid, change.peer, name)
        elif change.sysid not in self.scn.sysids:
            log.warning("channel: no vehicle %d for %s", change.sysid, name)
        else:
            self.channel.set_environment(change.sysid, **{change.field: change.value})
            log.info("channel: %s = %g", name, change.value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="swarmlink air-to-air channel")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--bus", required=True)
    args = parser.parse_args(argv)
    return node_main(args.scenario, args.bus, CommsNode)


if __name__ == "__main__":
    raise SystemExit(main())
