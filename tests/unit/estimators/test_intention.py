"""Online intention estimation on a 10-minute smooth-turn run (MODELS.md 5.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimators.intention import IntentionEstimator, RunningStats
from estimators.neighbour import ManeuverPrior, NeighbourUkf
from tests.unit.estimators.paths import smooth_turn


def test_running_stats_match_numpy():
    rng = np.random.default_rng(1)
    xs = rng.normal(3.0, 2.0, size=50)
    st = RunningStats()
    for x in xs:
        st.add(float(x))
    assert st.mean == pytest.approx(xs.mean(), rel=1e-12)
    assert st.var == pytest.approx(xs.var(ddof=1), rel=1e-12)


def test_ten_minute_run_recovers_the_maneuver_distribution():
    """One seeded 10-minute run, GPS sigma 1 m at 10 Hz, the neighbour filter in GPS mode.

    The estimates are compared with the maneuvers the run actually drew (about
    30 segments), so the tolerances cover the estimator, not the luck of the
    draw. Measured over 16 seeds (ratio estimate / realised, mean +- sd):
    speed mean 1.003 +- 0.011, speed variance 0.77 +- 0.07, curvature mean
    offset 0.001 +- 0.001 /m, curvature variance 0.81 +- 0.24, mean hold
    1.03 +- 0.11. The variances are biased low because a segment shorter than
    the detector's settle + window (about 5 s, a quarter of the segments at a
    20 s mean hold) merges with its neighbour and averages two maneuvers.
    Tolerances: about three of those standard deviations around the measured
    mean ratio.
    """
    path = smooth_turn(seed=4, steps=6001)
    prior = ManeuverPrior.from_mobility(path.cfg)
    f = NeighbourUkf(tuple(path.truth[0]), prior, 0.1, "gps", 1.0)
    est = IntentionEstimator(prior, 0.1)
    for k in range(6000):
        res = f.step(tuple(path.gps[k + 1]), None, est.current_prior())
        est.update((k + 1) * 0.1, float(res.keep[3]), float(res.keep[4]))
    speed, curvature, holds = path.segments()
    e = est.estimate()
    assert e is not None and e.segments >= 15
    assert e.speed_mean_mps == pytest.approx(speed.mean(), rel=0.035)
    assert 0.55 < e.speed_var / speed.var(ddof=1) < 1.0
    # curvature sigma is 0.01 /m: the mean is good to a few tenths of it
    assert abs(e.curvature_mean_per_m - curvature.mean()) < 0.004
    assert 0.3 < e.curvature_var / curvature.var(ddof=1) < 1.6
    assert 0.7 < e.mean_hold_s / holds.mean() < 1.35
    # and the pdfs it feeds back to the MPCM points are the learned ones
    learned = est.current_prior()
    assert learned != prior
    assert learned.speed_mean == pytest.approx(e.speed_mean_mps)
    half = learned.speed_max_mps - learned.speed_mean
    assert half == pytest.approx(math.sqrt(3.0 * e.speed_var))


def test_until_enough_segments_the_scenario_prior_is_used():
    prior = ManeuverPrior(10.0, 15.0, 0.0, 1e-4, 20.0)
    est = IntentionEstimator(prior, 0.1)
    for k in range(100):  # 10 s of a constant maneuver: no switch, no segment
        assert not est.update(k * 0.1, 12.0, 0.05)
    assert est.estimate() is None
    assert est.current_prior() is prior
