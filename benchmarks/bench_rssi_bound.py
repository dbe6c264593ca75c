"""The neighbour filters' errors beside what the RSSI readings allow (docs/models.md 5.4;
`estimators.rssi_information`): the GPS-free case of the issue that asks for a consistent
RSSI-only filter. Two parts.

**On the filters' model** (`ground.studies.rssi_pair`, ``--study-seeds`` seeds of 45 s, dt 1
and 0.1 s, close (40 m, side by side) and far (360 m)): the readings drawn from the model
the particle filter assumes (its shift and level errors included), the UKF + MPCM IMM and
the particle filter on the same readings (one a tick, as the UKF takes them; the particle
filter also with both directions'), beside the Cramer-Rao bound of that model: RMS
position error, its ratio to the bound, mean NEES over its dimension (3).

**In the swarm.** Two smooth-turn UAVs (acda_pair's radio and antennas, GPS sigma 1 m,
never denied), dt 1 s, 45 s, ``--seeds`` seeds, `mpcm_pi` pointing, in process, for each
estimator (gps, rssi, fusion) in two geometries:

* ``far``: acda_pair's start, 316 m apart;
* ``close``: 40 m apart, side by side on the same heading (the seed's regime).

The companions' ``rssi`` mode runs the particle filter. For UAV 1's estimate of UAV 2 it
prints the mean position error, the mean NEES (3 dof: x, y, heading), and the Cramer-Rao
bound along the true trajectory (`track_bound`: the
filter's prior, its kept-maneuver process noise, two readings a tick, both directions; the
own antenna's true heading from plates.csv): its mean RMS position bound and the error's
ratio to it. Two bounds: with the filter's own model (the datasheet's, sigma 3.16 dB), and
with the truth's (the observer's true environment, 1 dB of receiver noise: what the
readings allow an estimator that knew the environment). The bound knows the maneuver
switches (module docstring): a ratio near 1 is out of reach for an estimator that must
detect them, but a ratio of 100 is not a detection problem.

    python benchmarks/bench_rssi_bound.py [--seeds 10] [--study-seeds 20]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.scenario import load_scenario  # noqa: E402
from estimators.neighbour import ManeuverPrior  # noqa: E402
from estimators.rssi_model import RssiModel  # noqa: E402
from ground.start import run_inprocess  # noqa: E402
from ground.studies.rssi_pair import PairCase, simulate  # noqa: E402
from ground.studies.track_bounds import observed_track, position_bound, true_model  # noqa: E402

BASE = ("run.dt_s=1.0", "run.duration_s=45", "gps.denied=[]")
GEOMETRIES = {
    "far": (),
    "close": ("vehicle.2.start.x_m=0.0", "vehicle.2.start.y_m=40.0",
              "vehicle.2.start.heading_deg=0.0"),
}
ESTIMATORS = ("gps", "rssi", "fusion")


def rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


def bounds(scn, out: Path) -> tuple[np.ndarray, np.ndarray]:
    """The RMS position bound of UAV 1's view of UAV 2 per tick, RSSI alone: the filter's
    model, and the truth's (`ground.studies.track_bounds`)."""
    track = observed_track(out, 1, 2)
    return tuple(position_bound(scn, track, m, use_fixes=False)
                 for m in (RssiModel.datasheet(scn), true_model(scn, 1, 2)))


def run_case(geometry: str, estimator: str, seed: int) -> dict:
    scn = load_scenario("acda_pair", (*BASE, *GEOMETRIES[geometry],
                                      f'onboard.estimator="{estimator}"'), seed=seed)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        run_inprocess(scn, out)
        est = [r for r in rows(out / "estimates.csv")
               if r["observer"] == "1" and r["target"] == "2"]
        err = np.array([float(r["position_error_m"]) for r in est])
        nees = np.array([float(r["nees"]) for r in est])
        b_model, b_true = bounds(scn, out)
    return {"error_m": float(err.mean()), "nees": float(np.mean(nees[np.isfinite(nees)])),
            "bound_model_m": float(b_model.mean()), "bound_true_m": float(b_true.mean())}


def study(seeds: int) -> dict:
    scn = load_scenario("acda_pair")
    prior = ManeuverPrior.from_mobility(scn.vehicle(2).mobility)
    model = RssiModel.datasheet(scn)
    out = {}
    print(f"on the filters' model: {seeds} seeds of 45 s; RMS error, x the bound (the model's "
          f"shift and level unknown), mean NEES / 3")
    print(f"{'dt s':>5} {'geometry':<8} {'filter':<22} {'RMS error m':>11} {'x bound':>8} "
          f"{'NEES/3':>7}")
    for dt in (1.0, 0.1):
        for name, offset in (("close", (0.0, 40.0)), ("far", (300.0, 200.0))):
            for readings in (1, 2):
                case = PairCase(dt_s=dt, steps=int(round(45 / dt)), start_offset_m=offset,
                                readings=readings)
                filters = ("ukf", "particles") if readings == 1 else ("particles",)
                runs = [simulate(case, prior, model, s, filters) for s in range(seeds)]
                bound = math.sqrt(np.mean([np.mean(r.bound_unknown_m**2) for r in runs]))
                for f in filters:
                    rms = math.sqrt(np.mean([np.mean(r.errors_m[f] ** 2) for r in runs]))
                    nees = float(np.mean([np.mean(r.nees[f]) for r in runs]))
                    label = f"{f}, {readings} reading{'s' if readings > 1 else ''}"
                    out[f"{dt}/{name}/{label}"] = {"rms_error_m": rms, "bound_m": bound,
                                                   "mean_nees": nees}
                    print(f"{dt:>5} {name:<8} {label:<22} {rms:>11.2f} {rms / bound:>8.2f} "
                          f"{nees / 3:>7.2f}")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--study-seeds", type=int, default=20, dest="study_seeds")
    args = ap.parse_args()
    results = {"study": study(args.study_seeds)}
    print(f"\nin the swarm: UAV 1's estimate of UAV 2, dt 1 s, 45 s, seeds 1-{args.seeds} "
          f"(means over runs)")
    print(f"{'geometry':<8} {'estimator':<9} {'error m':>9} {'NEES':>8} {'bound m':>9} "
          f"{'x bound':>8} {'true bound m':>12} {'x bound':>8}")
    for geometry in GEOMETRIES:
        for estimator in ESTIMATORS:
            runs = [run_case(geometry, estimator, s) for s in range(1, args.seeds + 1)]
            mean = {k: float(np.mean([r[k] for r in runs])) for k in runs[0]}
            results[f"{geometry}/{estimator}"] = {"mean": mean, "runs": runs}
            print(f"{geometry:<8} {estimator:<9} {mean['error_m']:>9.3f} {mean['nees']:>8.2f} "
                  f"{mean['bound_model_m']:>9.3f} "
                  f"{mean['error_m'] / mean['bound_model_m']:>8.1f} "
                  f"{mean['bound_true_m']:>12.3f} "
                  f"{mean['error_m'] / mean['bound_true_m']:>8.1f}")
    print("(the bound is the RSSI readings' alone: for gps and fusion it is not theirs)")
    path = ROOT / "benchmarks" / "results" / "bench_rssi_bound.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
