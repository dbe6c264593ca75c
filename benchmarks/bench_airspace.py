"""Airspace engine benchmark: vehicle-steps per second, vectorised engine against a Python loop.

Both run the same model (random direction on a torus, sense-and-stop, scoring
collisions each step): the engine through `ground.studies.airspace.engine.simulate` over
many fleets at once, the loop one vehicle at a time in plain Python, in the
same run. Prints vehicle-steps per second of each and the ratio; writes
``benchmarks/results/bench_airspace.json``.

    python benchmarks/bench_airspace.py [--vehicles 8] [--replicas 1000] [--steps 400]
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ground.studies.airspace.engine import AirspaceParams, simulate  # noqa: E402


def wrap(d: float, b: float) -> float:
    d = (d + b / 2) % b - b / 2
    return d + b if d <= -b / 2 else d


def loop_fleet(n: int, steps: int, p: AirspaceParams, seed: int) -> int:
    """One fleet, per vehicle, sense-and-stop: returns the collision steps."""
    rnd = random.Random(seed)
    b = p.box_m
    xs = [rnd.uniform(0, b) for _ in range(n)]
    ys = [rnd.uniform(0, b) for _ in range(n)]
    heading = [0.0] * n
    left = [0] * n
    hits = 0
    for _ in range(steps):
        moves = []
        for i in range(n):
            if left[i] <= 0:
                heading[i] = rnd.uniform(0, 2 * math.pi)
                left[i] = p.travel_steps
            left[i] -= 1
            stop = False
            for j in range(n):
                if j == i:
                    continue
                dx, dy = wrap(xs[j] - xs[i], b), wrap(ys[j] - ys[i], b)
                if dx > 0 and math.hypot(dx, dy) <= p.sense_m:
                    stop = True
                    break
            v = 0.0 if stop else p.speed_mps
            moves.append((v * math.cos(heading[i]), v * math.sin(heading[i])))
        for i, (mx, my) in enumerate(moves):
            xs[i] = (xs[i] + mx) % b
            ys[i] = (ys[i] + my) % b
        collided = False
        for i in range(n):
            for j in range(i + 1, n):
                if math.hypot(wrap(xs[j] - xs[i], b), wrap(ys[j] - ys[i], b)) <= p.collide_m:
                    collided = True
        hits += collided
    return hits


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=8)
    parser.add_argument("--replicas", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--loop-steps", type=int, default=3000)
    args = parser.parse_args()
    n = args.vehicles
    p = AirspaceParams(box_m=20.0, sense_m=3.0, steps=args.replicas * args.steps,
                       steps_per_replica=args.steps, burn_in=0)
    rows = {}
    for proto in ("none", "stop"):
        t0 = time.perf_counter()
        res = simulate(proto, n, p)
        dt = time.perf_counter() - t0
        rows[proto] = {"vehicle_steps": n * res.steps, "seconds": dt,
                       "vehicle_steps_per_s": n * res.steps / dt,
                       "collision_probability": res.collision_probability}
    t0 = time.perf_counter()
    loop_fleet(n, args.loop_steps, replace(p), 1)
    dt = time.perf_counter() - t0
    loop_rate = n * args.loop_steps / dt
    print(f"{n} vehicles, box {p.box_m:g} m, sense {p.sense_m:g} m")
    for proto, row in rows.items():
        print(f"engine ({proto:>4}): {row['vehicle_steps_per_s']:.3g} vehicle-steps/s "
              f"({row['vehicle_steps']:.3g} in {row['seconds']:.2f} s)")
    print(f"python loop (stop): {loop_rate:.3g} vehicle-steps/s")
    ratio = rows["stop"]["vehicle_steps_per_s"] / loop_rate
    print(f"engine / loop, sense-and-stop: {ratio:.1f}x")
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_airspace.json").write_text(json.dumps(
        {"vehicles": n, "engine": rows, "loop_vehicle_steps_per_s": loop_rate,
         "ratio_stop": ratio}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
