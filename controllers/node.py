"""Process shell of one companion computer (``python -m controllers.node``).

First version: it sees only what a real UAV would (its own flight
controller's telemetry on ``fc/tx`` and what the channel delivered on
``radio/rx``), relays its own GPS report and heartbeat over the air every
tick, and keeps, per neighbour, the last GPS report and RSSI that reached it.
The `fixed` antenna controller leaves the plates where the scenario put them,
so it sends no commands yet; the estimators and controllers plug in here.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field

from comms import streams
from comms.codec import MAV_COMP_ID_ONBOARD_COMPUTER, DecodeStats, Encoder, frames
from comms.dialect import swarmlink as mav
from comms.geo import Home
from comms.keys import COMMS_NODE, Keys, companion_node, vehicle_node
from comms.lockstep import Phase, serve
from comms.scenario import Scenario
from comms.signing import Signer, parse_key
from controllers.sense_avoid import Command, SenseAndAvoid

log = logging.getLogger(__name__)

#: own telemetry relayed to the neighbours over the directional link
RELAYED = ("GPS_RAW_INT", "GLOBAL_POSITION_INT")


@dataclass
class Neighbour:
    """What this UAV knows of one neighbour, from the air only."""

    gps_reports: int = 0
    last_gps: object | None = None  # GPS_RAW_INT as received
    last_gps_tick: int | None = None
    rssi_dbm: float | None = None
    rssi_reports: int = 0
    frames: int = 0


@dataclass
class CompanionState:
    ticks: int = 0
    own_gps: object | None = None
    neighbours: dict[int, Neighbour] = field(default_factory=dict)


class CompanionNode:
    phases = frozenset({Phase.DECIDE})

    def __init__(self, scn: Scenario, sysid: int, keys: Keys) -> None:
        self.scn = scn
        self.sysid = sysid
        self.keys = keys
        self.name = companion_node(sysid)
        self.inputs = {keys.fc_tx(sysid): (vehicle_node(sysid), Phase.SENSE),
                       keys.radio_rx(sysid): (COMMS_NODE, Phase.CHANNEL)}
        self.outputs = {Phase.DECIDE: (keys.fc_rx(sysid), keys.radio_tx(sysid),
                                       keys.onboard(sysid))}
        self.encoder = Encoder(sysid, MAV_COMP_ID_ONBOARD_COMPUTER)
        self.stats = DecodeStats()
        self.state = CompanionState()
        self.heartbeat_every = max(1, int(round(1.0 / scn.run.dt_s)))
        self.home = Home(scn.world.home_lat_deg, scn.world.home_lon_deg, scn.world.home_alt_m)
        self.rng = streams.stream(scn.run.seed, sysid, streams.ONBOARD)
        self.own_xy: tuple[float, float] | None = None
        self.acks = {"accepted": 0, "refused": 0}
        if scn.onboard.antenna_controller != "fixed" and any(v.antennas for v in scn.vehicles):
            # not built yet (issue: antenna control); said once per companion, never hidden
            log.warning("antenna_controller %r is not implemented yet: the plates stay where "
                        "the scenario puts them (as 'fixed')", scn.onboard.antenna_controller)
        # the companion holds the key too: its commands must pass the vehicle's check
        self.signer = Signer(parse_key(scn.gcs.signing_key), link_id=1) \
            if scn.gcs.signing_key else None
        self.avoid = None
        if scn.onboard.avoidance != "none":
            mob = scn.vehicle(sysid).mobility
            speed = mob.speed_mps if mob.model == "random_direction" else mob.speed_max_mps
            box = scn.world.airspace.size_m if scn.world.airspace.kind == "torus" else None
            self.avoid = SenseAndAvoid(scn.onboard.avoidance, scn.onboard.sense_m, speed, box)

    def step(self, tick: int, phase: Phase, t_s: float,
             inputs: Mapping[str, bytes]) -> dict[str, bytes]:
        st = self.state
        relay: list[bytes] = []
        for msg, raw in frames(inputs.get(self.keys.fc_tx(self.sysid), b""), self.stats):
            if msg.get_srcSystem() != self.sysid:
                continue
            kind = msg.get_type()
            if kind in RELAYED:
                relay.append(raw)
                if kind == "GPS_RAW_INT":
                    st.own_gps = msg
            if kind == "GLOBAL_POSITION_INT":
                x, y, _z = self.home.to_enu(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
                self.own_xy = (x, y)
            elif kind == "COMMAND_ACK":
                ok = msg.result == mav.MAV_RESULT_ACCEPTED
                self.acks["accepted" if ok else "refused"] += 1
                if not ok:
                    log.warning("command %d refused by the flight controller: result %d",
                                msg.command, msg.result)
        traffic: dict[int, tuple[float, float]] = {}
        for msg, _raw in frames(inputs.get(self.keys.radio_rx(self.sysid), b""), self.stats):
            kind = msg.get_type()
            if kind == "ADSB_VEHICLE":
                x, y, _z = self.home.to_enu(msg.lat * 1e-7, msg.lon * 1e-7, msg.altitude * 1e-3)
                traffic[msg.ICAO_address] = (x, y)
                continue
            if kind == "LINK_RSSI":
                nb = st.neighbours.setdefault(msg.peer_sysid, Neighbour())
                nb.rssi_dbm = msg.rssi_dbm
                nb.rssi_reports += 1
                continue
            src = msg.get_srcSystem()
            if src == self.sysid:
                continue
            nb = st.neighbours.setdefault(src, Neighbour())
            nb.frames += 1
            if kind == "GPS_RAW_INT" and msg.fix_type >= mav.GPS_FIX_TYPE_2D_FIX:
                nb.gps_reports += 1
                nb.last_gps = msg
                nb.last_gps_tick = tick
        if tick % self.heartbeat_every == 0:
            relay.insert(0, self.encoder.pack(mav.MAVLink_heartbeat_message(
                mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                mav.MAV_STATE_ACTIVE, 3)))
        commands, onboard = self._avoidance(t_s, traffic)
        st.ticks += 1
        return {self.keys.fc_rx(self.sysid): b"".join(commands),
                self.keys.radio_tx(self.sysid): b"".join(relay),
                self.keys.onboard(self.sysid): b"".join(onboard)}

    def _avoidance(self, t_s: float, traffic) -> tuple[list[bytes], list[bytes]]:
        """Run the sense-and-avoid protocol; the commands for the FC and the onboard report."""
        if self.avoid is None or self.own_xy is None:
            return [], []
        cmd, _event = self.avoid.update(self.own_xy, traffic, self.rng)
        out = [] if cmd is None else [self.encoder.pack(self._mavlink(cmd, t_s))]
        if self.signer is not None:
            out = [self.signer.sign(f) for f in out]
        report = mav.MAVLink_named_value_int_message(int(round(t_s * 1000)) & 0xFFFFFFFF,
                                                     b"avoid", self.avoid.action)
        return out, [self.encoder.pack(report)]

    def _mavlink(self, cmd: Command, t_s: float):
        if cmd.kind in ("hold", "resume"):
            return mav.MAVLink_command_long_message(
                self.sysid, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0,
                0.0 if cmd.kind == "hold" else 1.0, 0, 0, 0, 0, 0, 0)
        mask = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
                | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE | mav.POSITION_TARGET_TYPEMASK_AX_IGNORE
                | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                | mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        return mav.MAVLink_set_position_target_local_ned_message(
            int(round(t_s * 1000)) & 0xFFFFFFFF, self.sysid, mav.MAV_COMP_ID_AUTOPILOT1,
            mav.MAV_FRAME_LOCAL_NED, mask, 0.0, 0.0, 0.0, cmd.vy_north_mps, cmd.vx_east_mps, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0)

    def summary(self) -> str:
        parts = [f"{peer}: {nb.gps_reports} GPS reports, {nb.frames} frames, last RSSI "
                 f"{nb.rssi_dbm if nb.rssi_dbm is None else round(nb.rssi_dbm, 1)} dBm"
                 for peer, nb in sorted(self.state.neighbours.items())]
        return (f"{self.name} after {self.state.ticks} ticks: " + ("; ".join(parts) or "none")
                + f"; commands acked {self.acks['accepted']}, refused {self.acks['refused']}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="swarmlink companion computer")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--sysid", type=int, required=True)
    parser.add_argument("--bus", required=True)
    args = parser.parse_args(argv)
    return serve(args.scenario, args.bus,
                 lambda scn, keys: CompanionNode(scn, args.sysid, keys),
                 after=lambda node: log.info("%s", node.summary()))


if __name__ == "__main__":
    raise SystemExit(main())
