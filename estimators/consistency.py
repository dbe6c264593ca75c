"""Filter consistency over Monte Carlo runs: the run-averaged NEES against its chi-square band.

For ``runs`` independent runs of a consistent Gaussian filter on ``dof`` states, the
average NEES of a step is chi2(runs * dof) / runs; `average_band` says on which share
of the steps it lies inside the two-sided band, and below and above it (Bar-Shalom,
Li and Kirubarajan, section 5.4). A switching target's exact posterior is a mixture,
whose average falls below the band on most steps and above it after switches
(`benchmarks/bench_nees_band.py`): the band tests Gaussian posteriors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Band:
    inside: float  # share of steps whose run-averaged NEES is in the band
    below: float
    above: float


def average_band(nees: np.ndarray, dof: int, level: float = 0.95) -> Band:
    """``nees``: (runs, steps). The share of steps whose average over runs is in the band."""
    runs = nees.shape[0]
    lo, hi = stats.chi2.ppf([(1.0 - level) / 2.0, (1.0 + level) / 2.0], dof * runs) / runs
    avg = nees.mean(axis=0)
    below, above = float((avg < lo).mean()), float((avg > hi).mean())
    return Band(1.0 - below - above, below, above)
