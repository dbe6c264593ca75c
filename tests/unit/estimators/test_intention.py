"""Online intention estimation on a 10-minute smooth-turn run (docs/models.md 5.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimators.intention import (
    IntentionEstimate,
    IntentionEstimator,
    RunningStats,
    predictive_prior,
)
from estimators.neighbour import ManeuverPrior, NeighbourUkf
from tests.helpers.paths import smooth_turn


def test_running_stats_match_numpy():
    rng = np.random.default_rng(1)
    xs = rng.normal(3.0, 2.0, size=50)
    st = RunningStats()
    for x in xs:
        st.add(float(x))
    assert st.mean == pytest.approx(xs.mean(), rel=1e-12)
    assert st.var == pytest.approx(xs.var(ddof=1), rel=1e-12)


def _ten_minutes(seed: int, dt_s: float = 0.1):
    """The intention estimate after 10 minutes and the maneuvers the run actually drew."""
    steps = int(round(600.0 / dt_s))
    path = smooth_turn(seed=seed, steps=steps + 1, dt_s=dt_s)
    prior = ManeuverPrior.from_mobility(path.cfg)
    f = NeighbourUkf(tuple(path.truth[0]), prior, dt_s, "gps", 1.0)
    est = IntentionEstimator(prior, dt_s)
    for k in range(steps):
        res = f.step(tuple(path.gps[k + 1]), None, est.current_prior())
        est.update((k + 1) * dt_s, float(res.keep[3]), float(res.keep[4]))
    return est, prior, path.segments()


def test_ten_minute_run_recovers_the_maneuver_distribution():
    """One seeded 10-minute run, GPS sigma 1 m at 10 Hz, the neighbour filter in GPS mode.

    The estimates are compared with the maneuvers the run actually drew (about
    30 segments), so the tolerances cover the estimator, not the luck of the
    draw. Over 16 seeds (the slow test below; ratio estimate / realised, mean
    +- sd): speed mean 1.000 +- 0.010, speed variance 0.97 +- 0.08, curvature
    variance 1.04 +- 0.20, mean hold 1.01 +- 0.11. This seed's tolerances are
    about three of those standard deviations.
    """
    est, prior, (speed, curvature, holds) = _ten_minutes(seed=4)
    e = est.estimate()
    assert e is not None and e.segments >= 15
    assert e.speed_mean_mps == pytest.approx(speed.mean(), rel=0.035)
    assert 0.72 < e.speed_var / speed.var(ddof=1) < 1.22
    # curvature sigma is 0.01 /m: the mean is good to a few tenths of it
    assert abs(e.curvature_mean_per_m - curvature.mean()) < 0.004
    assert 0.45 < e.curvature_var / curvature.var(ddof=1) < 1.65
    assert 0.7 < e.mean_hold_s / holds.mean() < 1.35
    # and the pdfs it feeds back to the MPCM points are the learned ones, the scenario's
    # weighing as 3 of the segments
    learned = est.current_prior()
    assert learned == predictive_prior(prior, e)
    assert learned.speed_mean == pytest.approx(e.speed_mean_mps, rel=0.01)
    half = learned.speed_max_mps - learned.speed_mean
    assert half == pytest.approx(math.sqrt(3.0 * e.speed_var), rel=0.05)
    assert learned.curvature_var == pytest.approx(e.curvature_var, rel=0.1)


def test_the_predictive_pdfs_weigh_the_declared_ones_as_three_segments():
    """The conjugate combination of `predictive_prior`, by hand: three segments that
    happened to agree (a sample variance near 0, the chi-square's low tail) leave the next
    maneuver's variance at 0.875 x the declared (s_n^2 = s0^2 / 2, then x 7/6 x 6/4), not
    near 0; 3000 segments leave the learned moments."""
    declared = ManeuverPrior(10.0, 15.0, 0.0, 1e-4, 20.0)
    agreed = IntentionEstimate(12.5, 1e-6, 0.0, 1e-9, 20.0, 3)
    p = predictive_prior(declared, agreed)
    assert p.curvature_var == pytest.approx(1e-4 * 0.875, rel=1e-4)
    assert p.speed_var == pytest.approx(declared.speed_var * 0.875, rel=1e-3)
    assert p.mean_hold_s == pytest.approx(20.0)
    # a learned mean away from the declared one: the spread between them counts
    shifted = predictive_prior(declared, IntentionEstimate(12.5, 1e-6, 0.02, 1e-9, 4.0, 3))
    assert shifted.curvature_mean_per_m == pytest.approx(0.01)
    s2 = (3 * 1e-4 + 2 * 1e-9 + 1.5 * 0.02**2) / 6
    assert shifted.curvature_var == pytest.approx(s2 * 7 / 6 * 6 / 4, rel=1e-9)
    assert shifted.mean_hold_s == pytest.approx(12.0)
    many = predictive_prior(declared, IntentionEstimate(13.0, 0.5, 0.003, 4e-5, 15.0, 3000))
    assert many.speed_mean == pytest.approx(13.0, rel=1e-3)
    assert many.curvature_var == pytest.approx(4e-5, rel=0.02)
    assert many.mean_hold_s == pytest.approx(15.0, rel=1e-2)


@pytest.mark.slow  # 16 runs of 10 minutes: about 35 s
def test_sixteen_seeds_are_unbiased_within_ten_percent():
    """Issue 16's acceptance: over 16 seeds x 10 min at dt 0.1, the mean ratios
    estimate / realised of the speed and curvature variances and the mean hold lie
    within +-10 %. Measured: 0.965, 1.041 and 1.013 (the merged-segment factor of
    the module docstring is 0.992 of that; the rest came from sampling the kept mode)."""
    ratios = []
    for seed in range(16):
        est, _, (speed, curvature, holds) = _ten_minutes(seed)
        e = est.estimate()
        ratios.append((e.speed_var / speed.var(ddof=1), e.curvature_var / curvature.var(ddof=1),
                       e.mean_hold_s / holds.mean()))
    mean = np.mean(ratios, axis=0)
    assert np.all(np.abs(mean - 1.0) <= 0.10), mean


def test_merge_factor_is_the_docstring_formula():
    est = IntentionEstimator(ManeuverPrior(10.0, 15.0, 0.0, 1e-4, 20.0), 0.1)
    b, w, h = 3.0, 1.0, 20.0
    expected = 1.0 - 2.0 * math.exp(-b / h) * (1.0 - math.exp(-2.0 * w / h)) * w / (w + h)
    assert est.merge_factor(h) == pytest.approx(expected, rel=1e-12)
    assert est.merge_factor(h) == pytest.approx(0.992, abs=5e-4)
    assert est.merge_factor(math.inf) == 1.0
    # a longer window merges more: the factor falls
    assert IntentionEstimator(est.prior, 0.1, window_s=2.0).merge_factor(h) < est.merge_factor(h)


def test_until_enough_segments_the_scenario_prior_is_used():
    prior = ManeuverPrior(10.0, 15.0, 0.0, 1e-4, 20.0)
    est = IntentionEstimator(prior, 0.1)
    for k in range(100):  # 10 s of a constant maneuver: no switch, no segment
        assert not est.update(k * 0.1, 12.0, 0.05)
    assert est.estimate() is None
    assert est.current_prior() is prior
