"""The companion's MAVLink boundary: frames in, model values out, and back.

Plain functions and records, no bus and no state beyond what a record holds,
so each conversion is tested on its own (the shape of `vehicles.fc_wire`). Units
change here only: MAVLink's 1e-7 degrees, millimetres, centimetres per second,
NED yaw and compass degrees in; SI, ENU headings and radians out.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from comms.angles import enu_rad_to_compass_deg, ned_yaw_to_enu_rad
from comms.codec import Frame
from comms.commands import ACCELERATION_ONLY, VELOCITY_ONLY, pause_continue
from comms.dialect import swarmlink as mav
from comms.geo import Home
from comms.units import msec32, seconds, usec
from controllers.sense_avoid import Command
from estimators.onboard import OwnInputs

#: own telemetry relayed to the neighbours over the directional link
RELAYED = frozenset((mav.MAVLINK_MSG_ID_GPS_RAW_INT, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT))
#: the message ids whose fields the companion reads (`comms.codec.views`); of the others it
#: counts the frames (a neighbour's) or relays them
UINT16_MAX = 65535  # MAVLink's "unknown" for GPS_RAW_INT's vel and cog

READ_IDS = frozenset((
    mav.MAVLINK_MSG_ID_GPS_RAW_INT, mav.MAVLINK_MSG_ID_ATTITUDE,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mav.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS,
    mav.MAVLINK_MSG_ID_COMMAND_ACK, mav.MAVLINK_MSG_ID_LINK_RSSI,
    mav.MAVLINK_MSG_ID_LINK_REMOTE_RSSI, mav.MAVLINK_MSG_ID_ADSB_VEHICLE,
    mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT))


def enu_of(home: Home, lat_e7: int, lon_e7: int, alt_mm: int) -> tuple[float, float, float]:
    """A MAVLink position (1e-7 degrees, millimetres) in the local ENU frame (metres)."""
    return home.to_enu(lat_e7 * 1e-7, lon_e7 * 1e-7, alt_mm * 1e-3)


@dataclass
class OwnTelemetry:
    """The own flight controller's telemetry of one tick, as estimator inputs."""

    gps_xy: tuple[float, float] | None = None
    altitude_m: float | None = None
    heading_rad: float | None = None
    turn_rate_rps: float = 0.0
    speed_mps: float = 0.0
    position_xy: tuple[float, float] | None = None  # the navigation solution (GLOBAL_POSITION)
    velocity_xy: tuple[float, float] | None = None  # its velocity, east and north (m/s)
    plate_yaw: dict[int, float] = field(default_factory=dict)  # peer -> body yaw, CCW rad

    def add(self, frame: Frame, home: Home, plate_peer: dict[int, int]) -> None:
        """One frame of the own flight controller's (`comms.codec.views`, with the fields of
        `READ_IDS`)."""
        kind, msg = frame.msgid, frame.fields
        if kind == mav.MAVLINK_MSG_ID_GPS_RAW_INT and msg.fix_type >= mav.GPS_FIX_TYPE_2D_FIX:
            x, y, z = enu_of(home, msg.lat, msg.lon, msg.alt)
            self.gps_xy, self.altitude_m = (x, y), z
        elif kind == mav.MAVLINK_MSG_ID_ATTITUDE:
            self.heading_rad = ned_yaw_to_enu_rad(msg.yaw)
            self.turn_rate_rps = -msg.yawspeed  # NED yaw rate is clockwise
        elif kind == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            self.speed_mps = math.hypot(msg.vx, msg.vy) * 0.01
            self.velocity_xy = (msg.vy * 0.01, msg.vx * 0.01)  # NED vx is north
            x, y, _z = enu_of(home, msg.lat, msg.lon, msg.alt)
            self.position_xy = (x, y)
        elif kind == mav.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS \
                and msg.gimbal_device_id in plate_peer:
            w, x, y, z = msg.q
            yaw_cw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            self.plate_yaw[plate_peer[msg.gimbal_device_id]] = -yaw_cw

    def inputs(self, t_s: float) -> OwnInputs:
        return OwnInputs(t_s, self.gps_xy, self.heading_rad, self.speed_mps, self.turn_rate_rps,
                         self.plate_yaw, self.altitude_m)


