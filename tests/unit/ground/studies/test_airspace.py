"""Airspace theory against numerical integration, and the engine against theory (seeded)."""

from __future__ import annotations

import math

import pytest
from scipy import integrate

from ground.studies.airspace import theory as th
from ground.studies.airspace.engine import AirspaceParams, simulate

B = 20.0


def test_distance_pdf_integrates_to_one_and_matches_the_pair_probability():
    total, _ = integrate.quad(lambda d: th.distance_pdf([d], B)[0], 0, B / math.sqrt(2),
                              points=[B / 2], limit=200)
    assert total == pytest.approx(1.0, abs=1e-6)
    p2, _ = integrate.quad(lambda d: th.distance_pdf([d], B)[0], 0, 1.0)
    assert p2 == pytest.approx(th.pair_collision(1.0, B), rel=1e-9)


def test_distance_pdf_matches_monte_carlo_of_uniform_points():
    import numpy as np

    rng = np.random.default_rng(2)
    a, b = rng.uniform(0, B, (200_000, 2)), rng.uniform(0, B, (200_000, 2))
    d = np.abs(a - b)
    d = np.minimum(d, B - d)
    dist = np.hypot(d[:, 0], d[:, 1])
    hist, edges = np.histogram(dist, bins=28, range=(0, B / math.sqrt(2)), density=True)
    centres = 0.5 * (edges[1:] + edges[:-1])
    # 200,000 samples in 28 bins: relative error per bin <~ 3 % where the density is large
    big = th.distance_pdf(centres, B) > 0.03
    assert np.allclose(hist[big], th.distance_pdf(centres, B)[big], rtol=0.05)


def test_fleet_probability_and_capacity_are_consistent():
    p2 = th.pair_collision(1.0, B)
    assert th.fleet_collision(2, 1.0, B) == pytest.approx(p2)
    n = th.capacity(0.05, 1.0, B)
    assert th.fleet_collision(n, 1.0, B) <= 0.05 < th.fleet_collision(n + 1, 1.0, B)
    m = th.stop_capacity_bound(0.05, 1.0, 3.0, 1.0, B)
    assert th.stop_fleet_bound(m, 1.0, 3.0, 1.0, B) <= 0.05 < \
        th.stop_fleet_bound(m + 1, 1.0, 3.0, 1.0, B)


# d_c = 1 < d_o - V = 2, as section 7 requires for the sense-and-stop bound
P = AirspaceParams(box_m=B, speed_mps=1.0, sense_m=3.0, collide_m=1.0, steps=400_000, seed=1)


@pytest.mark.parametrize("n", [2, 6])
def test_without_protocol_the_collision_probability_agrees_with_theory(n):
    res = simulate("none", n, P)
    lo, hi = res.ci95
    assert lo <= th.fleet_collision(n, 1.0, B) <= hi, (res.collision_probability, res.ci95)


def test_sense_and_stop_doubles_the_density_inside_the_sensing_range_and_obeys_the_bound():
    res = simulate("stop", 2, P)
    ratio = res.density_ratio((0.0, P.sense_m - P.speed_mps), (P.sense_m + P.speed_mps, 10.0))
    assert ratio == pytest.approx(2.0, rel=0.10)
    # the bound is tight (the density ratio is 2 where it is derived): the seeded estimate
    # sits a few per cent below it
    assert res.collision_probability < th.stop_pair_bound(1.0, 3.0, 1.0, B)
    none = simulate("none", 2, P)
    assert none.density_ratio((0.0, 2.0), (4.0, 10.0)) == pytest.approx(1.0, rel=0.05)


def test_turn_and_reverse_collide_less_than_no_protocol():
    base = simulate("none", 4, P)
    for proto in ("turn", "reverse"):
        res = simulate(proto, 4, P)
        assert res.ci95[1] < base.ci95[0], proto


def test_the_closed_forms_hold_for_a_small_disc_in_a_large_box():
    """1 - P_2 rounds to 1 here: log1p and expm1 keep what plain logs lost (the capacity
    divided by zero, found by make fuzz; the fleet probability was exactly 0)."""
    p2 = math.pi * 1e-5**2 / 1e5**2
    assert th.fleet_collision(10, 1e-5, 1e5) == pytest.approx(45 * p2, rel=1e-9)
    n = th.capacity(0.05, 1e-3, 1e4)
    assert th.fleet_collision(n, 1e-3, 1e4) <= 0.05 < th.fleet_collision(n + 1, 1e-3, 1e4)
