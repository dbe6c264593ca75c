"""Cooperative tracking in the loop (issue 19): how far the margins reach in formation5.

formation5 without its antenna block (the designed tree pinned at 2 and 3, lambda_R = 1),
40 s in process, the same seed throughout, under an injected perturbation on every
follower's input: a phase (rotation of the commanded acceleration), a gain, or a delay.
A run is *in* formation when the worst follower's mean formation error over the last
10 s is below 5 m (5 GPS sigma), *out* otherwise: out is instability for the phase and
the delay, and for a low gain (which the continuous loop tolerates down to 0) a
follower too slow for the turning leader. Printed per perturbation:

* ``guarantee``: docs/models.md 8.1 for lambda_R = 1 (+-60 deg, gain down to 1/2);
* ``continuous``: the exact boundary of the continuous network (eigenvalues of the
  closed loop, `controllers.cooperative.converges`; the delay from the phase margin
  at the crossover frequency);
* ``in the loop``, with the scenario's acceleration and speed limits (5 m/s^2,
  20 m/s) and without them (50 m/s^2, 60 m/s): the same boundary in the simulator,
  sampled at 0.1 s, on estimated states.

    python benchmarks/bench_formation.py [--jobs 2] [--duration-s 40]
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.scenario import parse_scenario, read_raw, resolve_path  # noqa: E402
from controllers.cooperative import converges, lqr_gain, margins  # noqa: E402
from controllers.formation import designed_graph, weights  # noqa: E402
from ground.start import run_inprocess  # noqa: E402

PHASES_DEG = (0.0, 30.0, 40.0, 45.0, 50.0, 55.0, 60.0, 65.0, 70.0)
GAINS = (0.5, 0.25, 0.1, 0.05)  # continuous: stable for any gain > 0
DELAYS_S = (0.1, 0.3, 0.5, 0.6, 0.7, 0.8)
HOLD_M = 5.0
LIMITS = {"limited": (5.0, 20.0), "unlimited": (50.0, 60.0)}


def scenario(duration_s: float, limits: tuple[float, float], **perturbation):
    raw = read_raw(resolve_path("formation5"))
    del raw["script"], raw["expect"]
    raw["run"]["duration_s"] = duration_s
    raw["cooperative"].update(accel_max_mps2=limits[0], speed_max_mps=limits[1],
                              perturbation=perturbation)
    return parse_scenario(raw)


def late_error(scn) -> float:
    """The worst follower's mean error over the last 10 s (from the run's formation.csv)."""
    with tempfile.TemporaryDirectory() as d:
        run_inprocess(scn, Path(d))
        with (Path(d) / "formation.csv").open() as f:
            rows = list(csv.DictReader(f))
    start = scn.run.ticks - int(round(10.0 / scn.run.dt_s))
    errors = [[float(v) for k, v in r.items() if k.startswith("error_m_")]
              for r in rows if int(r["tick"]) >= start]
    return float(np.mean(np.max(errors, axis=1)))


def continuous_boundaries(scn) -> dict[str, float]:
    coop = scn.cooperative
    a, b, q, r = weights(coop)
    k = lqr_gain(a, b, q, r)[0]
    graph = designed_graph(coop)
    lo, hi = 0.0, 180.0  # phase: bisection on the closed loop's eigenvalues
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = converges(graph, a, b, k, complex(math.cos(math.radians(mid)),
                                               math.sin(math.radians(mid))))
        lo, hi = (mid, hi) if ok else (lo, mid)
    phase = lo
    gain = next((g for g in np.geomspace(1.0, 1e-4, 400) if not converges(graph, a, b, k, g)),
                0.0)
    omega = np.geomspace(1e-3, 1e3, 200_001)  # one axis: L(s) = (k_v s + k_p) / s^2
    kp, kv = k[0, 0], k[0, 2]
    mag = np.abs((kv * 1j * omega + kp) / (1j * omega) ** 2)
    crossover = float(omega[np.argmin(np.abs(mag - 1.0))])
    return {"phase_deg": phase, "gain": gain, "delay_s": math.radians(phase) / crossover}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--duration-s", type=float, default=40.0)
    args = parser.parse_args()
    base = scenario(args.duration_s, LIMITS["limited"])
    m = margins(designed_graph(base.cooperative))
    cont = continuous_boundaries(base)
    jobs = [(kind, v, label, args.duration_s) for label in LIMITS
            for kind, values in (("phase_deg", PHASES_DEG), ("gain", GAINS),
                                 ("delay_s", DELAYS_S)) for v in values]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = dict(pool.map(_run, jobs))
    print(f"formation5 without the block, {args.duration_s:g} s, seed {base.run.seed}; in: "
          f"worst follower's mean error over the last 10 s < {HOLD_M:g} m")
    print(f"lambda_R {m.lambda_r:.3g}: guarantee phase +-{m.phase_margin_deg:.1f} deg, "
          f"gain >= {m.gain_margin_low:.3g}")
    print(f"continuous network: phase boundary {cont['phase_deg']:.1f} deg, gain stable down "
          f"to {cont['gain']:.2g} (searched to 1e-4), delay margin {cont['delay_s']:.2f} s")
    for kind, values, unit in (("phase_deg", PHASES_DEG, "deg"), ("gain", GAINS, ""),
                               ("delay_s", DELAYS_S, "s")):
        print(f"\n{kind:>10}  " + "  ".join(f"{label:>16}" for label in LIMITS))
        for v in values:
            cells = []
            for label in LIMITS:
                err = results[(kind, v, label, args.duration_s)]
                cells.append(f"{'in' if err < HOLD_M else 'out'} {err:8.2f} m")
            print(f"{v:>8g}{unit:>2}  " + "  ".join(f"{c:>16}" for c in cells))
    return 0


def _run(job):
    kind, value, label, duration_s = job
    return job, late_error(scenario(duration_s, LIMITS[label], **{kind: value}))


if __name__ == "__main__":
    raise SystemExit(main())
