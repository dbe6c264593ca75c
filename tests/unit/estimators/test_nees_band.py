"""The exact filter of `benchmarks/bench_nees_band.py`, and what the band test says of it.

Eight batches of 50 seeded runs (30 s at dt 0.5, sigma 1 m), as the issue's band test
takes them. The statistics (measured): a Kalman filter on a target that never
switches has mean NEES 2.0 and its batches are in the band on 86 % of steps on
average (0.30-1.00: the steps of a run are correlated, so a batch's fraction is
noisy); the exact Gaussian sum on a switching target (20 s mean hold) has mean NEES
2.0 too, yet its batches are in the band on 51 % of steps (0.43-0.62).
"""

from __future__ import annotations

import numpy as np

from benchmarks.bench_nees_band import GaussianSum, JumpModel
from estimators.consistency import average_band

RUNS, BATCHES, STEPS = 50, 8, 60


def _batches(hold_s: float, keep: int) -> tuple[float, list[float]]:
    model = JumpModel(0.5, hold_s=hold_s)
    means, bands = [], []
    for b in range(BATCHES):
        nees = np.empty((RUNS, STEPS))
        for r in range(RUNS):
            truth, fixes = model.path(np.random.default_rng(10_000 * b + r), STEPS)
            f = GaussianSum(model, keep)
            for k in range(STEPS):
                mu, cov = f.step(fixes[k])
                e = truth[k] - mu
                nees[r, k] = e @ np.linalg.solve(cov, e)
        means.append(nees.mean())
        bands.append(average_band(nees, 2).inside)
    return float(np.mean(means)), bands


def test_the_gaussian_sum_is_consistent_and_the_band_test_fails_it_on_a_switching_target():
    """Mean NEES within 2 +- 0.25 for both (about three standard errors of 400 runs:
    measured 1.96 and 2.03); the switching target's mean band fraction below 0.7, the
    Kalman filter's above 0.75. A wrong switch branch (its velocity variance, its
    weight) or Kalman step moves the mean NEES out of its bounds."""
    kf_mean, kf_bands = _batches(1e12, keep=1)
    sw_mean, sw_bands = _batches(20.0, keep=256)
    assert abs(kf_mean - 2.0) < 0.25, kf_mean
    assert abs(sw_mean - 2.0) < 0.25, sw_mean
    assert np.mean(kf_bands) > 0.75, kf_bands
    assert np.mean(sw_bands) < 0.7, sw_bands
