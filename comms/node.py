"""Process shell of the air-to-air channel (``python -m comms.node``).

In the CHANNEL phase of tick k it reads every vehicle's truth of tick k and
every companion's ``radio/tx`` of tick k-1 (what it transmitted after
deciding), and publishes to each receiver's ``radio/rx``, per linked
neighbour in sysid order: a LINK_RSSI report, then the neighbour's frames that
got through; then LINK_REMOTE_RSSI, per neighbour whose frames got through: the
RSSI at which that neighbour received this vehicle this tick, as a telemetry
radio returns it (RADIO_STATUS.remrssi); then ADSB_VEHICLE for the traffic
within ``onboard.sense_m``. It
also publishes the true link table on ``<prefix>/links`` for the recorder.
Only links of the scenario topology exist.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Mapping

import numpy as np

from comms import params, streams
from comms.channel import Channel, VehicleTruth
from comms.codec import DecodeStats, Encoder, decode, scan
from comms.dialect import swarmlink as mav
from comms.geo import home_of
from comms.keys import COMMS_NODE, Keys, companion_node, vehicle_node
from comms.lockstep import MASTER_NODE, Phase
from comms.params import CHANNEL_SYSID
from comms.scenario import Scenario
from comms.shell import node_main
from comms.traffic import sensed_pairs
from comms.truth import decode_truth
from comms.units import cm_s, compass_cdeg, deg_e7, mm, param_text, usec

log = logging.getLogger(__name__)


def truths_from(payloads: Mapping[int, bytes], stats: DecodeStats) -> dict[int, VehicleTruth]:
    out: dict[int, VehicleTruth] = {}
    for sysid, payload in sorted(payloads.items()):
        truth = decode_truth(payload, stats)
        if truth is not None:
            b = truth.body
            out[sysid] = VehicleTruth(sysid, (b.x_m, b.y_m, b.z_m), b.heading_rad,
                                      {p.peer_sysid: p.heading_rad for p in truth.plates},
                                      b.speed_mps)
    return out


class CommsNode:
    phases = frozenset({Phase.CHANNEL})

    def __init__(self, scn: Scenario, keys: Keys) -> None:
        self.scn = scn
        self.keys = keys
        self.name = COMMS_NODE
        self.channel = Channel(scn)
        self.rng = streams.stream(scn.run.seed, 0, streams.CHANNEL)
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
        truths = truths_from({s: inputs.get(keys.truth(s), b"") for s in self.scn.sysids},
                             self.stats)
        # a radio forwards bytes: the frames are only delimited and checked, not decoded
        sent = {s: [raw for _id, raw in scan(inputs.get(keys.radio_tx(s), b""), self.stats)]
                for s in self.scn.sysids}
        table, masks = self.channel.step(truths, {s: len(f) for s, f in sent.items()}, self.rng)
        us = usec(t_s)
        per_rx: dict[int, list[bytes]] = {s: [] for s in self.scn.sysids}
        remote: dict[int, list[bytes]] = {s: [] for s in self.scn.sysids}
        for k in range(self.channel.n):
            if not table.active[k]:
                continue
            t, r = int(table.tx[k]), int(table.rx[k])
            per_rx[r].append(self.encoder.frame(
                mav.MAVLink_link_rssi_message, us, float(table.rssi_dbm[k]), t,
                self.antenna_id.get((r, t), 0), min(255, int(table.delivered[k])),
                min(255, int(table.dropped[k]))))
            per_rx[r].extend(f for f, ok in zip(sent[t], masks[k], strict=True) if ok)
            # the receiver's radio returns what it measured in its own frames: it reaches
            # the transmitter when the reverse link delivered one this tick
            if table.delivered[self.channel.rev[k]] > 0:
                remote[t].append(self.encoder.frame(
                    mav.MAVLink_link_remote_rssi_message, us, float(table.rssi_dbm[k]), r,
                    self.antenna_id.get((t, r), 0)))
        for s in self.scn.sysids:
            per_rx[s].extend(remote[s])
        self._traffic(truths, per_rx, us)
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

    def _traffic(self, truths: dict[int, VehicleTruth], per_rx: dict[int, list[bytes]],
                 us: int) -> None:
        """ADSB_VEHICLE reports of every vehicle within the sensing range of each receiver."""
        box = self.scn.world.airspace.torus_m
        flags = (mav.ADSB_FLAGS_VALID_COORDS | mav.ADSB_FLAGS_VALID_ALTITUDE
                 | mav.ADSB_FLAGS_VALID_HEADING | mav.ADSB_FLAGS_SIMULATED)
        ids = list(truths)
        xy = np.array([truths[s].xyz_m[:2] for s in ids]).reshape(-1, 2)
        adsb: dict[int, bytes] = {}  # one report per sensed vehicle, built once
        for i, j in zip(*sensed_pairs(xy, self.scn.onboard.sense_m, box), strict=True):
            s = ids[j]
            if s not in adsb:
                ts = truths[s]
                lat, lon, alt = self.home.to_geodetic(*ts.xyz_m)
                hdg = compass_cdeg(ts.heading_rad)
                adsb[s] = self.encoder.pack(mav.MAVLink_adsb_vehicle_message(
                    s, deg_e7(lat), deg_e7(lon), mav.ADSB_ALTITUDE_TYPE_GEOMETRIC, mm(alt), hdg,
                    min(65535, cm_s(ts.speed_mps)), 0,
                    f"UAV{s}".encode(), mav.ADSB_EMITTER_TYPE_UAV, 1, flags, 0))
            per_rx[ids[i]].append(adsb[s])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="swarmlink air-to-air channel")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--bus", required=True)
    args = parser.parse_args(argv)
    return node_main(args.scenario, args.bus, CommsNode)


if __name__ == "__main__":
    raise SystemExit(main())
