"""MPCM against Monte Carlo for the expected smooth-turn state (docs/models.md section 4).

The map: the state (x, y, phi) of a smooth-turn UAV after n steps of dt = 1 s
of the discrete dynamics of docs/models.md 1.1, from the origin heading East, as a
function of the maneuver drawn at the start, v ~ U(10, 15) m/s and
kappa ~ N(0, 0.01^2) /m (omega = v kappa). Asked: E[state] after 1 and 10 steps.

* reference: Monte Carlo with 10^7 samples (its own error is printed);
* Monte Carlo with 10^4 samples: its error is the RMS, over 100 repetitions,
  of the distance between its mean and the reference;
* MPCM on tensor grids of up to 16 points: its error against the reference;
* equal error: the Monte Carlo sample count whose RMS error (which falls as
  1/sqrt(N)) equals MPCM's, timed (or, past 10^7 samples, extrapolated
  linearly from the 10^7-sample time), against MPCM's time for its grid
  (points, evaluation and reduction).

MPCM's error is floored by the reference's own (about 10^-3 m here): below
that the printed ratio is a lower bound. Results also go to
``benchmarks/results/bench_mpcm.json``.

    python benchmarks/bench_mpcm.py [--repeat 100]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from estimators.mpcm import Normal, Uniform, collocate  # noqa: E402

V_LO, V_HI, K_SIGMA, DT = 10.0, 15.0, 0.01, 1.0
REFERENCE_SAMPLES = 10_000_000


def state_after(v: np.ndarray, kappa: np.ndarray, steps: int) -> np.ndarray:
    """(n, 3) states after ``steps`` steps of the discrete unicycle."""
    x = np.zeros_like(v)
    y = np.zeros_like(v)
    phi = np.zeros_like(v)
    omega = v * kappa
    for _ in range(steps):
        x = x + v * np.cos(phi) * DT
        y = y + v * np.sin(phi) * DT
        phi = phi + omega * DT
    return np.stack([x, y, phi], axis=-1)


def monte_carlo(rng: np.random.Generator, n: int, steps: int, chunk: int = 2_000_000):
    total = np.zeros(3)
    done = 0
    while done < n:
        m = min(chunk, n - done)
        v = rng.uniform(V_LO, V_HI, m)
        k = rng.normal(0.0, K_SIGMA, m)
        total += state_after(v, k, steps).sum(axis=0)
        done += m
    return total / n


def mpcm(degrees: tuple[int, int], steps: int) -> np.ndarray:
    grid = collocate([Uniform(V_LO, V_HI), Normal(0.0, K_SIGMA)], degrees)
    return np.asarray(grid.expect(lambda a: state_after(a[:, 0], a[:, 1], steps)).mean)


def timed(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def position_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(math.hypot(a[0] - b[0], a[1] - b[1]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=100,
                        help="Monte Carlo repetitions for its RMS error")
    args = parser.parse_args(argv)
    results = []
    for steps in (1, 10):
        rng = np.random.default_rng(2026 + steps)
        t0 = time.perf_counter()
        reference = monte_carlo(rng, REFERENCE_SAMPLES, steps)
        ref_s = time.perf_counter() - t0
        errs = [position_error(monte_carlo(rng, 10_000, steps), reference)
                for _ in range(args.repeat)]
        mc_rmse = float(np.sqrt(np.mean(np.square(errs))))
        ref_err = mc_rmse / math.sqrt(REFERENCE_SAMPLES / 10_000)
        mc4_s = timed(partial(monte_carlo, rng, 10_000, steps), 20)
        print(f"after {steps} step(s): reference 1e7 samples in {ref_s:.2f} s "
              f"(its own RMS error ~{ref_err:.1e} m); Monte Carlo 1e4: RMS error "
              f"{mc_rmse:.3e} m in {mc4_s * 1e3:.2f} ms")
        for degrees in ((2, 2), (2, 3), (3, 3), (4, 4)):
            evals = degrees[0] * degrees[1]
            err = position_error(mpcm(degrees, steps), reference)
            t_mpcm = timed(partial(mpcm, degrees, steps), 200)
            resolved = max(err, ref_err)
            n_equal = 10_000 * (mc_rmse / resolved) ** 2
            if n_equal <= REFERENCE_SAMPLES:
                t_equal = timed(partial(monte_carlo, rng, math.ceil(n_equal), steps), 3)
                how = "timed"
            else:
                t_equal = ref_s * n_equal / REFERENCE_SAMPLES
                how = "extrapolated"
            ratio = t_equal / t_mpcm
            bound = " (lower bound: MPCM within the reference's error)" if err < ref_err else ""
            print(f"  MPCM {degrees[0]}x{degrees[1]} = {evals:2d} evaluations: error "
                  f"{err:.2e} m, {t_mpcm * 1e6:7.1f} us; Monte Carlo at equal error needs "
                  f"{n_equal:.2e} samples, {t_equal * 1e3:9.2f} ms ({how}); "
                  f"{ratio:9.0f}x faster{bound}; beats MC 1e4: {err <= mc_rmse}")
            results.append({"steps": steps, "degrees": list(degrees), "evaluations": evals,
                            "mpcm_error_m": err, "mpcm_s": t_mpcm, "mc_1e4_rmse_m": mc_rmse,
                            "mc_1e4_s": mc4_s, "reference_error_m": ref_err,
                            "mc_equal_samples": n_equal, "mc_equal_s": t_equal,
                            "mc_equal_how": how, "speedup": ratio,
                            "speedup_is_lower_bound": err < ref_err})
    out = ROOT / "benchmarks" / "results" / "bench_mpcm.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    ok = all(r["mpcm_error_m"] <= r["mc_1e4_rmse_m"] and r["speedup"] >= 100
             for r in results if r["evaluations"] <= 16 and r["degrees"] == [4, 4])
    print(f"target (16 evaluations match MC 1e4, >= 100x faster at equal error): "
          f"{'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
