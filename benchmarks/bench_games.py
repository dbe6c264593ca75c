"""Learning a game under random parameters: MPCM points against Monte Carlo draws
(docs/models.md section 9; `controllers.game_learning`).

For each game (the built-ins ``aircraft_weather``, one drag ~ U(0.5, 1.5), and
``pursuit_axis``, two drags ~ U(0.3, 0.9)) the reference is the expected-value solution for
the interval T (`controllers.game_expectation.expected_solution`, 40 Gauss points per parameter; its
own quadrature error is printed). Then:

* MPCM: on-policy integral-RL policy iteration with 1, 2, 3, 5 and 10 points per parameter;
  its relative error max|P - P_ref| / max|P_ref|, and what it simulated (intervals, all
  iterations);
* Monte Carlo: the same learner with D draws of the parameters per state (a sample-average
  problem, the draws held over the iterations), D chosen so that it simulates 1, 10, 100 and
  1000 times the intervals of MPCM with 3 points; its error over ``--seeds`` seeds
  (RMS and worst), and the intervals it would need for MPCM-3's error, extrapolated with
  its measured 1 / sqrt(intervals) fall;
* wall time of each learning run, and the ratio of Monte Carlo's time at equal error to
  MPCM's (extrapolated linearly in intervals).

Results also go to ``benchmarks/results/bench_games.json``.

    python benchmarks/bench_games.py [--seeds 5]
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

from controllers.game_expectation import expected_solution  # noqa: E402
from controllers.game_learning import learn  # noqa: E402
from controllers.game_spec import load_game  # noqa: E402

GAMES = ("aircraft_weather", "pursuit_axis")
MPCM_POINTS = (1, 2, 3, 5, 10)
MC_MULTIPLES = (1, 10, 100, 1000)


def rel(p, ref) -> float:
    return float(np.abs(p - ref).max() / np.abs(ref).max())


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def bench_game(name: str, seeds: int) -> dict:
    spec = load_game(name)
    g, t = spec.game, spec.learn.horizon_s
    ref, ref_s = timed(lambda: expected_solution(g, t))
    p_ref = ref.values[0]
    print(f"\n{name}: {g.n} states, {len(g.parameters)} random parameter(s), T {t:g} s; "
          f"reference in {ref_s:.2f} s (quadrature's own error {ref.reference_error:.1e})")
    print(f"  {'method':<26} {'intervals':>10} {'iters':>6} {'rel. error':>12} {'time s':>8}")
    out = {"game": name, "reference_error": ref.reference_error, "mpcm": [], "monte_carlo": []}
    base = None
    for n in MPCM_POINTS:
        got, sec = timed(lambda n=n: learn(g, t, points=n, seed=0))
        err = rel(got.values[0], p_ref)
        row = {"points": n, "intervals": got.cost.intervals, "iterations": got.iterations,
               "error": err, "time_s": sec}
        out["mpcm"].append(row)
        if n == 3:
            base = row | {"states": got.cost.states}
        print(f"  {f'MPCM {n} per parameter':<26} {got.cost.intervals:>10} "
              f"{got.iterations:>6} {err:>12.2e} {sec:>8.3f}")
    points3 = 3 ** len(g.parameters)
    for mult in MC_MULTIPLES:
        draws = mult * points3
        errs, secs, intervals = [], [], []
        for seed in range(seeds):
            got, sec = timed(lambda d=draws, s=seed: learn(g, t, monte_carlo=d,
                                                           states=base["states"], seed=s))
            errs.append(rel(got.values[0], p_ref))
            secs.append(sec)
            intervals.append(got.cost.intervals)
        rms = math.sqrt(float(np.mean(np.square(errs))))
        row = {"draws_per_state": draws, "intervals": int(np.mean(intervals)),
               "rms_error": rms, "worst_error": max(errs), "time_s": float(np.mean(secs))}
        out["monte_carlo"].append(row)
        print(f"  {f'Monte Carlo {draws} per state':<26} {row['intervals']:>10} {'':>6} "
              f"{rms:>12.2e} {row['time_s']:>8.3f}   (worst {max(errs):.2e}, "
              f"{seeds} seeds)")
    # Monte Carlo's error falls as intervals^-1/2: the intervals for MPCM-3's error
    mc = out["monte_carlo"]
    slope = math.log(mc[-1]["rms_error"] / mc[0]["rms_error"]) / math.log(
        mc[-1]["intervals"] / mc[0]["intervals"])
    need = mc[-1]["intervals"] * (mc[-1]["rms_error"] / base["error"]) ** 2
    time_need = mc[-1]["time_s"] * need / mc[-1]["intervals"]
    out["equal_error"] = {"mpcm3_error": base["error"], "mpcm3_intervals": base["intervals"],
                          "mc_slope": slope, "mc_intervals_needed": need,
                          "interval_ratio": need / base["intervals"],
                          "time_ratio": time_need / base["time_s"]}
    print(f"  Monte Carlo error ~ intervals^{slope:.2f} (theory -0.5); for MPCM-3's error "
          f"{base['error']:.1e} it would need ~{need:.2e} intervals: "
          f"{need / base['intervals']:.1e} x MPCM-3's {base['intervals']}, "
          f"~{time_need / base['time_s']:.1e} x its time")
    print(f"  at 100 x MPCM-3's intervals, Monte Carlo's RMS error is "
          f"{mc[2]['rms_error'] / base['error']:.1e} x MPCM-3's")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--games", default=",".join(GAMES))
    args = ap.parse_args()
    results = [bench_game(name, args.seeds) for name in args.games.split(",") if name]
    path = ROOT / "benchmarks" / "results" / "bench_games.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(results, indent=1) + "\n")
    print(f"\nwrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
