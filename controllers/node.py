"""Process shell of one companion computer (``python -m controllers.node``).

It sees only what a real UAV would (its own flight controller's telemetry on
``fc/tx`` and what the channel delivered on ``radio/rx``), relays its own GPS
report and heartbeat over the air every tick, runs the onboard estimators
(`estimators.onboard`: own-state UKF, one UKF+MPCM and intention estimator per
neighbour) and publishes their estimates on its ``onboard`` key as
SWARM_ESTIMATE / SWARM_INTENTION, points its antennas (`controllers.antenna`:
mpcm_pi, gps_align or fixed) over the gimbal protocol and counts the ACKs, and
runs sense-and-avoid when the scenario asks for it.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from comms import streams
from comms.angles import enu_rad_to_compass_deg, ned_yaw_to_enu_rad
from comms.codec import MAV_COMP_ID_ONBOARD_COMPUTER, DecodeStats, Encoder, frames
from comms.dialect import swarmlink as mav
from comms.geo import Home
from comms.keys import COMMS_NODE, Keys, companion_node, vehicle_node
from comms.lockstep import Phase, serve
from comms.scenario import Scenario
from comms.signing import Signer, parse_key
from controllers.antenna import AntennaControl
from controllers.sense_avoid import Command, SenseAndAvoid
from estimators.onboard import ESTIMATOR_CODES, OnboardEstimators, OwnInputs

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
        # the companion holds the key too: its commands must pass the vehicle's check
        self.signer = Signer(parse_key(scn.gcs.signing_key), link_id=1) \
            if scn.gcs.signing_key else None
        self.avoid = None
        if scn.onboard.avoidance != "none":
            mob = scn.vehicle(sysid).mobility
            speed = mob.speed_mps if mob.model == "random_direction" else mob.speed_max_mps
            box = scn.world.airspace.size_m if scn.world.airspace.kind == "torus" else None
            self.avoid = SenseAndAvoid(scn.onboard.avoidance, scn.onboard.sense_m, speed, box)
        self.estimators = OnboardEstimators(scn, sysid)
        self.antennas = AntennaControl(scn, sysid, self.estimators)
        self.gimbal = {"sent": 0, "accepted": 0, "refused": 0}
        self._unacked_warned = False
        self.plate_peer = {i + 1: m.peer for i, m in enumerate(scn.vehicle(sysid).antennas)}

    def step(self, tick: int, phase: Phase, t_s: float,
             inputs: Mapping[str, bytes]) -> dict[str, bytes]:
        st = self.state
        relay: list[bytes] = []
        own = _OwnTelemetry()
        for msg, raw in frames(inputs.get(self.keys.fc_tx(self.sysid), b""), self.stats):
            if msg.get_srcSystem() != self.sysid:
                continue
            kind = msg.get_type()
            if kind in RELAYED:
                relay.append(raw)
                if kind == "GPS_RAW_INT":
                    st.own_gps = msg
            own.add(msg, self.home, self.plate_peer)
            if kind == "GLOBAL_POSITION_INT":
                x, y, _z = self.home.to_enu(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
                self.own_xy = (x, y)
            elif kind == "COMMAND_ACK":
                ok = msg.result == mav.MAV_RESULT_ACCEPTED
                self.acks["accepted" if ok else "refused"] += 1
                if msg.command == mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:
                    self.gimbal["accepted" if ok else "refused"] += 1
                if not ok:
                    log.warning("command %d refused by the flight controller: result %d",
                                msg.command, msg.result)
        self.estimators.own_step(own.inputs(t_s))
        traffic: dict[int, tuple[float, float]] = {}
        heard: dict[int, _Heard] = {}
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
                heard.setdefault(msg.peer_sysid, _Heard()).rssi_dbm = msg.rssi_dbm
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
                x, y, z = self.home.to_enu(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
                h = heard.setdefault(src, _Heard())
                h.gps_xy, h.gps_time_s, h.altitude_m = (x, y), msg.time_usec * 1e-6, z
        if tick % self.heartbeat_every == 0:
            relay.insert(0, self.encoder.pack(mav.MAVLink_heartbeat_message(
                mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                mav.MAV_STATE_ACTIVE, 3)))
        onboard = self._estimate(t_s, heard)
        commands, avoid_report = self._avoidance(t_s, traffic)
        onboard += avoid_report
        plates = self._point(t_s, own, heard)
        commands += plates
        onboard += self._learning_report(t_s)
        st.ticks += 1
        return {self.keys.fc_rx(self.sysid): b"".join(commands),
                self.keys.radio_tx(self.sysid): b"".join(relay),
                self.keys.onboard(self.sysid): b"".join(onboard)}

    def _estimate(self, t_s: float, heard: dict[int, _Heard]) -> list[bytes]:
        """Step every estimator; their SWARM_ESTIMATE / SWARM_INTENTION frames."""
        est = self.estimators
        out = [self.encoder.pack(_estimate_message(
            t_s, self.sysid, est.own.x, est.own.P, est.own_gps, 0.0, ESTIMATOR_CODES["own"]))]
        code = ESTIMATOR_CODES[est.mode]
        for peer in sorted(est.tracks):
            h = heard.get(peer, _Heard())
            res = est.neighbour_step(peer, t_s, h.gps_xy, h.gps_time_s, h.rssi_dbm, h.altitude_m)
            if res is None:
                continue
            tr = est.tracks[peer]
            flags = (1 if res.used_gps else 0) | (2 if res.used_rssi else 0)
            out.append(self.encoder.pack(_estimate_message(
                tr.t_s, peer, res.x, res.P, tr.last_gps, res.switch_probability, code, flags)))
            intent = est.intention(peer)
            if intent is not None:
                out.append(self.encoder.pack(mav.MAVLink_swarm_intention_message(
                    _us(t_s), intent.speed_mean_mps, intent.speed_var,
                    intent.curvature_mean_per_m, intent.curvature_var,
                    min(intent.mean_hold_s, 3.0e38), min(intent.segments, 65535), peer)))
        return out

    def _point(self, t_s: float, own: _OwnTelemetry, heard: dict[int, _Heard]) -> list[bytes]:
        """The antenna controller's plate headings, as gimbal-manager commands."""
        rssi = {p: h.rssi_dbm for p, h in heard.items() if h.rssi_dbm is not None}
        gps = {p: h.gps_xy for p, h in heard.items() if h.gps_xy is not None}
        out = []
        for cmd in self.antennas.decide(t_s, own.speed_mps, own.turn_rate_rps, rssi, gps):
            out.append(self.encoder.pack(mav.MAVLink_command_long_message(
                self.sysid, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                0, math.nan, enu_rad_to_compass_deg(cmd.heading_rad), math.nan, math.nan,
                mav.GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME, 0, cmd.plate_id)))
        self.gimbal["sent"] += len(out)
        unacked = self.gimbal["sent"] - self.gimbal["accepted"] - self.gimbal["refused"]
        if unacked > 3 * max(1, len(self.plate_peer)) and not self._unacked_warned:
            # each command is answered by the next tick: more outstanding means a lost link
            log.warning("%d gimbal commands without an ACK from the flight controller", unacked)
            self._unacked_warned = True
        if self.signer is not None:
            out = [self.signer.sign(f) for f in out]
        return out

    def _learning_report(self, t_s: float) -> list[bytes]:
        """The learned RSSI model of each antenna (NAMED_VALUE_FLOAT, for the recorder)."""
        out = []
        ms = int(round(t_s * 1000)) & 0xFFFFFFFF
        for peer, learner in sorted(self.antennas.learners.items()):
            if learner.diagnostics is None:
                continue
            m = learner.model
            for name, value in (("gmax", m.gain_max_dbi), ("gmin", m.gain_min_dbi),
                                ("shft", -math.degrees(m.shift_rad)),
                                ("conv", float(learner.converged))):
                out.append(self.encoder.pack(mav.MAVLink_named_value_float_message(
                    ms, f"L{peer}{name}".encode(), value)))
        return out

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
                + f"; commands acked {self.acks['accepted']}, refused {self.acks['refused']}"
                + f"; gimbal commands sent {self.gimbal['sent']}, acked "
                f"{self.gimbal['accepted']}, refused {self.gimbal['refused']}")


