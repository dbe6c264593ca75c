"""What a companion's antennas do before any frame has arrived."""

from __future__ import annotations

import math

import pytest

from comms.angles import wrap_angle
from comms.scenario import load_scenario
from comms.scenario.generate import shifted_pair
from controllers.antenna import AntennaControl
from controllers.builtin_apps import navigation_of, neighbours_of
from estimators.onboard import OnboardEstimators, OwnInputs


@pytest.mark.parametrize("controller", ["gps_align", "mpcm_pi"])
def test_with_no_frame_yet_the_plate_turns_towards_the_launch_plan(controller):
    """Plates 55-75 deg off at t = 0 and no relayed fix (the link is down because of it):
    the launch plan is each neighbour's first fix, so both controllers turn the plate
    towards it at the rate limit instead of waiting for a frame that cannot come (measured
    before: gps_align never moved, and the link never came up)."""
    scn = load_scenario("acda_pair", shifted_pair(1, 0.1, controller))
    est = OnboardEstimators(scn, 1)
    ctl = AntennaControl(scn, 1, controller)
    mount = scn.vehicle(1).antennas[0]
    start = scn.vehicle(1).start
    heading = math.radians(90.0 - start.heading_deg)  # compass to ENU
    yaw = -math.radians(mount.yaw_deg)  # clockwise body yaw to counter-clockwise
    peer = scn.vehicle(2).start
    bearing = math.atan2(peer.y_m - start.y_m, peer.x_m - start.x_m)
    theta = wrap_angle(heading + yaw)
    off = abs(wrap_angle(bearing - theta))
    assert off > math.radians(45.0)
    for t_s in (0.0, 0.1):  # the neighbour filter's first step lands on t = 0 at tick 0.1
        est.own_step(OwnInputs(t_s, (start.x_m, start.y_m), heading, 0.0, 0.0, {2: yaw}))
        est.neighbour_step(2, t_s, None, None, None)
    cmds = ctl.decide(0.1, 0.0, 0.0, {}, {}, {}, navigation_of(est), neighbours_of(est))
    assert len(cmds) == 1
    turn = wrap_angle(cmds[0].heading_rad - theta)
    assert math.copysign(1.0, turn) == math.copysign(1.0, wrap_angle(bearing - theta))
    if controller == "gps_align":
        assert cmds[0].heading_rad == pytest.approx(bearing, abs=1e-9)
    else:  # at most one tick of the 90 deg/s plate (less the learning dither's start)
        assert math.radians(3.0) < abs(turn) <= math.radians(90.0) * 0.1 + 1e-9
