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


def test_a_sample_waits_a_tick_for_the_neighbours_heading_at_its_reading():
    """The neighbour sends its plate's heading (``ant1``) at the tick of a reading; it is
    heard a tick later, so the learner gets each sample then, with that heading, and the
    shift the neighbour shares (``shf1``). A heading stamped at another tick is not the
    reading's (a lost frame): the sample then carries none."""
    scn = load_scenario("acda_pair", shifted_pair(1, 0.1, "mpcm_pi"))
    est = OnboardEstimators(scn, 1)
    ctl = AntennaControl(scn, 1, "mpcm_pi")
    learner = ctl.learners[2]
    start, peer = scn.vehicle(1).start, scn.vehicle(2).start
    fix = (peer.x_m, peer.y_m)
    heading = math.radians(90.0 - start.heading_deg)
    ticks = [round(4.0 + 0.1 * k, 1) for k in range(4)]  # after the settling, own slot
    assert all(learner.in_slot(t) for t in ticks) and ticks[0] >= learner.settle_s
    named = [{}, {"ant1": (2.5, ticks[0]), "shf1": (0.3, ticks[0])},
             {"ant1": (2.6, ticks[0])}, {}]  # the third tick's heading is stale
    for k, t_s in enumerate(ticks):
        est.own_step(OwnInputs(t_s, (start.x_m, start.y_m), heading, 0.0, 0.0, {2: 0.0}))
        est.neighbour_step(2, t_s, fix, t_s - 0.1, -60.0)
        ctl.decide(t_s, 12.0, 0.0, {2: -60.0 - k}, {2: fix}, {2: -61.0}, navigation_of(est),
                   neighbours_of(est), {2: named[k]})
    got = [(s.rssi_dbm, s.peer_antenna_rad) for s in learner.samples]
    assert got == [(-60.0, 2.5), (-61.0, 2.5), (-61.0, None), (-61.0, None), (-62.0, None),
                   (-61.0, None)]  # each tick's own reading, then the neighbour's of us
    assert learner.peer_shift_rad == 0.3
