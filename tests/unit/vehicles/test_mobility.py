"""Statistics of the mobility models, kinematics and plates (docs/models.md sections 1-2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from comms.angles import wrap_angle
from comms.scenario import Airspace, Mobility
from vehicles import mobility, plates
from vehicles.kinematics import Pose, apply_heading, integrate
from vehicles.mobility import Maneuver

ST = Mobility(model="smooth_turn", speed_min_mps=10.0, speed_max_mps=15.0,
              curvature_sigma_per_m=0.01, mean_hold_s=20.0)


def run_smooth_turn(cfg: Mobility, steps: int, dt: float, seed: int = 3):
    rng = np.random.default_rng(seed)
    state = mobility.initial(cfg, rng)
    holds, speeds, curvatures = [], [state.speed_mps], [state.curvature_per_m]
    since = 0
    for _ in range(steps):
        new, _m = mobility.step(cfg, state, rng, dt)
        since += 1
        if new.switches != state.switches:
            holds.append(since * dt)
            since = 0
            speeds.append(new.speed_mps)
            curvatures.append(new.curvature_per_m)
        state = new
    return np.array(holds), np.array(speeds), np.array(curvatures)


def test_smooth_turn_holding_time_is_exponential_with_the_configured_mean():
    holds, _, _ = run_smooth_turn(ST, 400_000, 0.1)
    # ~2,000 switches: the standard error of the mean is 20 s / sqrt(2000) = 0.45 s.
    # Discretisation adds dt/2 to the geometric mean of the exact per-step hazard.
    assert len(holds) > 1500
    assert abs(holds.mean() - (20.0 + 0.05)) < 4 * 20.0 / math.sqrt(len(holds))
    # shape: Kolmogorov-Smirnov against the exponential (dt is small next to the mean)
    assert stats.kstest(holds, "expon", args=(0, 20.0)).pvalue > 0.001


def test_first_order_switch_probability_is_dt_over_mean():
    cfg = Mobility(**{**ST.__dict__, "switch": "first_order"})
    assert mobility.switch_probability(cfg, 0.1) == pytest.approx(0.1 / 20.0)
    assert mobility.switch_probability(ST, 0.1) == pytest.approx(1 - math.exp(-0.1 / 20.0))


def test_smooth_turn_speed_uniform_and_curvature_normal():
    cfg = Mobility(**{**ST.__dict__, "mean_hold_s": 0.5})
    _, speeds, curvatures = run_smooth_turn(cfg, 50_000, 0.1)
    assert speeds.min() >= 10.0 and speeds.max() <= 15.0
    assert stats.kstest(speeds, "uniform", args=(10.0, 5.0)).pvalue > 0.001
    assert stats.kstest(curvatures, "norm", args=(0.0, 0.01)).pvalue > 0.001


def test_smooth_turn_maneuver_turn_rate_is_speed_times_curvature():
    rng = np.random.default_rng(1)
    state = mobility.initial(ST, rng)
    state, m = mobility.step(ST, state, rng, 0.1)
    assert m.turn_rate_rps == pytest.approx(state.speed_mps * state.curvature_per_m)
    assert m.heading_rad is None


def test_random_direction_node_distribution_is_uniform_on_the_torus():
    cfg = Mobility(model="random_direction", speed_mps=1.0, travel_steps=1)
    box = Airspace("torus", 20.0)
    rng = np.random.default_rng(11)
    xs, ys = [], []
    # 300 walkers from one corner; a 1 m step diffuses sqrt(k) m in k steps, so samples
    # 300 steps apart (17 m in a 20 m box) are close to independent, and by step 300 the
    # start is forgotten
    for _ in range(300):
        state = mobility.initial(cfg, rng)
        pose = Pose(0.5, 0.5, 0.0, 0.0)
        for k in range(1, 901):
            state, m = mobility.step(cfg, state, rng, 1.0)
            pose = integrate(apply_heading(pose, m), m, 1.0, box)
            if k % 300 == 0:
                xs.append(pose.x_m)
                ys.append(pose.y_m)
    assert 0.0 <= min(xs) and max(xs) < 20.0 and 0.0 <= min(ys) and max(ys) < 20.0
    counts, _, _ = np.histogram2d(xs, ys, bins=4, range=[[0, 20], [0, 20]])
    # chi-square against uniform over 16 cells (900 samples, ~56 a cell), 0.1 % level
    assert stats.chisquare(counts.ravel()).pvalue > 0.001


def test_random_direction_keeps_heading_for_travel_steps():
    cfg = Mobility(model="random_direction", speed_mps=2.0, travel_steps=5)
    rng = np.random.default_rng(5)
    state = mobility.initial(cfg, rng)
    headings = []
    for _ in range(20):
        state, m = mobility.step(cfg, state, rng, 0.1)
        headings.append(m.heading_rad)
    for block in range(4):
        assert len(set(headings[5 * block:5 * block + 5])) == 1
    assert len(set(headings)) == 4


def test_hold_does_not_move():
    state, m = mobility.step(Mobility(model="hold"), mobility.HoldState(),
                             np.random.default_rng(0), 0.1)
    assert m.speed_mps == 0.0


def test_kinematics_constant_turn_closes_a_circle_of_radius_one_over_kappa():
    v, kappa, dt = 12.0, 0.02, 0.001
    pose = Pose(0.0, 0.0, 50.0, 0.0)
    m = Maneuver(v, v * kappa)
    steps = int(round(2 * math.pi / (v * kappa) / dt))
    max_y = 0.0
    for _ in range(steps):
        pose = integrate(pose, m, dt, Airspace())
        max_y = max(max_y, pose.y_m)
    assert math.hypot(pose.x_m, pose.y_m) < 0.1  # back at the start
    assert max_y == pytest.approx(2.0 / kappa, rel=1e-3)  # the diameter
    assert pose.z_m == 50.0


def test_kinematics_matches_the_discrete_equations():
    pose = Pose(1.0, 2.0, 0.0, 0.3)
    m = Maneuver(10.0, 0.5)
    nxt = integrate(pose, m, 0.1, Airspace())
    assert nxt.x_m == pytest.approx(1.0 + 10.0 * math.cos(0.3) * 0.1, abs=1e-12)
    assert nxt.y_m == pytest.approx(2.0 + 10.0 * math.sin(0.3) * 0.1, abs=1e-12)
    assert nxt.heading_rad == pytest.approx(0.35, abs=1e-12)


def test_torus_wraps_to_the_opposite_side_with_the_same_velocity():
    box = Airspace("torus", 100.0)
    pose = Pose(99.5, 50.0, 0.0, 0.0)
    nxt = integrate(pose, Maneuver(1.0), 1.0, box)
    assert nxt.x_m == pytest.approx(0.5)
    assert nxt.heading_rad == 0.0


def test_plate_rate_is_limited_and_target_reached_without_overshoot():
    rate_max = math.radians(90.0)
    p = plates.command_yaw(plates.Plate(1, 2, 0.0), math.radians(45.0), world_frame=False)
    yaws = []
    for _ in range(10):
        p = plates.advance(p, 0.0, 0.0, 0.1, rate_max)
        yaws.append(p.yaw_body_rad)
        assert abs(p.last_rate_rps) <= rate_max + 1e-12
    # 45 deg at 90 deg/s takes 0.5 s: 5 steps of 9 deg, then it stays
    assert yaws[4] == pytest.approx(math.radians(45.0))
    assert yaws[-1] == pytest.approx(math.radians(45.0))
    assert yaws[0] == pytest.approx(math.radians(9.0))


def test_plate_rate_command_is_clipped():
    p = plates.command_rate(plates.Plate(1, 2, 0.0), math.radians(500.0))
    p = plates.advance(p, 0.0, 0.0, 0.1, math.radians(90.0))
    assert p.last_rate_rps == pytest.approx(math.radians(90.0))


def test_world_locked_plate_compensates_the_body_turn():
    rate_max = math.radians(90.0)
    p = plates.command_yaw(plates.Plate(1, 2, 0.0), 0.0, world_frame=True)
    heading, turn = 0.0, math.radians(20.0)  # body turns at 20 deg/s, within the limit
    for _ in range(50):
        p = plates.advance(p, heading, turn, 0.1, rate_max)
        heading = wrap_angle(heading + turn * 0.1)
        assert abs(p.heading_world(heading)) < 1e-9  # boresight stays on East
