"""Process shell of the air-to-air channel (``python -m comms.node``).

In the CHANNEL phase of tick k it reads every vehicle's truth of tick k and
every companion's ``radio/tx`` of tick k-1 (what it transmitted after
deciding), and publishes to each receiver's ``radio/rx``, per linked
neighbour in sysid order: a LINK_RSSI report, then the neighbour's frames that
got through; then ADSB_VEHICLE for the traffic within ``onboard.sense_m``. It
also publishes the true link table on ``<prefix>/links`` for the recorder.
Only links of the scenario topology exist.
"""

from __future__ import annotations

import argparse
import logging
import math
import re
from collections.abc import Mapping

from comms import streams
from comms.angles import enu_rad_to_compass_deg
from comms.channel import Channel, VehicleTruth
from comms.codec import DecodeStats, Encoder, decode, frames
from comms.dialect import swarmlink as mav
from comms.geo import Home
from comms.geometry import torus_delta
from comms.keys import COMMS_NODE, Keys, companion_node, vehicle_node
from comms.lockstep import MASTER_NODE, Phase, serve
from comms.scenario import Scenario
from comms.truth import decode_truth

log = logging.getLogger(__name__)

#: the channel's own MAVLink identity (a radio modem component of system 0 is not allowed)
CHANNEL_SYSID = 250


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
        self.home = Home(scn.world.home_lat_deg, scn.world.home_lon_deg, scn.world.home_alt_m)
        self.antenna_id = {(v.sysid, m.peer): i + 1 for v in scn.vehicles
                           for i, m in enumerate(v.antennas)}

    def step(self, tick: int, phase: Phase, t_s: float,
             inputs: Mapping[str, bytes]) -> dict[str, bytes]:
        keys = self.keys
        for msg in decode(inputs.get(keys.channel_rx, b""), self.stats):
            self._control(msg)
        truths = truths_from({s: inputs.get(keys.truth(s), b"") for s in self.scn.sysids},
                             self.stats)
        sent = {s: [raw for _msg, raw in frames(inputs.get(keys.radio_tx(s), b""), self.stats)]
                for s in self.scn.sysids}
        table, masks = self.channel.step(truths, {s: len(f) for s, f in sent.items()}, self.rng)
        us = int(round(t_s * 1e6))
        per_rx: dict[int, list[bytes]] = {s: [] for s in self.scn.sysids}
        for k in range(self.channel.n):
            if not table.active[k]:
                continue
            t, r = int(table.tx[k]), int(table.rx[k])
            report = mav.MAVLink_link_rssi_message(
                us, float(table.rssi_dbm[k]), t, self.antenna_id.get((r, t), 0),
                min(255, int(table.delivered[k])), min(255, int(table.dropped[k])))
            per_rx[r].append(self.encoder.pack(report))
            per_rx[r].extend(f for f, ok in zip(sent[t], masks[k], strict=True) if ok)
        self._traffic(truths, per_rx, us)
        out = {keys.radio_rx(s): b"".join(per_rx[s]) for s in self.scn.sysids}
        out[keys.links] = table.to_bytes()
        return out

    def _control(self, msg) -> None:
        """PARAM_SET addressed to the channel: ENV<sysid>_SHIFT / _GMAX / _GMIN, BLOCK<i>_ON."""
        if msg.get_type() != "PARAM_SET" or msg.target_system not in (0, CHANNEL_SYSID):
            return
        name = msg.param_id.split("\x00", 1)[0] if isinstance(msg.param_id, str) else \
            msg.param_id.decode(errors="replace").split("\x00", 1)[0]
        value = float(msg.param_value)
        match = re.fullmatch(r"ENV(\d+)_(SHIFT|GMAX|GMIN)|BLOCK(\d+)_ON", name)
        if match is None:
            log.warning("channel: unknown parameter %r", name)
            return
        if match.group(3) is not None:
            index = int(match.group(3))
            if index < len(self.channel.zones):
                self.channel.set_blockage(index, value >= 0.5)
            return
        sysid, what = int(match.group(1)), match.group(2)
        if sysid not in self.scn.sysids:
            log.warning("channel: no vehicle %d for %s", sysid, name)
            return
        field = {"SHIFT": "shift_deg", "GMAX": "gain_max_dbi", "GMIN": "gain_min_dbi"}[what]
        self.channel.set_environment(sysid, **{field: value})
        log.info("channel: %s = %g", name, value)

    def _traffic(self, truths: dict[int, VehicleTruth], per_rx: dict[int, list[bytes]],
                 us: int) -> None:
        """ADSB_VEHICLE reports of every vehicle within the sensing range of each receiver."""
        sense = self.scn.onboard.sense_m
        box = self.scn.world.airspace.size_m if self.scn.world.airspace.kind == "torus" else None
        flags = (mav.ADSB_FLAGS_VALID_COORDS | mav.ADSB_FLAGS_VALID_ALTITUDE
                 | mav.ADSB_FLAGS_VALID_HEADING | mav.ADSB_FLAGS_SIMULATED)
        for r, tr in truths.items():
            for s, ts in truths.items():
                if s == r:
                    continue
                dx, dy = ts.xyz_m[0] - tr.xyz_m[0], ts.xyz_m[1] - tr.xyz_m[1]
                dx, dy = torus_delta(dx, box), torus_delta(dy, box)  # cyclic in a torus
                if math.hypot(dx, dy) > sense:
                    continue
                lat, lon, alt = self.home.to_geodetic(*ts.xyz_m)
                hdg = int(round(enu_rad_to_compass_deg(ts.heading_rad) * 100.0)) % 36000
                per_rx[r].append(self.encoder.pack(mav.MAVLink_adsb_vehicle_message(
                    s, int(round(lat * 1e7)), int(round(lon * 1e7)),
                    mav.ADSB_ALTITUDE_TYPE_GEOMETRIC, int(round(alt * 1000.0)), hdg,
                    min(65535, int(round(ts.speed_mps * 100.0))), 0,
                    f"UAV{s}".encode(), mav.ADSB_EMITTER_TYPE_UAV, 1, flags, 0)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="swarmlink air-to-air channel")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--bus", required=True)
    args = parser.parse_args(argv)
    return serve(args.scenario, args.bus, CommsNode)


if __name__ == "__main__":
    raise SystemExit(main())
