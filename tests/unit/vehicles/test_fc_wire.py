"""vehicles.fc_wire: the flight controller's MAVLink boundary, units and setpoint rules."""

from __future__ import annotations

import math

from comms.codec import Encoder, decode
from comms.commands import VELOCITY_ONLY, pause_continue
from comms.dialect import swarmlink as mav
from comms.geo import home_of
from comms.random_streams import GPS, MOBILITY, stream
from tests.conftest import make_scenario
from vehicles import fc_wire, sim


def state(scn):
    return sim.initial_state(scn, 1, sim.Streams(stream(1, 1, MOBILITY), stream(1, 1, GPS)))


def test_global_position_in_mavlink_units():
    scn = make_scenario()
    s = state(scn)._replace(t_s=12.3456)
    msg, = decode(fc_wire.telemetry(scn, s, "GLOBAL_POSITION_INT", Encoder(1, 1)))
    n = s.nav
    lat, lon, alt = home_of(scn.world).to_geodetic(n.x_m, n.y_m, n.z_m)
    assert msg.get_type() == "GLOBAL_POSITION_INT"
    assert (msg.time_boot_ms, msg.lat, msg.lon, msg.alt, msg.relative_alt) == (
        12346, round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0), round(n.z_m * 1000.0))
    assert (msg.vx, msg.vy) == (round(n.vy_mps * 100.0), round(n.vx_mps * 100.0))  # NED
    assert msg.hdg == round((90.0 - math.degrees(s.pose.heading_rad)) % 360.0 * 100.0) % 36000


def test_a_setpoint_needs_its_position_ignored_and_the_local_ned_frame():
    scn = make_scenario()
    s = state(scn)

    def setpoint(mask, frame=mav.MAV_FRAME_LOCAL_NED):
        return mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, frame, mask, 0, 0, 0, 3.0, 4.0, 0, 0, 0, 0, 0, 0)

    ok = fc_wire.handle(scn, s, [setpoint(VELOCITY_ONLY)])
    assert ok.state is not s and not ok.replies
    for bad in (setpoint(VELOCITY_ONLY & ~mav.POSITION_TARGET_TYPEMASK_X_IGNORE),
                setpoint(VELOCITY_ONLY, mav.MAV_FRAME_GLOBAL)):
        res = fc_wire.handle(scn, s, [bad])
        assert res.state is s
        assert [r.text for r in res.replies] == [
            "only LOCAL_NED velocity or acceleration setpoints"]


def test_hold_is_acked_and_the_ground_station_heartbeat_is_recognised():
    scn = make_scenario()
    res = fc_wire.handle(scn, state(scn), [pause_continue(1, resume=False)])
    acks = [r for r in res.replies if r.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [(mav.MAV_CMD_DO_PAUSE_CONTINUE,
                                                      mav.MAV_RESULT_ACCEPTED)]
    assert res.state.hold
    gcs = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, 8, 0, 0, 4, 3)
    uav = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_FIXED_WING, 3, 0, 0, 4, 3)
    assert fc_wire.gcs_heartbeat_in([uav, gcs]) and not fc_wire.gcs_heartbeat_in([uav])
    report = fc_wire.signing_report(1.5, 3)
    assert (report.name, report.value, report.time_boot_ms) == ("sig_rej", 3, 1500)
