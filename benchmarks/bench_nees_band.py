"""What the NEES band test of issue 16 says of an exact filter on a switching target.

Issue 16 asks the neighbour filter's 50-run average NEES to lie in its two-sided
95 % chi-square band on >= 90 % of steps. The IMM misses it at dt 0.1 and 0.5 s
(62 %), and so does a 20,000-particle filter of the same model; but that particle
filter needs a shrinkage kernel, which adds spread of its own, so it does not settle
whether an *exact* posterior would pass. This script settles it on a model where the
exact posterior can be computed: the smooth turn's switching reduced to one axis.

Model (docs/models.md 5.2 on a line): position and velocity; at each step, with
probability p = 1 - exp(-dt / hold), the velocity is redrawn from its prior
N(v_mean, v_var) before the step; otherwise it is kept; then x += v dt. The truth has
no other noise. Fixes z = x + N(0, sigma^2) every step.

Given the history of switches the model is linear and Gaussian, so the posterior is
a Gaussian sum over histories (`GaussianSum`): each component is a Kalman filter,
weighted by its history's probability and likelihood. Each step doubles the
components (switch or not); keeping the `keep` heaviest is exact up to the pruned
weight, which the script reports: at most 0.6-2.4 % of the mass in any step at the
default 1024 (a switch's time is poorly known, so many histories share the weight),
and the band fractions move by at most 0.05 between keep 256, 1024 and 4096.

Printed per dt, for the exact filter: the band fraction (steps whose 50-run average
NEES, 2 dof, lies in the band), the fractions below and above it, the mean NEES (2
for a consistent filter) and its standard error over runs, the median NEES (1.39 for
a chi-square posterior), and the largest mass pruned in a step.

    python benchmarks/bench_nees_band.py [--runs 50] [--dts 0.1,0.5,1.0] [--keep 1024]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from estimators.consistency import average_band  # noqa: E402


@dataclass(frozen=True)
class JumpModel:
    """Velocity redrawn from N(v_mean, v_var) with probability 1 - exp(-dt / hold) a step."""

    dt_s: float
    hold_s: float = 20.0
    v_mean: float = 12.5
    v_var: float = 25.0 / 12.0  # as U(10, 15)
    sigma_m: float = 1.0
    x_var0: float = 9.0  # the initial position's prior variance (3 m sd)

    @property
    def p_switch(self) -> float:
        return 1.0 - math.exp(-self.dt_s / self.hold_s)

    def path(self, rng: np.random.Generator, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Truth (steps, 2) after each step and the fixes (steps,) taken there; the initial
        state drawn from the filter's prior around 0."""
        x = rng.normal(0.0, math.sqrt(self.x_var0))
        v = rng.normal(self.v_mean, math.sqrt(self.v_var))
        truth, fixes = np.empty((steps, 2)), np.empty(steps)
        for k in range(steps):
            if rng.random() < self.p_switch:
                v = rng.normal(self.v_mean, math.sqrt(self.v_var))
            x += v * self.dt_s
            truth[k] = x, v
            fixes[k] = x + rng.normal(0.0, self.sigma_m)
        return truth, fixes


class GaussianSum:
    """The exact posterior of `JumpModel`, one Kalman filter per switch history, pruned to
    the ``keep`` heaviest after each step (`pruned`: the largest mass dropped in a step)."""

    def __init__(self, model: JumpModel, keep: int = 1024) -> None:
        self.m, self.keep = model, keep
        self.mean = np.array([[0.0, model.v_mean]])
        self.cov = np.array([[[model.x_var0, 0.0], [0.0, model.v_var]]])
        self.logw = np.zeros(1)
        self.pruned = 0.0

    def step(self, z: float) -> tuple[np.ndarray, np.ndarray]:
        m, dt = self.m, self.m.dt_s
        # children: kept velocity, or a fresh one from the prior (uncorrelated with x)
        kept_mean, kept_cov = self.mean, self.cov
        new_mean = np.stack([self.mean[:, 0], np.full(len(self.mean), m.v_mean)], axis=1)
        new_cov = np.zeros_like(self.cov)
        new_cov[:, 0, 0], new_cov[:, 1, 1] = self.cov[:, 0, 0], m.v_var
        mean = np.concatenate([kept_mean, new_mean])
        cov = np.concatenate([kept_cov, new_cov])
        logw = np.concatenate([self.logw + math.log1p(-m.p_switch),
                               self.logw + math.log(m.p_switch)])
        # predict: x += v dt
        f = np.array([[1.0, dt], [0.0, 1.0]])
        mean = mean @ f.T
        cov = f @ cov @ f.T
        # update with the fix (H = [1, 0])
        s = cov[:, 0, 0] + m.sigma_m**2
        innov = z - mean[:, 0]
        gain = cov[:, :, 0] / s[:, None]
        mean = mean + gain * innov[:, None]
        cov = cov - gain[:, :, None] * cov[:, None, 0, :]
        logw = logw - 0.5 * (np.log(2.0 * math.pi * s) + innov**2 / s)
        logw -= logw.max()
        w = np.exp(logw)
        w /= w.sum()
        if len(w) > self.keep:
            top = np.argpartition(-w, self.keep)[:self.keep]
            self.pruned = max(self.pruned, 1.0 - float(w[top].sum()))
            mean, cov, w = mean[top], cov[top], w[top] / w[top].sum()
        self.mean, self.cov, self.logw = mean, cov, np.log(w)
        mu = w @ mean
        d = mean - mu
        return mu, np.einsum("k,kij->ij", w, cov + d[:, :, None] * d[:, None, :])


def evaluate(dt_s: float, runs: int, keep: int = 1024, duration_s: float = 30.0) -> dict:
    model = JumpModel(dt_s)
    steps = int(round(duration_s / dt_s))
    nees = np.empty((runs, steps))
    pruned = 0.0
    for r in range(runs):
        truth, fixes = model.path(np.random.default_rng(700 + r), steps)
        f = GaussianSum(model, keep)
        for k in range(steps):
            mu, cov = f.step(fixes[k])
            e = truth[k] - mu
            nees[r, k] = float(e @ np.linalg.solve(cov, e))
        pruned = max(pruned, f.pruned)
    band = average_band(nees, 2)
    return {"dt_s": dt_s, "runs": runs, "band": band.inside,
            "below": band.below, "above": band.above,
            "mean_nees": float(nees.mean()), "median_nees": float(np.median(nees)),
            "mean_nees_se": float(nees.mean(axis=1).std(ddof=1) / math.sqrt(runs)),
            "max_pruned_mass": pruned}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--dts", default="0.1,0.5,1.0")
    ap.add_argument("--keep", type=int, default=1024)
    args = ap.parse_args()
    print(f"{'dt':>5} {'band':>5} {'below':>6} {'above':>6} {'mean':>5} {'se':>5} "
          f"{'median':>6} {'pruned':>8}")
    rows = []
    for dt_s in (float(x) for x in args.dts.split(",")):
        row = evaluate(dt_s, args.runs, args.keep)
        rows.append(row)
        print(f"{dt_s:5.2f} {row['band']:5.2f} {row['below']:6.2f} {row['above']:6.2f} "
              f"{row['mean_nees']:5.2f} {row['mean_nees_se']:5.2f} {row['median_nees']:6.2f} "
              f"{row['max_pruned_mass']:8.1e}", flush=True)
    out = ROOT / "benchmarks" / "results" / "bench_nees_band.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
