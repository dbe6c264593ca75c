"""Time per step of the onboard estimators (target: at most 1 ms per neighbour per step).

* own-state UKF (filterpy, 3 states, GPS + compass);
* one neighbour UKF+MPCM with 6 MPCM points (7 branches), GPS and fusion;
* baseline, in the same run: the same 7 branches as 7 separate filterpy
  UnscentedKalmanFilter predict/update calls (what the batch replaces).

A 32-UAV swarm with two neighbours each at 10 Hz needs 32 x 2 x 10 = 640
neighbour steps per second of sim: at 1 ms each, 0.64 s of CPU, a third of
two cores. Results also go to ``benchmarks/results/bench_estimator.json``.

    python benchmarks/bench_estimator.py [--steps 3000]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from filterpy.kalman import JulierSigmaPoints, UnscentedKalmanFilter

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.radio import Pattern  # noqa: E402
from estimators.neighbour import (  # noqa: E402
    ManeuverPrior,
    NeighbourUkf,
    RssiMeasurement,
    maneuver_grid,
)
from estimators.own_filter import OwnStateUkf  # noqa: E402
from estimators.rssi_model import RssiModel  # noqa: E402
from estimators.ukf import state_mean, state_residual  # noqa: E402
from estimators.ukf import unicycle as fly  # noqa: E402

PRIOR = ManeuverPrior(10.0, 15.0, 0.0, 1e-4, 20.0)
MODEL = RssiModel(Pattern(8, 0.1), 20.0, 5.8e9, 13.0, -10.0, 0.0, 13.0, 1.0)


def path(steps: int, rng: np.random.Generator):
    x, y, phi, v, w = 0.0, 0.0, 0.3, 12.0, 0.05
    out = []
    for _ in range(steps):
        x += v * math.cos(phi) * 0.1
        y += v * math.sin(phi) * 0.1
        phi += w * 0.1
        out.append((x + rng.normal(), y + rng.normal(), x, y, phi))
    return out


def per_step(fn, steps: int) -> float:
    t0 = time.perf_counter()
    for k in range(steps):
        fn(k)
    return (time.perf_counter() - t0) / steps


def separate_filters(data, steps: int) -> float:
    """The naive way: one filterpy UKF per branch, 7 predict/update calls per step."""
    grid = maneuver_grid(PRIOR)
    maneuvers = [None] + [(v, v * k) for v, k in grid.points]

    def fx(x, dt, m=None):
        if m is None:
            return fly(x, x[3], x[4], dt)
        z = x.copy()
        z[3], z[4] = m
        return fly(z, m[0], m[1], dt)

    filters = []
    for _ in maneuvers:
        f = UnscentedKalmanFilter(5, 2, 0.1, hx=lambda x: x[:2], fx=fx,
                                  points=JulierSigmaPoints(5, kappa=-2.0), x_mean_fn=state_mean,
                                  residual_x=state_residual)
        f.x = np.array([0.0, 0.0, 0.3, 12.5, 0.0])
        f.P = np.diag([9.0, 9.0, 0.04, 2.0, 0.01])
        f.Q = np.diag([4e-4, 4e-4, 1e-6, 2.5e-3, 2.5e-5])
        f.R = np.eye(2)
        filters.append(f)

    def step(k):
        z = np.array(data[k][:2])
        for f, m in zip(filters, maneuvers, strict=True):
            f.predict(m=m)
            f.update(z)

    return per_step(step, steps)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args(argv)
    n = args.steps
    data = path(n, np.random.default_rng(1))
    results = {}

    own = OwnStateUkf((0.0, 0.0, 0.3), 0.1, 1.0)

    def own_step(k):
        own.predict(12.0, 0.05)
        own.update(data[k][:2], data[k][4])

    results["own_ukf_ms"] = per_step(own_step, n) * 1e3
    for mode in ("gps", "fusion"):
        f = NeighbourUkf((0.0, 0.0, 0.3), PRIOR, 0.1, mode, 1.0, MODEL)

        def nb_step(k, f=f):
            gx, gy, x, y, _ = data[k]
            rssi = RssiMeasurement(float(MODEL.predict((0.0, -150.0), math.atan2(
                y + 150.0, x), np.array([[x, y]]))[0]), (0.0, -150.0), math.atan2(y + 150, x))
            f.step((gx, gy), rssi)

        results[f"neighbour_{mode}_ms"] = per_step(nb_step, n) * 1e3
    results["separate_7_filterpy_ukfs_ms"] = separate_filters(data, min(n, 1000)) * 1e3
    results["batch_speedup"] = results["separate_7_filterpy_ukfs_ms"] / results[
        "neighbour_gps_ms"]
    budget = 32 * 2 * 10 * results["neighbour_fusion_ms"] / 1e3
    results["swarm32_two_neighbours_cpu_s_per_sim_s"] = budget
    print(f"own-state UKF:                 {results['own_ukf_ms']:.3f} ms/step")
    print(f"neighbour UKF+MPCM (6 points): gps {results['neighbour_gps_ms']:.3f} ms/step, "
          f"fusion {results['neighbour_fusion_ms']:.3f} ms/step")
    print(f"baseline, 7 separate filterpy UKFs: {results['separate_7_filterpy_ukfs_ms']:.3f} "
          f"ms/step (batch is {results['batch_speedup']:.1f}x faster)")
    print(f"32 UAVs x 2 neighbours x 10 Hz: {budget:.2f} CPU s per sim s (2 cores: 2.0)")
    ok = max(results["neighbour_gps_ms"], results["neighbour_fusion_ms"]) <= 1.0
    print(f"target (<= 1 ms per neighbour per step): {'met' if ok else 'NOT met'}")
    out = ROOT / "benchmarks" / "results" / "bench_estimator.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
