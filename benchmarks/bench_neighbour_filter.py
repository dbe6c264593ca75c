"""Consistency and accuracy of the neighbour IMM at several step sizes (issue 16, deliverable 3).

The acceptance setting: smooth-turn paths at 10-15 m/s, GPS sigma 1 m, 50 seeded
runs of 30 s, GPS mode. Prints, per dt and filter:

* ``band``: steps whose 50-run average NEES (pose, 3 dof) lies in the two-sided
  95 % band of that average (target >= 90 %), and the fractions below and above;
* ``mean``: the mean NEES (3 for a consistent filter);
* ``err/raw``: mean position error over mean raw GPS error (targets 0.45 at dt 0.1
  and 0.70 at dt 1);
* ``ms``: time per step.

Filters: ``imm`` (the default), ``imm r=1`` (settle_s -> 0: a switch hypothesis
kept apart for one step, near the first-order mixture it replaced), and
``told switches``: the same IMM told on which steps the neighbour switched (not to
what): a bound on what any switch detector can add; ``particles N``: a bootstrap
particle filter on the same model (`ParticleReference`), the near-exact Bayesian
posterior: the consistency any filter can expect of the band test.

    python benchmarks/bench_neighbour_filter.py [--runs 50] [--dts 0.1,0.5,1.0]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.angles import wrap_angle  # noqa: E402
from comms.geometry import unicycle_step  # noqa: E402
from estimators.consistency import average_band  # noqa: E402
from estimators.neighbour import J, ManeuverPrior, NeighbourUkf  # noqa: E402
from tests.helpers.paths import smooth_turn  # noqa: E402

PRIOR = ManeuverPrior(10.0, 15.0, 0.0, 0.01**2, 20.0)


class ToldSwitches(NeighbourUkf):
    """The IMM with the switch steps given: all weight on J when one happens, else on K."""

    switched = False

    def _mixing(self, p_switch: float):
        cbar = np.zeros(len(self.mu))
        cbar[J if self.switched else 0] = 1.0
        return cbar, np.repeat(self.mu[:, None], len(self.mu), axis=1)


class ParticleReference:
    """A bootstrap particle filter on the IMM's own model, as a near-exact reference (issue 16):
    the switching of docs/models.md 5.2 (a switch redraws speed and curvature from the prior
    before the step, with probability 1 - exp(-dt / hold)), the unicycle, and the IMM's
    process noise as random walks on position, heading, speed and turn rate. With enough
    particles its posterior is the Bayesian one for that model, non-Gaussian after a switch
    as it is, so its NEES shows what consistency the band test can expect of any filter.
    Resampling (systematic) when the effective sample size drops below half."""

    def __init__(self, x0, prior: ManeuverPrior, dt_s: float, gps_sigma_m: float,
                 rng: np.random.Generator, n: int = 20000, q=(0.05, 0.003, 0.05, 0.005)) -> None:
        self.prior, self.dt, self.sigma, self.rng, self.n = prior, dt_s, gps_sigma_m, rng, n
        self.q_pos, self.q_heading, self.q_speed, self.q_turn = (v * math.sqrt(dt_s) for v in q)
        self.s = np.empty((n, 5))  # x, y, phi, v, omega
        self.s[:, :3] = np.asarray(x0) + rng.standard_normal((n, 3)) * [3.0, 3.0, 0.2]
        self.s[:, 3:] = self._maneuvers(n)
        self.logw = np.zeros(n)
        self.p_switch = prior.switch_probability(dt_s)

    def _maneuvers(self, m: int) -> np.ndarray:
        v = self.rng.uniform(self.prior.speed_min_mps, self.prior.speed_max_mps, m)
        kappa = self.rng.normal(self.prior.curvature_mean_per_m,
                                math.sqrt(self.prior.curvature_var), m)
        return np.stack([v, v * kappa], axis=1)

    def step(self, gps_xy):
        s, rng, n = self.s, self.rng, self.n
        switched = rng.random(n) < self.p_switch
        s[switched, 3:] = self._maneuvers(int(switched.sum()))
        s[:, 3] += rng.standard_normal(n) * self.q_speed
        s[:, 4] += rng.standard_normal(n) * self.q_turn
        s[:, 0], s[:, 1], s[:, 2] = unicycle_step(s[:, 0], s[:, 1], s[:, 2], s[:, 3], s[:, 4],
                                                  self.dt)
        s[:, :2] += rng.standard_normal((n, 2)) * self.q_pos
        s[:, 2] = wrap_angle(s[:, 2] + rng.standard_normal(n) * self.q_heading)
        d2 = ((s[:, :2] - np.asarray(gps_xy)) ** 2).sum(axis=1)
        self.logw += -0.5 * d2 / self.sigma**2
        self.logw -= self.logw.max()
        w = np.exp(self.logw)
        w /= w.sum()
        heading = math.atan2(float(w @ np.sin(s[:, 2])), float(w @ np.cos(s[:, 2])))
        pose = s[:, :3].copy()
        pose[:, 2] = heading + wrap_angle(pose[:, 2] - heading)
        x = w @ pose
        d = pose - x
        cov = (d * w[:, None]).T @ d
        if 1.0 / float(w @ w) < 0.5 * n:
            self._resample(w, heading)
        return x, cov

    def _resample(self, w: np.ndarray, heading: float) -> None:
        """Systematic resampling, then the Liu-West shrinkage kernel: each copy moves towards
        the mean by 1 - a and gets a jitter of h times the posterior spread (a^2 + h^2 = 1),
        which keeps the mean and covariance and stops copies of a deterministic model from
        collapsing onto one point; h is Silverman's bandwidth for N particles in 5 dimensions."""
        n, rng = self.n, self.rng
        idx = np.minimum(np.searchsorted(np.cumsum(w), (rng.random() + np.arange(n)) / n), n - 1)
        s = self.s[idx]
        s[:, 2] = heading + wrap_angle(s[:, 2] - heading)
        m = s.mean(axis=0)
        lower = np.linalg.cholesky(np.cov(s, rowvar=False) + 1e-12 * np.eye(5))
        h = (4.0 / (n * 7.0)) ** (1.0 / 9.0)
        a = math.sqrt(1.0 - h * h)
        s = a * s + (1.0 - a) * m + h * rng.standard_normal((n, 5)) @ lower.T
        s[:, 2] = wrap_angle(s[:, 2])
        self.s = s
        self.logw = np.zeros(n)