@dataclass
class _Heard:
    """What arrived from one neighbour this tick."""

    rssi_dbm: float | None = None
    gps_xy: tuple[float, float] | None = None
    gps_time_s: float | None = None
    altitude_m: float | None = None


class _OwnTelemetry:
    """The own flight controller's telemetry of one tick, as estimator inputs."""

    def __init__(self) -> None:
        self.gps_xy = None
        self.altitude_m = None
        self.heading_rad = None
        self.turn_rate_rps = 0.0
        self.speed_mps = 0.0
        self.plate_yaw: dict[int, float] = {}

    def add(self, msg, home: Home, plate_peer: dict[int, int]) -> None:
        kind = msg.get_type()
        if kind == "GPS_RAW_INT" and msg.fix_type >= mav.GPS_FIX_TYPE_2D_FIX:
            x, y, z = home.to_enu(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
            self.gps_xy, self.altitude_m = (x, y), z
        elif kind == "ATTITUDE":
            self.heading_rad = ned_yaw_to_enu_rad(msg.yaw)
            self.turn_rate_rps = -msg.yawspeed  # NED yaw rate is clockwise
        elif kind == "GLOBAL_POSITION_INT":
            self.speed_mps = math.hypot(msg.vx, msg.vy) * 0.01
        elif kind == "GIMBAL_DEVICE_ATTITUDE_STATUS" and msg.gimbal_device_id in plate_peer:
            w, x, y, z = msg.q
            yaw_cw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            self.plate_yaw[plate_peer[msg.gimbal_device_id]] = -yaw_cw

    def inputs(self, t_s: float) -> OwnInputs:
        return OwnInputs(t_s, self.gps_xy, self.heading_rad, self.speed_mps, self.turn_rate_rps,
                         self.plate_yaw, self.altitude_m)


def _us(t_s: float) -> int:
    return int(round(t_s * 1e6))


def _estimate_message(t_s: float, target: int, x, cov, gps_xy, switch_probability: float,
                      estimator: int, flags: int | None = None):
    nan = math.nan
    gx, gy = gps_xy if gps_xy is not None else (nan, nan)
    if flags is None:
        flags = 1 if gps_xy is not None else 0
    speed = float(x[3]) if len(x) > 3 else nan
    turn = float(x[4]) if len(x) > 4 else nan
    upper = [float(cov[0, 0]), float(cov[0, 1]), float(cov[0, 2]), float(cov[1, 1]),
             float(cov[1, 2]), float(cov[2, 2])]
    return mav.MAVLink_swarm_estimate_message(
        _us(t_s), float(x[0]), float(x[1]), float(x[2]), speed, turn, upper, gx, gy,
        switch_probability, target, estimator, flags)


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