@dataclass
class Heard:
    """What arrived from one neighbour this tick."""

    rssi_dbm: float | None = None
    remote_rssi_dbm: float | None = None  # at which the neighbour received us (its radio's)
    gps_xy: tuple[float, float] | None = None
    gps_time_s: float | None = None
    altitude_m: float | None = None
    gps_velocity_xy: tuple[float, float] | None = None  # the fix's Doppler velocity (E, N)
    # NAMED_VALUE_FLOATs its apps sent over the air (AppOutput.over_air): name -> (value,
    # the time the sender stamped it)
    named: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass
class Neighbour:
    """What this UAV has heard of one neighbour over the air, counted since the start."""

    gps_reports: int = 0
    rssi_dbm: float | None = None
    rssi_reports: int = 0
    frames: int = 0


@dataclass
class Acks:
    """COMMAND_ACKs from the own flight controller; gimbal commands sent and answered."""

    accepted: int = 0
    refused: int = 0
    gimbal_sent: int = 0
    gimbal_accepted: int = 0
    gimbal_refused: int = 0

    def add(self, msg) -> bool:
        """Count one COMMAND_ACK; True if it accepted the command."""
        ok = msg.result == mav.MAV_RESULT_ACCEPTED
        if ok:
            self.accepted += 1
        else:
            self.refused += 1
        if msg.command == mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:
            if ok:
                self.gimbal_accepted += 1
            else:
                self.gimbal_refused += 1
        return ok

    @property
    def gimbal_unacked(self) -> int:
        return self.gimbal_sent - self.gimbal_accepted - self.gimbal_refused


@dataclass
class RadioTick:
    """One tick of ``radio/rx``: per neighbour what was heard, and the sensed traffic."""

    heard: dict[int, Heard] = field(default_factory=dict)
    traffic: dict[int, tuple[float, float]] = field(default_factory=dict)  # ICAO -> (x, y)


def read_radio(frames: Iterable[Frame], own_sysid: int, home: Home,
               neighbours: dict[int, Neighbour]) -> RadioTick:
    """What the channel delivered (LINK_RSSI, LINK_REMOTE_RSSI, relayed GPS, ADSB_VEHICLE;
    `comms.codec.views` with the fields of `READ_IDS`), counted into ``neighbours`` (the one
    record this updates)."""
    out = RadioTick()
    for kind, src, _raw, msg in frames:
        if kind == mav.MAVLINK_MSG_ID_ADSB_VEHICLE:
            x, y, _z = enu_of(home, msg.lat, msg.lon, msg.altitude)
            out.traffic[msg.ICAO_address] = (x, y)
            continue
        if kind == mav.MAVLINK_MSG_ID_LINK_RSSI:
            nb = neighbours.setdefault(msg.peer_sysid, Neighbour())
            nb.rssi_dbm = msg.rssi_dbm
            nb.rssi_reports += 1
            out.heard.setdefault(msg.peer_sysid, Heard()).rssi_dbm = msg.rssi_dbm
            continue
        if kind == mav.MAVLINK_MSG_ID_LINK_REMOTE_RSSI:
            out.heard.setdefault(msg.peer_sysid, Heard()).remote_rssi_dbm = msg.rssi_dbm
            continue
        if src == own_sysid:
            continue
        nb = neighbours.setdefault(src, Neighbour())
        nb.frames += 1
        if kind == mav.MAVLINK_MSG_ID_GPS_RAW_INT and msg.fix_type >= mav.GPS_FIX_TYPE_2D_FIX:
            nb.gps_reports += 1
            x, y, z = enu_of(home, msg.lat, msg.lon, msg.alt)
            h = out.heard.setdefault(src, Heard())
            h.gps_xy, h.gps_time_s, h.altitude_m = (x, y), seconds(msg.time_usec), z
            if msg.vel != UINT16_MAX:  # a course is unknown (UINT16_MAX) at a standstill
                cog = 0.0 if msg.cog == UINT16_MAX else math.radians(msg.cog * 0.01)
                speed = msg.vel * 0.01
                h.gps_velocity_xy = (speed * math.sin(cog), speed * math.cos(cog))
        elif kind == mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            name = bytes(msg.name).split(b"\0", 1)[0].decode(errors="replace")
            out.heard.setdefault(src, Heard()).named[name] = (float(msg.value),
                                                             msg.time_boot_ms * 1e-3)
    return out


