"""GPS statistics and denial; the vehicle state machine driven by commands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.random_streams import GPS, MOBILITY, stream
from comms.scenario import DenialWindow, GpsConfig
from comms.timebase import interval_ticks
from tests.conftest import make_scenario
from vehicles import gps, sim
from vehicles.kinematics import Pose


def test_gps_noise_has_the_configured_sigma_and_mean_distance_error():
    cfg = GpsConfig(sigma_m=2.0)
    rng = np.random.default_rng(4)
    pose = Pose(10.0, -5.0, 100.0, 0.0)
    fixes = [gps.sample(cfg, pose, 0.0, 1, rng) for _ in range(50_000)]
    ex = np.array([f.x_m - 10.0 for f in fixes])
    ey = np.array([f.y_m + 5.0 for f in fixes])
    # 50,000 samples: relative standard error of a std estimate ~ 1/sqrt(2n) = 0.3 %
    assert ex.std() == pytest.approx(2.0, rel=0.02)
    assert ey.std() == pytest.approx(2.0, rel=0.02)
    assert abs(ex.mean()) < 0.05 and abs(ey.mean()) < 0.05
    assert np.hypot(ex, ey).mean() == pytest.approx(2.0 * math.sqrt(math.pi / 2), rel=0.02)


def test_denied_gps_gives_no_fix_only_inside_the_window_and_for_named_sysids():
    cfg = GpsConfig(denied=(DenialWindow(5.0, 8.0, (2,)),))
    rng = np.random.default_rng(0)
    pose = Pose(0, 0, 0, 0)
    assert gps.sample(cfg, pose, 6.0, 2, rng) is None
    assert gps.sample(cfg, pose, 6.0, 1, rng) is not None
    assert gps.sample(cfg, pose, 8.0, 2, rng) is not None
    assert gps.sample(cfg, pose, 4.99, 2, rng) is not None


def test_interval_ticks():
    assert interval_ticks(10.0, 0.1) == 1
    assert interval_ticks(1.0, 0.1) == 10
    assert interval_ticks(0.0, 0.1) == 0


def _streams(scn, sysid):
    return sim.Streams(stream(scn.run.seed, sysid, MOBILITY), stream(scn.run.seed, sysid, GPS))


def test_vehicle_nav_solution_dead_reckons_while_denied_and_never_equals_truth():
    scn = make_scenario(gps={"sigma_m": 1.0, "denied": [{"start_s": 1.0, "end_s": 2.0}]})
    st = _streams(scn, 1)
    s = sim.initial_state(scn, 1, st)
    errors = []
    for _ in range(25):
        s = sim.advance(scn, sim.refresh(s), st)
        errors.append(math.hypot(s.nav.x_m - s.pose.x_m, s.nav.y_m - s.pose.y_m))
        if 1.0 <= s.t_s < 2.0:
            assert s.fix is None and not s.nav.gps_ok
        else:
            assert s.fix is not None and s.nav.gps_ok
    assert all(e > 0 for e in errors)  # the flight controller reports estimates, not truth


def test_hold_and_velocity_override_then_the_intent_resumes():
    scn = make_scenario()
    st = _streams(scn, 1)
    s = sim.initial_state(scn, 1, st)
    s = sim.refresh(sim.command_hold(s, True))
    x0 = s.pose.x_m
    for _ in range(5):
        s = sim.advance(scn, sim.refresh(s), st)
    assert s.pose.x_m == x0 and s.maneuver.speed_mps == 0.0 and s.control_mode == sim.MODE_HOLD
    s = sim.refresh(sim.command_velocity(s, 0.0, 3.0, 1.0))  # 3 m/s north for 1 s
    y0 = s.pose.y_m
    for _ in range(10):
        s = sim.advance(scn, sim.refresh(s), st)
    assert s.pose.y_m == pytest.approx(y0 + 3.0, abs=1e-9)
    assert s.control_mode == sim.MODE_MOBILITY  # expired at 1 s: the mobility intent flies
    assert s.maneuver == s.intent and s.maneuver.speed_mps >= 10.0
