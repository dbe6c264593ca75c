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
what): a bound on what any switch detector can add.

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
from scipy import stats

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.angles import wrap_angle  # noqa: E402
from estimators.neighbour import J, ManeuverPrior, NeighbourUkf  # noqa: E402
from tests.unit.estimators.paths import smooth_turn  # noqa: E402

PRIOR = ManeuverPrior(10.0, 15.0, 0.0, 0.01**2, 20.0)


class ToldSwitches(NeighbourUkf):
    """The IMM with the switch steps given: all weight on J when one happens, else on K."""

    switched = False

    def _mixing(self, p_switch: float):
        cbar = np.zeros(len(self.mu))
        cbar[J if self.switched else 0] = 1.0
        return cbar, np.repeat(self.mu[:, None], len(self.mu), axis=1)


def evaluate(kind: str, dt_s: float, runs: int) -> dict:
    steps = int(round(30.0 / dt_s))
    nees, err, raw = (np.zeros((runs, steps)) for _ in range(3))
    t0 = time.perf_counter()
    for r in range(runs):
        path = smooth_turn(seed=100 + r, steps=steps + 1, dt_s=dt_s)
        rng = np.random.default_rng(5000 + r)
        x0 = tuple(path.truth[0] + rng.standard_normal(3) * [3.0, 3.0, 0.2])
        cls = ToldSwitches if kind == "told switches" else NeighbourUkf
        f = cls(x0, PRIOR, dt_s, "gps", 1.0, settle_s=1e-9 if kind == "imm r=1" else 2.0)
        for k in range(steps):
            f.switched = k >= 1 and bool((path.maneuver[k] != path.maneuver[k - 1]).any())
            res = f.step(tuple(path.gps[k + 1]), None)
            truth = path.truth[k + 1]
            e = np.array([res.x[0] - truth[0], res.x[1] - truth[1],
                          wrap_angle(res.x[2] - truth[2])])
            nees[r, k] = float(e @ np.linalg.solve(res.P[:3, :3], e))
            err[r, k] = math.hypot(e[0], e[1])
            raw[r, k] = math.hypot(*(path.gps[k + 1] - truth[:2]))
    ms = (time.perf_counter() - t0) / (runs * steps) * 1e3
    lo, hi = stats.chi2.ppf([0.025, 0.975], 3 * runs) / runs
    avg = nees.mean(axis=0)
    return {"filter": kind, "dt_s": dt_s, "band": float(((avg >= lo) & (avg <= hi)).mean()),
            "below": float((avg < lo).mean()), "above": float((avg > hi).mean()),
            "mean_nees": float(nees.mean()), "err_over_raw": float(err.mean() / raw.mean()),
            "ms_per_step": ms}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--dts", default="0.1,0.5,1.0")
    args = ap.parse_args()
    rows = []
    print(f"{'dt':>5} {'filter':<15} {'band':>5} {'below':>6} {'above':>6} {'mean':>5} "
          f"{'err/raw':>7} {'ms':>5}")
    for dt_s in (float(x) for x in args.dts.split(",")):
        for kind in ("imm", "imm r=1", "told switches"):
            row = evaluate(kind, dt_s, args.runs)
            rows.append(row)
            print(f"{dt_s:5.2f} {kind:<15} {row['band']:5.2f} {row['below']:6.2f} "
                  f"{row['above']:6.2f} {row['mean_nees']:5.2f} {row['err_over_raw']:7.3f} "
                  f"{row['ms_per_step']:5.2f}", flush=True)
    out = ROOT / "benchmarks" / "results" / "bench_neighbour_filter.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
