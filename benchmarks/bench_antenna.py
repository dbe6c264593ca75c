"""Antenna control cost: controller time per antenna per step, companion CPU per tick.

* the MPCM policy-iteration controller (`controllers.pointing`), one antenna,
  10-step horizon, 6 MPCM points, warm-started each step along a moving
  geometry (target: at most 5 ms per antenna per step);
* the RSSI learner's refit (every 10 samples, 150-sample window), and its
  cost amortised per step;
* the companion computer's whole step (parsing, estimators, controllers,
  MAVLink out) per tick, measured inside the in-process runner for acda_pair
  with each controller and for acda_network5 (three antennas per UAV).

Results also go to ``benchmarks/results/bench_antenna.json``.

    python benchmarks/bench_antenna.py [--steps 500]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.radio import Pattern  # noqa: E402
from comms.scenario import load_scenario  # noqa: E402
from controllers.pointing import NeighbourBelief, OwnPath, PointingController  # noqa: E402
from controllers.rssi_learning import RssiLearner, Sample  # noqa: E402
from estimators.neighbour import ManeuverPrior  # noqa: E402
from estimators.rssi_model import RssiModel  # noqa: E402
from ground.run.inprocess import InProcessRun  # noqa: E402

DATASHEET = RssiModel(Pattern(8, 0.1), 20.0, 5.8e9, 13.0, -10.0, 0.0, 13.0, 1.0)
TRUE = DATASHEET.learned(11.5, -12.0, math.radians(12.0), 1.0)
PRIOR = ManeuverPrior(10.0, 15.0, 0.0, 1e-4, 20.0)


def controller_ms(steps: int) -> tuple[float, float]:
    ctl = PointingController(0.1, math.radians(90.0))
    theta, times, sweeps = 0.0, [], []
    for k in range(steps):
        t = k * 0.1
        own = OwnPath((12.0 * t, 0.0), 0.0, 12.0, 0.0)
        nb = NeighbourBelief((250.0 + 10.0 * t, 100.0, 0.5, 12.5, 0.02), PRIOR)
        t0 = time.perf_counter()
        theta = ctl.step(theta, own, nb, TRUE)
        times.append(time.perf_counter() - t0)
        sweeps.append(ctl.sweeps)
    return float(np.mean(times) * 1e3), float(np.mean(sweeps))


def learner_ms(steps: int) -> tuple[float, float]:
    learner = RssiLearner(DATASHEET, 0.1)
    rng = np.random.default_rng(1)
    fits, total = [], 0.0
    for k in range(steps):
        t = k * 0.1
        peer = (250.0, 12.0 * t)
        antenna = math.atan2(peer[1], peer[0]) + 0.4 * math.sin(t)
        z = float(TRUE.predict((0.0, 0.0), antenna, np.array([peer]))[0]) + rng.normal()
        n = learner.fits
        t0 = time.perf_counter()
        learner.add(Sample(z, (0.0, 0.0), antenna, peer), t)
        dt = time.perf_counter() - t0
        total += dt
        if learner.fits > n:
            fits.append(dt)
    return float(np.mean(fits) * 1e3), total / steps * 1e3


def companion_ms(scenario: str, overrides: tuple[str, ...], ticks: int) -> dict[str, float]:
    run = InProcessRun(load_scenario(scenario, overrides))
    spent: dict[str, float] = defaultdict(float)
    for node in run.nodes:
        if node.name.startswith("companion-"):
            inner = node.step

            def timed(*a, _inner=inner, _name=node.name):
                t0 = time.perf_counter()
                out = _inner(*a)
                spent[_name] += time.perf_counter() - t0
                return out

            node.step = timed
    for _ in range(ticks):
        run.step()
    return {name: s / ticks * 1e3 for name, s in sorted(spent.items())}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=500)
    args = parser.parse_args(argv)
    res: dict[str, object] = {}
    res["controller_ms_per_antenna_step"], res["controller_mean_sweeps"] = controller_ms(
        args.steps)
    res["learner_fit_ms"], res["learner_ms_per_step"] = learner_ms(args.steps)
    print(f"MPCM policy iteration: {res['controller_ms_per_antenna_step']:.3f} ms per antenna "
          f"per step ({res['controller_mean_sweeps']:.2f} sweeps on average)")
    print(f"RSSI learner: {res['learner_fit_ms']:.2f} ms per refit, "
          f"{res['learner_ms_per_step']:.3f} ms per step amortised")
    for label, scn, overrides in (
            ("acda_pair fixed", "acda_pair", ("onboard.antenna_controller=fixed",)),
            ("acda_pair gps_align", "acda_pair", ("onboard.antenna_controller=gps_align",)),
            ("acda_pair mpcm_pi", "acda_pair", ("onboard.antenna_controller=mpcm_pi",)),
            ("acda_network5 mpcm_pi", "acda_network5", ())):
        per = companion_ms(scn, overrides, min(args.steps, 300))
        mean = float(np.mean(list(per.values())))
        res[f"companion_ms_per_tick[{label}]"] = mean
        print(f"companion CPU per tick, {label:24s}: {mean:6.2f} ms "
              f"({', '.join(f'{k} {v:.2f}' for k, v in per.items())})")
    ok = res["controller_ms_per_antenna_step"] + res["learner_ms_per_step"] <= 5.0
    print(f"target (<= 5 ms per antenna per step): {'met' if ok else 'NOT met'}")
    out = ROOT / "benchmarks" / "results" / "bench_antenna.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
