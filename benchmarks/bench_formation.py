"""Cooperative tracking in the loop (issues 19 and 33): how far the margins reach in formation5.

formation5 without its antenna block (the designed tree pinned at 2 and 3, lambda_R = 1),
40 s in process, the same seed throughout, under an injected perturbation on every
follower's input: a phase (rotation of the commanded acceleration), a gain, or a delay.
A run is *in* formation when the worst follower's mean formation error over the last
10 s is below 5 m (5 GPS sigma), *out* otherwise. Printed:

* ``guarantee``: docs/models.md 8.1 for lambda_R = 1 (+-60 deg, gain down to 1/2), for
  the continuous loop;
* ``sampled``: the exact margins of the loop as it runs (8.4, `controllers.formation.
  loop_margins`: the discrete design at run.dt_s, neighbours one tick late), and the
  phases and gains tested are placed around them: inside, just inside, just past;
* ``continuous``: the exact boundary of the continuous network with the continuous
  gains (eigenvalues of the closed loop; the delay from the phase margin at the
  crossover frequency), for comparison;
* ``in the loop``, with the scenario's acceleration and speed limits (5 m/s^2,
  20 m/s) and without them (50 m/s^2, 60 m/s).

    python benchmarks/bench_formation.py [--jobs 2] [--duration-s 40] [--dt-s 0.1]
        [--plant sampled|continuous]

``--steps``: instead, formation5 as it is (the block, 80 s) at dt 0.1, 0.5 and 1 s on
seeds 1-10 (``--seeds``), each design: the worst follower's mean error over 60-80 s per
seed, the mean over seeds and its ratio to dt 0.1's, and the expectations that failed.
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
from controllers.formation import (  # noqa: E402
    designed_graph,
    gains,
    loop_margins,
    sampled_plant,
    weights,
)
from controllers.sampled import sampled_loop  # noqa: E402
from ground.start import run_inprocess  # noqa: E402

PHASES_DEG = (0.0, 30.0, 45.0, 60.0)  # and around the sampled margin: see `tested`
GAINS = (0.5, 0.25, 0.1, 0.05, 2.0, 5.0)  # and around the sampled upper margin
DELAYS_S = (0.1, 0.3, 0.5, 0.6, 0.7, 0.8)
HOLD_M = 5.0
LIMITS = {"limited": (5.0, 20.0), "unlimited": (50.0, 60.0)}
SATURATED = 0.9  # of the acceleration limit, on average: the linear margins do not apply


def scenario(duration_s: float, limits: tuple[float, float], dt_s: float = 0.1,
             plant: str = "sampled", **perturbation):
    raw = read_raw(resolve_path("formation5"))
    del raw["script"], raw["expect"]
    raw["run"].update(duration_s=duration_s, dt_s=dt_s)
    raw["cooperative"].update(accel_max_mps2=limits[0], speed_max_mps=limits[1], plant=plant,
                              perturbation=perturbation)
    return parse_scenario(raw)


def tested(sampled) -> dict[str, tuple[float, ...]]:
    """The perturbations run: the fixed ones and 2 and 5 % either side of each sampled
    margin (phase, upper gain) that exists."""
    out = {"phase_deg": PHASES_DEG, "gain": GAINS, "delay_s": DELAYS_S}
    if sampled.phase_margin_deg is not None:
        ph = sampled.phase_margin_deg
        out["phase_deg"] += tuple(round(ph * f, 2) for f in (0.95, 0.98, 1.02, 1.05))
    high = sampled.gain_margin_high
    if high is not None and math.isfinite(high):
        out["gain"] += tuple(round(high * f, 3) for f in (0.95, 0.98, 1.02, 1.05))
    return {k: tuple(sorted(set(v), key=lambda x: (k == "gain" and x < 1, x)))
            for k, v in out.items()}


def late_error(scn) -> tuple[float, float]:
    """The worst follower's mean error over the last 10 s (from the run's formation.csv),
    and the worst follower's mean tick-to-tick acceleration over them (truth.csv): a loop
    past its upper gain margin oscillates tick to tick, and the acceleration limit holds
    it there, saturated, while the mean error stays small."""
    with tempfile.TemporaryDirectory() as d:
        run_inprocess(scn, Path(d))
        with (Path(d) / "formation.csv").open() as f:
            rows = list(csv.DictReader(f))
        with (Path(d) / "truth.csv").open() as f:
            truth = list(csv.DictReader(f))
    start = scn.run.ticks - int(round(10.0 / scn.run.dt_s))
    errors = [[float(v) for k, v in r.items() if k.startswith("error_m_")]
              for r in rows if int(r["tick"]) >= start]
    accel = []
    for f in scn.cooperative.followers:
        mine = [r for r in truth if int(r["sysid"]) == f.sysid and int(r["tick"]) >= start]
        v = np.array([[float(r["speed_mps"]) * math.cos(float(r["heading_rad"])),
                       float(r["speed_mps"]) * math.sin(float(r["heading_rad"]))]
                      for r in mine])
        accel.append(float(np.linalg.norm(np.diff(v, axis=0), axis=1).mean()) / scn.run.dt_s)
    return float(np.mean(np.max(errors, axis=1))), max(accel)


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
    parser.add_argument("--dt-s", type=float, default=0.1)
    parser.add_argument("--plant", choices=("sampled", "continuous"), default="sampled")
    parser.add_argument("--steps", action="store_true",
                        help="formation5 at dt 0.1, 0.5, 1 s over seeds (see above)")
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    if args.steps:
        return steps(args.seeds, args.jobs)
    base = scenario(args.duration_s, LIMITS["limited"], args.dt_s, args.plant)
    m = margins(designed_graph(base.cooperative))
    sampled = loop_margins(base.cooperative, designed_graph(base.cooperative), args.dt_s)
    cont = continuous_boundaries(base)
    runs = tested(sampled)
    jobs = [(kind, v, label, args.duration_s, args.dt_s, args.plant) for label in LIMITS
            for kind, values in runs.items() for v in values]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = dict(pool.map(_run, jobs))
    print(f"formation5 without the block, {args.duration_s:g} s at dt {args.dt_s:g} s, "
          f"{args.plant} design, seed {base.run.seed}; in: worst follower's mean error over "
          f"the last 10 s < {HOLD_M:g} m")
    print(f"guarantee (continuous, lambda_R {m.lambda_r:.3g}): phase +-"
          f"{m.phase_margin_deg:.1f} deg, gain >= {m.gain_margin_low:.3g}")
    high = sampled.gain_margin_high
    print("sampled loop as it runs: " + (
        f"unstable (radius {sampled.radius:.3g})" if sampled.phase_margin_deg is None else
        f"radius {sampled.radius:.3g}, phase +-{sampled.phase_margin_deg:.2f} deg, gain "
        f"({sampled.gain_margin_low:.3g}, "
        f"{'inf' if not math.isfinite(high) else format(high, '.4g')})"))
    print(f"continuous network: phase boundary {cont['phase_deg']:.1f} deg, gain stable down "
          f"to {cont['gain']:.2g} (searched to 1e-4), delay margin {cont['delay_s']:.2f} s")
    for kind, values in runs.items():
        unit = {"phase_deg": "deg", "gain": "", "delay_s": "s"}[kind]
        print(f"\n{kind:>10}  " + "  ".join(f"{label:>25}" for label in LIMITS)
              + "  sampled model: radius, settling")
        for v in values:
            cells = []
            for label in LIMITS:
                err, accel = results[(kind, v, label, args.duration_s, args.dt_s, args.plant)]
                limit = LIMITS[label][0]
                verdict = "in" if err < HOLD_M else "out"
                sat = "*" if accel > SATURATED * limit else " "
                cells.append(f"{verdict:>3} {err:7.2f} m {accel:5.2f} m/s2{sat}")
            print(f"{v:>8g}{unit:>3}  " + "  ".join(f"{c:>25}" for c in cells)
                  + f"  {_model(base.cooperative, args.dt_s, kind, v)}")
    print(f"\nin/out: the mean error against {HOLD_M:g} m; m/s2: the worst follower's mean "
          f"acceleration over the last 10 s (*: above {SATURATED:g} of the limit, saturated "
          "most of the time: an oscillation the limit holds); settling: the sampled model's "
          "slowest 1/e time, -dt / ln(radius)")
    return 0


STEPS_S = (0.1, 0.5, 1.0)


def steps(seeds: int, jobs: int) -> int:
    jobs_ = [(plant, dt, seed) for plant in ("sampled", "continuous") for dt in STEPS_S
             for seed in range(1, seeds + 1)]
    with ProcessPoolExecutor(jobs) as pool:
        results = dict(zip(jobs_, pool.map(_step_run, jobs_), strict=True))
    print(f"formation5 (80 s, the block at 30-40 s), seeds 1-{seeds}: the worst follower's "
          "mean error over 60-80 s")
    for plant in ("sampled", "continuous"):
        base = float(np.mean([results[(plant, 0.1, s)][0] for s in range(1, seeds + 1)]))
        print(f"\n{plant} design")
        for dt in STEPS_S:
            errs = [results[(plant, dt, s)][0] for s in range(1, seeds + 1)]
            failed = results[(plant, dt, 1)][1]
            print(f"  dt {dt:g} s: mean {np.mean(errs):6.2f} m ({np.mean(errs) / base:4.2f}x "
                  f"dt 0.1), per seed " + " ".join(f"{e:.2f}" for e in errs))
            print(f"    seed 1 expectations failed: {failed or 'none'}")
    return 0


def _step_run(job) -> tuple[float, list[str]]:
    plant, dt, seed = job
    raw = read_raw(resolve_path("formation5"))
    raw["run"].update(dt_s=dt, seed=seed)
    raw["cooperative"]["plant"] = plant
    scn = parse_scenario(raw)
    with tempfile.TemporaryDirectory() as d:
        metrics = run_inprocess(scn, Path(d))
        with (Path(d) / "formation.csv").open() as f:
            rows = list(csv.DictReader(f))
    late = [max(float(v) for k, v in r.items() if k.startswith("error_m_")) for r in rows
            if 60.0 <= float(r["t_s"]) <= 80.0]
    failed = [o["expect"][:40] for o in metrics["expectations"] if not o["passed"]]
    return float(np.mean(late)), failed


def _model(coop, dt_s: float, kind: str, value: float) -> str:
    """The sampled loop's radius under this perturbation and its settling time (the delay:
    not in the model)."""
    if kind == "delay_s":
        return ""
    graph = designed_graph(coop)
    k = gains(coop, dt_s)
    ad, bd = sampled_plant(dt_s)
    phase = math.radians(value) if kind == "phase_deg" else 0.0
    gain = value if kind == "gain" else 1.0
    m = sampled_loop(graph, ad, bd, np.array([k[a] for a in graph.labels]), gain, phase)
    radius = float(np.abs(np.linalg.eigvals(m)).max())
    settle = "unstable" if radius >= 1.0 else f"{-dt_s / math.log(radius):7.1f} s"
    return f"{radius:.4f} {settle:>9}"


def _run(job):
    kind, value, label, duration_s, dt_s, plant = job
    return job, late_error(scenario(duration_s, LIMITS[label], dt_s, plant, **{kind: value}))


if __name__ == "__main__":
    raise SystemExit(main())
