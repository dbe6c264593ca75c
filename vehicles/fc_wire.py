"""The MAVLink boundary of the flight controller: state -> telemetry, commands -> state.

Conversion only; units change here and nowhere else (SI ENU inside, MAVLink
NED, degrees * 1e7, millimetres and centidegrees outside, through `comms.units`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from comms.angles import enu_to_ned_yaw_rad, wrap_angle
from comms.codec import Encoder
from comms.commands import POSITION_IGNORED, VELOCITY_IGNORED
from comms.dialect import swarmlink as mav
from comms.geo import home_of
from comms.scenario import Scenario
from comms.units import cm_s, compass_cdeg, deg_e7, interval_hz, mm, msec32, param_text, usec
from vehicles import params, plates
from vehicles.sim import (
    VehicleState,
    command_acceleration,
    command_hold,
    command_plate,
    command_velocity,
)

GRAVITY_MPS2 = 9.80665
UINT16_MAX = 65535
#: how long a velocity setpoint holds before the mobility intent resumes (offboard-style),
#: and at least two ticks: a companion that sends one every tick keeps it even at dt >= 0.5
#: s (with a 1 s hold at dt = 1 s it lapsed at every tick's sensing, and the flight
#: controller reported the mobility intent's velocity instead of the one it flew)
VELOCITY_SETPOINT_TIMEOUT_S = 1.0


def setpoint_hold_s(dt_s: float) -> float:
    return max(VELOCITY_SETPOINT_TIMEOUT_S, 2.0 * dt_s)
SWARMLINK_VERSION = (0 << 24) | (1 << 16)  # 0.1.0, MAVLink flight_sw_version layout

MSG_IDS = {
    "HEARTBEAT": mav.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": mav.MAVLINK_MSG_ID_SYS_STATUS,
    "GPS_RAW_INT": mav.MAVLINK_MSG_ID_GPS_RAW_INT,
    "GLOBAL_POSITION_INT": mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "LOCAL_POSITION_NED": mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "ATTITUDE": mav.MAVLINK_MSG_ID_ATTITUDE,
    "GIMBAL_DEVICE_ATTITUDE_STATUS": mav.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS,
    "AUTOPILOT_VERSION": mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    "HOME_POSITION": mav.MAVLINK_MSG_ID_HOME_POSITION,
    "GIMBAL_MANAGER_INFORMATION": mav.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION,
}
MSG_NAMES = {v: k for k, v in MSG_IDS.items()}

_SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mav.MAV_SYS_STATUS_SENSOR_GPS)
_BASE_MODE = (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED
              | mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_AUTO_ENABLED)
_GIMBAL_FLAGS = (mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME | mav.GIMBAL_DEVICE_FLAGS_ROLL_LOCK
                 | mav.GIMBAL_DEVICE_FLAGS_PITCH_LOCK)


def _yaw_quaternion(yaw_ned_rad: float) -> list[float]:
    return [math.cos(yaw_ned_rad / 2.0), 0.0, 0.0, math.sin(yaw_ned_rad / 2.0)]


def vehicle_type(scn: Scenario, sysid: int) -> int:
    model = scn.vehicle(sysid).mobility.model
    return mav.MAV_TYPE_FIXED_WING if model == "smooth_turn" else mav.MAV_TYPE_QUADROTOR


def _heartbeat(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    return enc.frame(mav.MAVLink_heartbeat_message, vehicle_type(scn, s.sysid),
                     mav.MAV_AUTOPILOT_GENERIC, _BASE_MODE, s.control_mode,
                     mav.MAV_STATE_ACTIVE, 3)


def _sys_status(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    health = _SENSORS if s.nav.gps_ok else _SENSORS & ~mav.MAV_SYS_STATUS_SENSOR_GPS
    # battery and load are not simulated: MAVLink's "unknown" values
    return enc.frame(mav.MAVLink_sys_status_message, _SENSORS, _SENSORS, health, 0, UINT16_MAX,
                     -1, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0)  # the last three: extended sensors


def _gps_raw_int(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    if s.fix is None:
        if s.nav.gps_ok:
            return b""  # between samples of a slower GPS: nothing new to report
        return enc.frame(mav.MAVLink_gps_raw_int_message, usec(s.t_s), mav.GPS_FIX_TYPE_NO_GPS,
                         0, 0, 0, UINT16_MAX, UINT16_MAX, UINT16_MAX, UINT16_MAX, 0,
                         0, 0, 0, 0, 0, 0)
    f = s.fix
    lat, lon, alt = home_of(scn.world).to_geodetic(f.x_m, f.y_m, f.z_m)
    sigma_mm = mm(scn.gps.sigma_m)
    speed = math.hypot(f.vx_mps, f.vy_mps)
    vel = min(cm_s(speed), UINT16_MAX - 1)
    cog = compass_cdeg(math.atan2(f.vy_mps, f.vx_mps)) if vel > 0 else UINT16_MAX
    # ... eph, epv, vel (cm/s), cog (cdeg), satellites; alt_ellipsoid, h/v_acc (mm),
    # vel_acc (mm/s), hdg_acc, yaw
    return enc.frame(mav.MAVLink_gps_raw_int_message, usec(s.t_s), mav.GPS_FIX_TYPE_3D_FIX,
                     deg_e7(lat), deg_e7(lon), mm(alt),
                     100, 100, vel, cog, 12,
                     0, sigma_mm, sigma_mm, mm(scn.gps.velocity_sigma_mps), 0, 0)


def _global_position_int(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    n = s.nav
    lat, lon, alt = home_of(scn.world).to_geodetic(n.x_m, n.y_m, n.z_m)
    hdg = compass_cdeg(s.pose.heading_rad)
    return enc.frame(mav.MAVLink_global_position_int_message, msec32(s.t_s), deg_e7(lat),
                     deg_e7(lon), mm(alt), mm(n.z_m),
                     cm_s(n.vy_mps), cm_s(n.vx_mps), 0, hdg)


def _local_position_ned(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    n = s.nav
    return enc.frame(mav.MAVLink_local_position_ned_message, msec32(s.t_s), n.y_m, n.x_m, -n.z_m,
                     n.vy_mps, n.vx_mps, 0.0)


def _attitude(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    m = s.maneuver
    roll = -math.atan2(m.speed_mps * m.turn_rate_rps, GRAVITY_MPS2)  # coordinated turn
    return enc.frame(mav.MAVLink_attitude_message, msec32(s.t_s), roll, 0.0,
                     enu_to_ned_yaw_rad(s.pose.heading_rad), 0.0, 0.0, -m.turn_rate_rps)


def _gimbal_device_attitude_status(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    ms = msec32(s.t_s)
    return b"".join(enc.frame(
        mav.MAVLink_gimbal_device_attitude_status_message, 0, 0, ms, _GIMBAL_FLAGS,
        _yaw_quaternion(-p.yaw_body_rad), math.nan, math.nan, -p.last_rate_rps, 0, 0.0, 0.0,
        p.plate_id) for p in s.plates)


def _autopilot_version(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    caps = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
    return enc.frame(mav.MAVLink_autopilot_version_message, caps, SWARMLINK_VERSION, 0, 0, 0,
                     [0] * 8, [0] * 8, [0] * 8, 0, 0, s.sysid, [0] * 18)


def _home_position(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    home = home_of(scn.world)
    return enc.frame(mav.MAVLink_home_position_message, deg_e7(home.lat_deg),
                     deg_e7(home.lon_deg), mm(home.alt_m),
                     0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, usec(s.t_s))


def _gimbal_manager_information(scn: Scenario, s: VehicleState, enc: Encoder) -> bytes:
    # the FC manages every plate: yaw only
    caps = (mav.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_AXIS | mav.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_FOLLOW
            | mav.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_LOCK)
    ms = msec32(s.t_s)
    return b"".join(enc.frame(mav.MAVLink_gimbal_manager_information_message, ms, caps,
                              p.plate_id, 0.0, 0.0, 0.0, 0.0, -math.pi, math.pi)
                    for p in s.plates)


#: stream name -> the frames it sends for the state at a tick (b"" for none)
STREAMS = {
    "HEARTBEAT": _heartbeat,
    "SYS_STATUS": _sys_status,
    "GPS_RAW_INT": _gps_raw_int,
    "GLOBAL_POSITION_INT": _global_position_int,
    "LOCAL_POSITION_NED": _local_position_ned,
    "ATTITUDE": _attitude,
    "GIMBAL_DEVICE_ATTITUDE_STATUS": _gimbal_device_attitude_status,
    "AUTOPILOT_VERSION": _autopilot_version,
    "HOME_POSITION": _home_position,
    "GIMBAL_MANAGER_INFORMATION": _gimbal_manager_information,
}
assert STREAMS.keys() == MSG_IDS.keys()


def telemetry(scn: Scenario, s: VehicleState, name: str, enc: Encoder) -> bytes:
    """The frames of one telemetry stream for the state at this tick (b"" when none).

    The messages are framed straight from their values (`Encoder.frame`): a
    vehicle sends several every tick, and no one reads them back as objects.
    """
    try:
        stream = STREAMS[name]
    except KeyError:
        raise KeyError(f"unknown telemetry stream {name!r}") from None
    return stream(scn, s, enc)


def truth(s: VehicleState, enc: Encoder) -> bytes:
    """SWARM_TRUTH and one SWARM_PLATE_TRUTH per plate, framed: for the truth key only."""
    us = usec(s.t_s)
    pose = s.pose
    f = s.flight
    flown = (0.0, 0.0, 0.0) if f is None else (f.drag_flown_per_s, *f.accel)
    out = [enc.frame(mav.MAVLink_swarm_truth_message, us, pose.x_m, pose.y_m, pose.z_m,
                     pose.heading_rad, s.maneuver.speed_mps, s.maneuver.turn_rate_rps, s.sysid,
                     s.control_mode, len(s.plates), int(s.fix is not None or s.nav.gps_ok),
                     *flown)]
    for p in s.plates:
        out.append(enc.frame(mav.MAVLink_swarm_plate_truth_message, us,
                             p.heading_world(pose.heading_rad), p.last_rate_rps, s.sysid,
                             p.plate_id, p.peer))
    return b"".join(out)


# --------------------------------------------------------------------------- commands


@dataclass
class CommandResult:
    """What a batch of incoming frames did: the new state and what to send back."""

    state: VehicleState
    replies: list[mav.MAVLink_message] = field(default_factory=list)
    requested: list[str] = field(default_factory=list)  # one-shot messages to send now
    intervals: dict[str, float] = field(default_factory=dict)  # stream -> rate_hz (0: off)
    params: dict[str, float] = field(default_factory=dict)  # parameters set
    param_reads: list[str] = field(default_factory=list)  # PARAM_VALUE to send (in order)


def _addressed_to(msg, sysid: int, components: set[int]) -> bool:
    ts = getattr(msg, "target_system", 0)
    tc = getattr(msg, "target_component", 0)
    return ts in (0, sysid) and tc in components


def _ack(msg, result: int, reason: str = "") -> list[mav.MAVLink_message]:
    src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
    out = [mav.MAVLink_command_ack_message(msg.command, result, 0, 0, src_sys, src_comp)]
    if reason:
        severity = mav.MAV_SEVERITY_WARNING
        out.append(mav.MAVLink_statustext_message(severity, reason[:50].encode()))
    return out


def _plate_ids(state: VehicleState, device_id: float) -> list[int] | None:
    dev = int(device_id) if math.isfinite(device_id) else 0
    ids = [p.plate_id for p in state.plates]
    if dev == 0:
        return ids
    if dev in ids:
        return [dev]
    gimbal_comps = (mav.MAV_COMP_ID_GIMBAL,
                    *range(mav.MAV_COMP_ID_GIMBAL2, mav.MAV_COMP_ID_GIMBAL6 + 1))
    if dev in gimbal_comps:
        index = 1 if dev == mav.MAV_COMP_ID_GIMBAL else dev - mav.MAV_COMP_ID_GIMBAL2 + 2
        return [index] if index in ids else None
    return None


def _command_long(res: CommandResult, msg, scn: Scenario) -> None:
    s = res.state
    cmd = msg.command
    if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
        name = MSG_NAMES.get(int(msg.param1))
        if name is None:
            res.replies += _ack(msg, mav.MAV_RESULT_UNSUPPORTED, f"message {int(msg.param1)} "
                                "not provided")
            return
        res.requested.append(name)
        res.replies += _ack(msg, mav.MAV_RESULT_ACCEPTED)
    elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
        name = MSG_NAMES.get(int(msg.param1))
        if name is None or name not in dict(scn.telemetry.rates_hz):
            res.replies += _ack(msg, mav.MAV_RESULT_UNSUPPORTED,
                                f"no stream for message {int(msg.param1)}")
            return
        interval_us = msg.param2
        if interval_us == -1:
            rate = 0.0
        elif interval_us == 0:
            rate = scn.telemetry.rate_hz(name)
        elif interval_us > 0:
            rate = interval_hz(interval_us)
        else:
            res.replies += _ack(msg, mav.MAV_RESULT_DENIED, "interval must be -1, 0 or > 0")
            return
        if rate > 1.0 / scn.run.dt_s + 1e-9:
            res.replies += _ack(msg, mav.MAV_RESULT_DENIED,
                                f"max rate is the tick rate {1.0 / scn.run.dt_s:g} Hz")
            return
        res.intervals[name] = rate
        res.replies += _ack(msg, mav.MAV_RESULT_ACCEPTED)
    elif cmd == mav.MAV_CMD_DO_PAUSE_CONTINUE:
        res.state = command_hold(s, hold=int(msg.param1) == 0)
        res.replies += _ack(msg, mav.MAV_RESULT_ACCEPTED)
    elif cmd == mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:
        ids = _plate_ids(s, msg.param7)
        if not ids:
            res.replies += _ack(msg, mav.MAV_RESULT_DENIED,
                                f"no antenna plate {int(msg.param7)}")
            return
        yaw_deg, yaw_rate_dps, flags = msg.param2, msg.param4, int(msg.param5)
        world = bool(flags & mav.GIMBAL_MANAGER_FLAGS_YAW_LOCK
                     or flags & mav.GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME)
        for pid in ids:
            plate = next(p for p in s.plates if p.plate_id == pid)
            if math.isfinite(yaw_deg):
                # gimbal yaw is clockwise from North (earth) or from the nose (body)
                yaw_ccw = (math.pi / 2.0 - math.radians(yaw_deg)) if world \
                    else -math.radians(yaw_deg)
                plate = plates.command_yaw(plate, wrap_angle(yaw_ccw), world)
            elif math.isfinite(yaw_rate_dps):
                plate = plates.command_rate(plate, -math.radians(yaw_rate_dps))
            else:
                res.replies += _ack(msg, mav.MAV_RESULT_DENIED, "no yaw and no yaw rate given")
                return
            s = command_plate(s, pid, plate)
        res.state = s
        res.replies += _ack(msg, mav.MAV_RESULT_ACCEPTED)
    else:
        res.replies += _ack(msg, mav.MAV_RESULT_UNSUPPORTED)


def param_value(name: str, value: float, index: int, count: int) -> mav.MAVLink_message:
    return mav.MAVLink_param_value_message(name.encode(), value, mav.MAV_PARAM_TYPE_REAL32,
                                           count, index)


def _param(res: CommandResult, msg, values: dict[str, float]) -> None:
    kind = msg.get_type()
    if kind == "PARAM_REQUEST_LIST":
        res.param_reads.extend(p.name for p in params.SPECS)
        return
    if kind == "PARAM_REQUEST_READ":
        name = param_text(msg.param_id) if msg.param_index < 0 else (
            params.SPECS[msg.param_index].name if msg.param_index < len(params.SPECS) else "")
        if name in params.BY_NAME:
            res.param_reads.append(name)
        else:
            res.replies.append(mav.MAVLink_statustext_message(
                mav.MAV_SEVERITY_WARNING, f"no parameter {name or msg.param_index}"[:50].encode()))
        return
    name = param_text(msg.param_id)
    problem = params.check(name, float(msg.param_value))
    if problem is not None:
        res.replies.append(mav.MAVLink_statustext_message(mav.MAV_SEVERITY_WARNING,
                                                          problem[:50].encode()))
        if name in params.BY_NAME:  # the protocol answers a refused set with the old value
            res.param_reads.append(name)
        return
    res.params[name] = float(msg.param_value)
    values[name] = float(msg.param_value)
    res.param_reads.append(name)


def handle(scn: Scenario, state: VehicleState, msgs: list,
           param_values: dict[str, float] | None = None) -> CommandResult:
    """Apply every command addressed to this vehicle, in arrival order."""
    res = CommandResult(state)
    values = dict(param_values or {})
    for msg in msgs:
        kind = msg.get_type()
        if kind in ("PARAM_SET", "PARAM_REQUEST_READ", "PARAM_REQUEST_LIST"):
            if _addressed_to(msg, state.sysid, {0, mav.MAV_COMP_ID_AUTOPILOT1}):
                _param(res, msg, values)
            continue
        if kind == "COMMAND_LONG":
            if _addressed_to(msg, state.sysid, {0, mav.MAV_COMP_ID_AUTOPILOT1,
                                                 mav.MAV_COMP_ID_GIMBAL}):
                _command_long(res, msg, scn)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if not _addressed_to(msg, state.sysid, {0, mav.MAV_COMP_ID_AUTOPILOT1}):
                continue
            if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED or \
                    (msg.type_mask & POSITION_IGNORED) != POSITION_IGNORED:
                res.replies.append(mav.MAVLink_statustext_message(
                    mav.MAV_SEVERITY_WARNING, b"only LOCAL_NED velocity or acceleration setpoints"))
                continue
            if (msg.type_mask & VELOCITY_IGNORED) == VELOCITY_IGNORED:
                if state.flight is None:
                    res.replies.append(mav.MAVLink_statustext_message(
                        mav.MAV_SEVERITY_WARNING, b"acceleration setpoints need dynamics"))
                elif math.isfinite(msg.afx) and math.isfinite(msg.afy):
                    res.state = command_acceleration(res.state, msg.afy, msg.afx,
                                                     setpoint_hold_s(scn.run.dt_s))
            elif math.isfinite(msg.vx) and math.isfinite(msg.vy):
                res.state = command_velocity(res.state, msg.vy, msg.vx,
                                             setpoint_hold_s(scn.run.dt_s))
    return res


def gcs_heartbeat_in(msgs) -> bool:
    """Whether a ground station's HEARTBEAT (MAV_TYPE_GCS) is among the decoded ``msgs``."""
    return any(m.get_type() == "HEARTBEAT" and m.type == mav.MAV_TYPE_GCS for m in msgs)


def failsafe_text() -> mav.MAVLink_statustext_message:
    """What the flight controller says when the ground-station failsafe holds it."""
    return mav.MAVLink_statustext_message(mav.MAV_SEVERITY_CRITICAL,
                                          b"failsafe: GCS heartbeat lost, holding")


def signing_report(t_s: float, rejected: int) -> mav.MAVLink_named_value_int_message:
    """NAMED_VALUE_INT ``sig_rej``: the frames the signing check has refused so far."""
    return mav.MAVLink_named_value_int_message(msec32(t_s), b"sig_rej", rejected)
