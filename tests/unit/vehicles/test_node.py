"""The flight-controller participant driven through MAVLink bytes, as a ground station would."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.codec import Encoder, decode
from comms.dialect import swarmlink as mav
from comms.keys import Keys
from comms.lockstep import Phase
from tests.conftest import make_scenario
from vehicles.node import VehicleNode

KEYS = Keys("test")
GCS = Encoder(255, mav.MAV_COMP_ID_MISSIONPLANNER)


def command(cmd: int, *params: float, target: int = 1, comp: int = 1) -> bytes:
    p = list(params) + [0.0] * (7 - len(params))
    return GCS.pack(mav.MAVLink_command_long_message(target, comp, cmd, 0, *p))


class Fc:
    def __init__(self, **sections):
        self.scn = make_scenario(**sections)
        self.node = VehicleNode(self.scn, 1, KEYS, has_companion=True)
        self.tick = 0

    def step(self, rx: bytes = b"") -> list:
        out = self.node.step(self.tick, Phase.SENSE, self.tick * self.scn.run.dt_s,
                             {KEYS.fc_rx(1): rx})
        self.tick += 1
        return decode(out[KEYS.fc_tx(1)])

    def acks(self, rx: bytes) -> list:
        return [m for m in self.step(rx) if m.get_type() == "COMMAND_ACK"]


def test_every_command_is_acked_with_the_right_result():
    fc = Fc()
    fc.step()
    cases = [
        (command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
         mav.MAV_RESULT_ACCEPTED),
        (command(mav.MAV_CMD_REQUEST_MESSAGE, 99999), mav.MAV_RESULT_UNSUPPORTED),
        (command(mav.MAV_CMD_NAV_TAKEOFF), mav.MAV_RESULT_UNSUPPORTED),
        (command(mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 0, 30.0, math.nan, math.nan, 0, 0, 7),
         mav.MAV_RESULT_DENIED),
        (command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, -2),
         mav.MAV_RESULT_DENIED),
    ]
    for frame, result in cases:
        acks = fc.acks(frame)
        assert len(acks) == 1 and acks[0].result == result
        assert acks[0].target_system == 255


def test_commands_for_another_system_are_ignored():
    fc = Fc()
    fc.step()
    assert fc.acks(command(mav.MAV_CMD_DO_PAUSE_CONTINUE, 0, target=9)) == []


def test_request_message_sends_autopilot_version_and_home_position():
    fc = Fc()
    fc.step()
    out = fc.step(command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
                  + command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION))
    kinds = [m.get_type() for m in out]
    assert "AUTOPILOT_VERSION" in kinds and "HOME_POSITION" in kinds
    home = next(m for m in out if m.get_type() == "HOME_POSITION")
    assert home.latitude == int(round(fc.scn.world.home_lat_deg * 1e7))


def test_gimbal_manager_information_describes_each_plate():
    fc = Fc()
    fc.step()
    out = fc.step(command(mav.MAV_CMD_REQUEST_MESSAGE,
                          mav.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION))
    info = [m for m in out if m.get_type() == "GIMBAL_MANAGER_INFORMATION"]
    assert [m.gimbal_device_id for m in info] == [1]
    assert info[0].cap_flags & mav.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_AXIS


def test_set_message_interval_changes_the_stream_rate():
    fc = Fc()
    fc.step()
    fc.acks(command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 500_000))
    counts = sum(m.get_type() == "ATTITUDE" for _ in range(20) for m in fc.step())
    assert counts == 4  # 2 Hz over 2 s
    fc.acks(command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, -1))
    assert sum(m.get_type() == "ATTITUDE" for _ in range(20) for m in fc.step()) == 0


def test_pause_holds_and_continue_resumes():
    fc = Fc()
    fc.step()
    fc.acks(command(mav.MAV_CMD_DO_PAUSE_CONTINUE, 0))
    assert fc.node.state.maneuver.speed_mps == 0.0
    hb = [m for _ in range(10) for m in fc.step() if m.get_type() == "HEARTBEAT"]
    assert hb and hb[0].custom_mode == 1
    fc.acks(command(mav.MAV_CMD_DO_PAUSE_CONTINUE, 1))
    assert fc.node.state.maneuver.speed_mps >= 10.0


def test_a_command_governs_the_step_it_arrives_with():
    # commands computed at tick k-1 act on the integration from k-1 to k, not a tick later
    fc = Fc()
    for _ in range(3):
        fc.step()
    before = fc.node.state.pose
    fc.acks(command(mav.MAV_CMD_DO_PAUSE_CONTINUE, 0))
    assert fc.node.state.pose[:3] == before[:3]  # held: no motion over this step
    fc.acks(command(mav.MAV_CMD_DO_PAUSE_CONTINUE, 1))
    moved = fc.node.state.pose
    assert math.hypot(moved.x_m - before.x_m, moved.y_m - before.y_m) > 0.5


def test_velocity_setpoint_flies_that_velocity():
    fc = Fc()
    fc.step()
    mask = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
            | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE | 0b111111000000)
    sp = GCS.pack(mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, 4.0, 0.0, 0, 0, 0, 0, 0, 0))
    fc.step(sp)
    s = fc.node.state
    assert s.maneuver.speed_mps == pytest.approx(4.0)
    assert s.maneuver.heading_rad == pytest.approx(math.pi / 2)  # north in ENU


def test_gimbal_yaw_command_turns_the_plate_at_the_rate_limit():
    fc = Fc(antenna={"plate_rate_max_dps": 90.0})
    fc.step()
    acks = fc.acks(command(mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 0, 90.0, math.nan, math.nan,
                           0, 0, 1))
    assert acks[0].result == mav.MAV_RESULT_ACCEPTED
    statuses = []
    for _ in range(12):
        statuses += [m for m in fc.step() if m.get_type() == "GIMBAL_DEVICE_ATTITUDE_STATUS"]
    yaw_deg = [math.degrees(2 * math.atan2(m.q[3], m.q[0])) for m in statuses]
    # 90 deg clockwise at 90 deg/s: 9 deg per 0.1 s step (the step that took the command
    # already moved 9 deg), reached after 10 steps, then held
    assert yaw_deg[0] == pytest.approx(18.0, abs=1e-4)
    assert yaw_deg[8] == pytest.approx(90.0, abs=1e-4)
    assert yaw_deg[-1] == pytest.approx(90.0, abs=1e-4)
    steps = [b - a for a, b in zip(yaw_deg, yaw_deg[1:], strict=False)]
    assert all(d == pytest.approx(9.0, abs=1e-4) for d in steps[:8])


def test_gps_denied_reports_fix_type_zero():
    fc = Fc(gps={"denied": [{"start_s": 0.0, "end_s": 1.0, "sysids": [1]}]})
    raw = [m for m in fc.step() if m.get_type() == "GPS_RAW_INT"]
    assert raw[0].fix_type == 0 and raw[0].lat == 0
    for _ in range(10):
        out = fc.step()
    assert [m for m in out if m.get_type() == "GPS_RAW_INT"][0].fix_type == 3


def test_garbage_on_fc_rx_is_counted_not_fatal():
    fc = Fc()
    fc.step()
    junk = bytes(range(256)) * 4 + b"\xfd\x09\x00\x00\x00\x01\x01" + bytes(30)
    out = fc.step(junk + command(mav.MAV_CMD_DO_PAUSE_CONTINUE, 0))
    assert fc.node.rx_stats.bad_frames > 0
    assert any(m.get_type() == "COMMAND_ACK" for m in out)


def velocity_setpoint(vx_north: float, vy_east: float) -> bytes:
    mask = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
            | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE | 0b111111000000)
    return GCS.pack(mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, vx_north, vy_east, 0, 0, 0, 0, 0, 0))


@pytest.mark.parametrize("dt_s", [0.1, 1.0, 2.0])
def test_a_setpoint_sent_every_tick_holds_at_any_step(dt_s):
    """A setpoint holds for max(1 s, two ticks): at the next tick's sensing the flight
    controller still flies and reports it (a 1 s hold lapsed at dt = 1 s, and the FC then
    reported the mobility intent's velocity, not the one it had flown)."""
    fc = Fc(run={"dt_s": dt_s, "duration_s": 20.0},
            vehicle=[{"sysid": 1, "mobility": {"model": "smooth_turn"}}])
    fc.step()
    for north in (4.0, 6.0, 3.0):
        out = fc.step(velocity_setpoint(north, 0.0))
        pos = [m for m in out if m.get_type() == "GLOBAL_POSITION_INT"]
        assert pos and pos[-1].vx == round(north * 100.0) and pos[-1].vy == 0
        assert fc.node.state.control_mode == 2  # velocity
    for _ in range(int(math.ceil(max(1.0, 2 * dt_s) / dt_s)) + 1):  # none sent: it lapses
        fc.step()
    assert fc.node.state.control_mode == 0


def test_gps_raw_int_reports_the_doppler_velocity_with_its_own_noise():
    fc = Fc(gps={"sigma_m": 1.0, "velocity_sigma_mps": 0.2})
    fc.step()
    got = []
    for _ in range(400):
        out = fc.step(velocity_setpoint(0.0, 5.0))  # east at 5 m/s
        raw = [m for m in out if m.get_type() == "GPS_RAW_INT"]
        if raw:
            v = raw[0].vel * 0.01
            cog = math.radians(raw[0].cog * 0.01)
            got.append((v * math.sin(cog), v * math.cos(cog)))
            assert raw[0].vel_acc == 200  # mm/s
    east = np.array(got)
    assert abs(east[:, 0].mean() - 5.0) < 3 * 0.2 / math.sqrt(len(east))
    assert east[:, 1].std() == pytest.approx(0.2, rel=0.15)  # 400 samples: sd within 15 %
    exact = Fc(gps={"sigma_m": 1.0, "velocity_sigma_mps": 0.0})
    exact.step()
    exact.step(velocity_setpoint(0.0, 5.0))
    raw = [m for m in exact.step() if m.get_type() == "GPS_RAW_INT"]  # flown since: exact
    assert (raw[0].vel, raw[0].cog) == (500, 9000)


def test_the_velocity_noise_does_not_move_the_position_fixes():
    a, b = (Fc(gps={"sigma_m": 1.0, "velocity_sigma_mps": s}) for s in (0.0, 0.5))
    fixes = []
    for fc in (a, b):
        out = [m for _ in range(20) for m in fc.step() if m.get_type() == "GPS_RAW_INT"]
        fixes.append([(m.lat, m.lon) for m in out])
    assert fixes[0] == fixes[1]