def heartbeat():
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID,
                                         0, 0, mav.MAV_STATE_ACTIVE, 3)


def estimate_message(t_s: float, target: int, x, cov, gps_xy, switch_probability: float,
                     estimator: int, flags: int | None = None):
    """SWARM_ESTIMATE of a state (x, y, heading[, speed, turn rate]) and its covariance."""
    nan = math.nan
    gx, gy = gps_xy if gps_xy is not None else (nan, nan)
    if flags is None:
        flags = 1 if gps_xy is not None else 0
    speed = float(x[3]) if len(x) > 3 else nan
    turn = float(x[4]) if len(x) > 4 else nan
    upper = [float(cov[0, 0]), float(cov[0, 1]), float(cov[0, 2]), float(cov[1, 1]),
             float(cov[1, 2]), float(cov[2, 2])]
    return mav.MAVLink_swarm_estimate_message(
        usec(t_s), float(x[0]), float(x[1]), float(x[2]), speed, turn, upper, gx, gy,
        switch_probability, target, estimator, flags)


def intention_message(t_s: float, target: int, intent):
    """SWARM_INTENTION of an `estimators.intention` estimate (values clipped to the fields)."""
    return mav.MAVLink_swarm_intention_message(
        usec(t_s), intent.speed_mean_mps, intent.speed_var, intent.curvature_mean_per_m,
        intent.curvature_var, min(intent.mean_hold_s, 3.0e38), min(intent.segments, 65535),
        target)


def learned_model_message(t_s: float, peer: int, model, converged: bool,
                          shift_sd_rad: float = math.nan, at_bound: bool = False):
    """SWARM_LEARNED_MODEL of an `estimators.rssi_model.RssiModel` (shift clockwise, deg),
    with the fit's shift sd and whether it sits on a bound."""
    return mav.MAVLink_swarm_learned_model_message(
        usec(t_s), model.gain_max_dbi, model.gain_min_dbi, -math.degrees(model.shift_rad), peer,
        int(converged), math.degrees(shift_sd_rad), int(at_bound))


def plate_command(sysid: int, plate_id: int, heading_enu_rad: float):
    """Point plate ``plate_id`` at an earth-frame heading (gimbal manager, yaw lock)."""
    return mav.MAVLink_command_long_message(
        sysid, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 0, math.nan,
        enu_rad_to_compass_deg(heading_enu_rad), math.nan, math.nan,
        mav.GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME, 0, plate_id)


def velocity_setpoint(sysid: int, vx_east_mps: float, vy_north_mps: float, t_s: float):
    """SET_POSITION_TARGET_LOCAL_NED with only the velocity (NED: north first)."""
    return mav.MAVLink_set_position_target_local_ned_message(
        msec32(t_s), sysid, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY,
        0.0, 0.0, 0.0, vy_north_mps, vx_east_mps, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def acceleration_setpoint(sysid: int, ax_east_mps2: float, ay_north_mps2: float, t_s: float):
    """SET_POSITION_TARGET_LOCAL_NED with only the acceleration (NED: north first), which a
    dynamics vehicle flies."""
    return mav.MAVLink_set_position_target_local_ned_message(
        msec32(t_s), sysid, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_FRAME_LOCAL_NED,
        ACCELERATION_ONLY, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, ay_north_mps2, ax_east_mps2, 0.0, 0.0,
        0.0)


def avoidance_command(sysid: int, cmd: Command, t_s: float):
    """A sense-and-avoid command: hold / resume (DO_PAUSE_CONTINUE) or a velocity setpoint."""
    if cmd.kind in ("hold", "resume"):
        return pause_continue(sysid, resume=cmd.kind == "resume")
    return velocity_setpoint(sysid, cmd.vx_east_mps, cmd.vy_north_mps, t_s)


def avoidance_report(t_s: float, action: int):
    """NAMED_VALUE_INT ``avoid`` (0 follow, 1 stop, 2 steer) for the recorder."""
    return mav.MAVLink_named_value_int_message(msec32(t_s), b"avoid", action)