def _summary(kind: str, dt_s: float, runs: int, nees, err, raw, ms: float) -> dict:
    band = average_band(nees, 3)
    return {"filter": kind, "dt_s": dt_s, "band": band.inside,
            "below": band.below, "above": band.above,
            "mean_nees": float(nees.mean()), "err_over_raw": float(err.mean() / raw.mean()),
            "ms_per_step": ms}


def evaluate(kind: str, dt_s: float, runs: int, particles: int = 20000) -> dict:
    steps = int(round(30.0 / dt_s))
    nees, err, raw = (np.zeros((runs, steps)) for _ in range(3))
    t0 = time.perf_counter()
    for r in range(runs):
        path = smooth_turn(seed=100 + r, steps=steps + 1, dt_s=dt_s)
        rng = np.random.default_rng(5000 + r)
        x0 = path.truth[0] + rng.standard_normal(3) * [3.0, 3.0, 0.2]
        if kind == "particles":
            pf = ParticleReference(x0, PRIOR, dt_s, 1.0, np.random.default_rng(9000 + r),
                                   particles)

            def step(k, pf=pf, path=path):
                return pf.step(path.gps[k + 1])
        else:
            cls = ToldSwitches if kind == "told switches" else NeighbourUkf
            f = cls(tuple(x0), PRIOR, dt_s, "gps", 1.0,
                    settle_s=1e-9 if kind == "imm r=1" else 2.0)

            def step(k, f=f, path=path):
                f.switched = k >= 1 and bool((path.maneuver[k] != path.maneuver[k - 1]).any())
                res = f.step(tuple(path.gps[k + 1]), None)
                return res.x[:3], res.P[:3, :3]
        for k in range(steps):
            x, cov = step(k)
            truth = path.truth[k + 1]
            e = np.array([x[0] - truth[0], x[1] - truth[1], wrap_angle(x[2] - truth[2])])
            nees[r, k] = float(e @ np.linalg.solve(cov, e))
            err[r, k] = math.hypot(e[0], e[1])
            raw[r, k] = math.hypot(*(path.gps[k + 1] - truth[:2]))
    ms = (time.perf_counter() - t0) / (runs * steps) * 1e3
    return _summary(f"particles {particles}" if kind == "particles" else kind, dt_s, runs,
                    nees, err, raw, ms)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--dts", default="0.1,0.5,1.0")
    ap.add_argument("--particles", type=int, default=20000,
                    help="particles of the reference particle filter")
    args = ap.parse_args()
    rows = []
    print(f"{'dt':>5} {'filter':<15} {'band':>5} {'below':>6} {'above':>6} {'mean':>5} "
          f"{'err/raw':>7} {'ms':>5}")
    for dt_s in (float(x) for x in args.dts.split(",")):
        for kind in ("imm", "imm r=1", "told switches", "particles"):
            row = evaluate(kind, dt_s, args.runs, args.particles)
            kind = row["filter"]
            rows.append(row)
            print(f"{dt_s:5.2f} {kind:<15} {row['band']:5.2f} {row['below']:6.2f} "
                  f"{row['above']:6.2f} {row['mean_nees']:5.2f} {row['err_over_raw']:7.3f} "
                  f"{row['ms_per_step']:5.2f}", flush=True)
    out = ROOT / "benchmarks" / "results" / "bench_neighbour_filter.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
