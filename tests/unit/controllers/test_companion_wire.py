"""The companion's MAVLink boundary: every conversion against values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.codec import Encoder, decode, views
from comms.dialect import swarmlink as mav
from comms.geo import Home
from controllers import companion_wire as wire
from controllers.sense_avoid import Command
from estimators.rssi_model import RssiModel
from tests.conftest import make_scenario

HOME = Home(32.7357, -97.1081, 180.0)


def roundtrip(msg, sysid: int = 2):
    """As a ground station would receive it: packed by ``sysid``, decoded again."""
    return decode(Encoder(sysid, 1).pack(msg))[0]


def received(msg, sysid: int = 2):
    """As the companion reads it: packed by ``sysid``, its frame view (`comms.codec.views`)."""
    (frame,) = views(Encoder(sysid, 1).pack(msg), ids=wire.READ_IDS)
    return frame


def gps(x_m: float, y_m: float, z_m: float, fix: int = mav.GPS_FIX_TYPE_3D_FIX, t_us: int = 0):
    lat, lon, alt = HOME.to_geodetic(x_m, y_m, z_m)
    return mav.MAVLink_gps_raw_int_message(t_us, fix, int(round(lat * 1e7)),
                                           int(round(lon * 1e7)), int(round(alt * 1e3)),
                                           100, 100, 0, 0, 8)


def test_own_telemetry_converts_units_and_frames():
    own = wire.OwnTelemetry()
    own.add(received(gps(120.0, -40.0, 100.0)), HOME, {})
    # NED yaw 0 (north) is ENU +pi/2; a clockwise NED yaw rate is a negative ENU one
    own.add(received(mav.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2)), HOME, {})
    own.add(received(mav.MAVLink_global_position_int_message(
        0, *(int(round(v)) for v in (HOME.to_geodetic(10.0, 20.0, 0.0)[0] * 1e7,
                                     HOME.to_geodetic(10.0, 20.0, 0.0)[1] * 1e7, 0)), 0,
        300, 400, 0, 0)), HOME, {})
    assert own.gps_xy == pytest.approx((120.0, -40.0), abs=0.02)  # 1e-7 deg is ~1 cm
    assert own.altitude_m == pytest.approx(100.0, abs=1e-3)
    assert own.heading_rad == pytest.approx(math.pi / 2)
    assert own.turn_rate_rps == pytest.approx(-0.2)
    assert own.speed_mps == pytest.approx(5.0)  # hypot(3, 4) m/s from cm/s
    assert own.position_xy == pytest.approx((10.0, 20.0), abs=0.02)


def test_a_gps_report_without_a_fix_is_ignored():
    own = wire.OwnTelemetry()
    own.add(received(gps(1.0, 2.0, 3.0, fix=mav.GPS_FIX_TYPE_NO_FIX)), HOME, {})
    assert own.gps_xy is None


def test_plate_yaw_from_the_gimbal_quaternion_is_counter_clockwise():
    own = wire.OwnTelemetry()
    yaw_cw = math.radians(30.0)  # the quaternion of a 30 degree clockwise (NED) body yaw
    q = [math.cos(yaw_cw / 2), 0.0, 0.0, math.sin(yaw_cw / 2)]
    msg = mav.MAVLink_gimbal_device_attitude_status_message(0, 0, 0, 0, q, 0.0, 0.0, 0.0, 0,
                                                            gimbal_device_id=7)
    own.add(received(msg), HOME, {7: 3})
    assert own.plate_yaw == {3: pytest.approx(-yaw_cw)}


def test_read_radio_splits_rssi_relayed_gps_and_traffic_and_counts_them():
    lat, lon, alt = HOME.to_geodetic(50.0, 60.0, 100.0)
    adsb = mav.MAVLink_adsb_vehicle_message(9, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                            mav.ADSB_ALTITUDE_TYPE_GEOMETRIC,
                                            int(round(alt * 1e3)), 0, 0, 0, b"UAV9", 0, 1, 0, 0)
    msgs = [received(mav.MAVLink_link_rssi_message(0, -71.5, 3, 1, 1, 0), 250),
            received(mav.MAVLink_link_remote_rssi_message(0, -72.25, 3, 1), 250),
            received(gps(5.0, 6.0, 100.0, t_us=2_500_000), 3),
            received(gps(0.0, 0.0, 100.0), 1),  # our own frame, echoed: not a neighbour
            received(adsb, 250)]
    neighbours: dict[int, wire.Neighbour] = {}
    radio = wire.read_radio(msgs, 1, HOME, neighbours)
    assert radio.heard[3].rssi_dbm == pytest.approx(-71.5)
    assert radio.heard[3].remote_rssi_dbm == pytest.approx(-72.25)
    assert radio.heard[3].gps_xy == pytest.approx((5.0, 6.0), abs=0.02)
    assert radio.heard[3].gps_time_s == 2.5
    assert radio.traffic[9] == pytest.approx((50.0, 60.0), abs=0.02)
    assert neighbours[3] == wire.Neighbour(gps_reports=1, rssi_dbm=-71.5, rssi_reports=1,
                                           frames=1)
    assert 1 not in neighbours


def test_acks_count_gimbal_commands_apart():
    acks = wire.Acks(gimbal_sent=3)
    ok, no = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED
    for command, result in ((mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, ok),
                            (mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, no),
                            (mav.MAV_CMD_DO_PAUSE_CONTINUE, ok)):
        acks.add(mav.MAVLink_command_ack_message(command, result))
    assert (acks.accepted, acks.refused, acks.gimbal_accepted, acks.gimbal_refused) == (2, 1, 1, 1)
    assert acks.gimbal_unacked == 1


def test_the_learned_model_message_carries_the_scenario_sign_convention():
    model = RssiModel.datasheet(make_scenario()).learned(11.5, -12.0, math.radians(-12.0), 1.0)
    msg = roundtrip(wire.learned_model_message(3.0, 2, model, True), 1)
    assert msg.get_type() == "SWARM_LEARNED_MODEL" and msg.peer_sysid == 2 and msg.converged == 1
    assert (msg.gain_max_dbi, msg.gain_min_dbi) == (11.5, -12.0)
    assert msg.shift_deg == pytest.approx(12.0)  # a CCW model shift is clockwise-negative
    assert msg.time_usec == 3_000_000


def test_plate_and_avoidance_commands():
    cmd = roundtrip(wire.plate_command(4, 2, 0.0), 4)  # ENU east = compass 90
    assert (cmd.command, cmd.param2, cmd.param7) == (mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                                                     pytest.approx(90.0), 2)
    assert cmd.param5 == mav.GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME
    hold = roundtrip(wire.avoidance_command(4, Command("hold"), 1.0), 4)
    assert hold.command == mav.MAV_CMD_DO_PAUSE_CONTINUE and hold.param1 == 0.0
    vel = roundtrip(wire.avoidance_command(4, Command("velocity", 3.0, -2.0), 1.5), 4)
    assert (vel.vx, vel.vy) == (-2.0, 3.0)  # NED: north first, then east
    assert vel.type_mask == wire.VELOCITY_ONLY and vel.time_boot_ms == 1500


def test_estimate_message_packs_the_upper_triangle():
    cov = np.arange(9.0).reshape(3, 3)
    cov = cov + cov.T
    msg = roundtrip(wire.estimate_message(1.0, 2, np.array([1.0, 2.0, 0.5]), cov, None, 0.1, 0), 1)
    assert list(msg.covariance) == [0.0, 4.0, 8.0, 8.0, 12.0, 16.0]
    assert math.isnan(msg.speed_mps) and math.isnan(msg.gps_x_m) and msg.flags == 0


def test_read_radio_takes_the_relayed_doppler_velocity_and_named_values():
    lat, lon, alt = HOME.to_geodetic(5.0, 6.0, 100.0)

    def fix(vel: int, cog: int):
        return mav.MAVLink_gps_raw_int_message(0, mav.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
                                               int(round(lon * 1e7)), int(round(alt * 1e3)),
                                               100, 100, vel, cog, 8)

    for vel, cog, want in ((500, 9000, (5.0, 0.0)), (250, 18000, (0.0, -2.5)),
                           (0, wire.UINT16_MAX, (0.0, 0.0)), (wire.UINT16_MAX, 0, None)):
        heard = wire.read_radio([received(fix(vel, cog), 3)], 1, HOME, {}).heard[3]
        if want is None:
            assert heard.gps_velocity_xy is None
        else:
            assert heard.gps_velocity_xy == pytest.approx(want, abs=1e-12)
    named = [received(mav.MAVLink_named_value_float_message(1500, b"frm_hdg", 1.25), 4),
             received(mav.MAVLink_named_value_float_message(1500, b"frm_rate", -0.5), 4)]
    heard = wire.read_radio(named, 1, HOME, {}).heard[4]
    assert heard.named == {"frm_hdg": (1.25, 1.5), "frm_rate": (-0.5, 1.5)}
