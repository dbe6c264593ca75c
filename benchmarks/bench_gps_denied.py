"""Without GPS: the neighbour estimators and the antenna controllers, seeded, beside the
Cramer-Rao bound of each run (docs/models.md 5.4-5.5; `ground.studies.track_bounds`).

Three parts, every run in process, UAV 1's and UAV 2's estimates of each other:

1. **Regimes** (GPS sigma 1 m, never denied, 45 s, ``mpcm_pi`` pointing), the estimators
   gps, rssi and fusion on the same seeds, at dt 1 s and 0.1 s:

   * ``close``: gps_denied_pair's loiter, 40 m apart side by side (20-90 m over a run);
   * ``far``: acda_pair's start, 316 m apart (the pair drifts to 200-1000 m).

   Per estimator: mean position error, mean NEES over its 3 dof (x, y, heading), the
   RMS bound of two models and the RMS error over it (the filter's model: the datasheet's
   3.2 dB with the rssi mode's unknown shift and level; the truth's: the true environment
   and 1 dB, nothing unknown; both with the fixes for gps and fusion), and fusion - gps
   (mean errors) paired by seed with its 95 % t interval. An efficient estimator's mean
   error is 0.89 x its RMS error (a 2-D Gaussian's).
2. **Denial**: acda_pair (dt 0.1, both UAVs without GPS 35-55 s), fusion, ``mpcm_pi``
   against ``gps_align``: during the denial the neighbour's mean error, NEES / 3, the RMS
   error over both bounds, mean |pointing error|, mean RSSI, and the paired RSSI
   advantage of mpcm_pi beside the most any controller could gain (both antennas on their
   true optima, `peak_rssi_dbm`).
3. **gps_denied_pair**'s columns (dt 0.1, denied 30-50 s): each estimator's error and
   NEES / 3 before and during the denial, each controller's RSSI and pointing.

    python benchmarks/bench_gps_denied.py [--seeds 50] [--jobs 2] [--parts 1,2,3]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.scenario import load_scenario  # noqa: E402
from estimators.neighbour_particles import LEVEL_SD_DB, LEVEL_TAU_S, SHIFT_SD_RAD  # noqa: E402
from estimators.rssi_model import RssiModel  # noqa: E402
from ground.start import run_inprocess  # noqa: E402
from ground.studies.track_bounds import (  # noqa: E402
    observed_track,
    peak_rssi_dbm,
    position_bound,
    true_model,
)

REGIMES = {
    "close": ("gps_denied_pair", ()),
    "far": ("acda_pair", ()),
}
LINKS = ("1->2", "2->1")
RUN = {"run": (0.0, math.inf)}


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _ci95(x: np.ndarray) -> tuple[float, float]:
    half = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))
    return float(x.mean() - half), float(x.mean() + half)


def one(job: tuple) -> dict:
    """One run: the estimates' errors and NEES in the windows, the bounds at the same
    ticks, the links' pointing and RSSI in the denial."""
    part, name, sets, seed, windows = job
    scn = load_scenario(name, sets, seed=seed)
    estimator = scn.onboard.estimator
    figures = {label: {"errors": [], "nees": [], "bound_model": [], "bound_true": [],
                       "peak_rssi": []} for label in windows}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        metrics = run_inprocess(scn, out)
        est = _rows(out / "estimates.csv")
        for obs, tgt in ((1, 2), (2, 1)):
            track = observed_track(out, obs, tgt)
            gps = estimator in ("gps", "fusion")
            readings = 0 if estimator == "gps" else 2
            model = position_bound(scn, track, RssiModel.datasheet(scn),
                                   readings_per_tick=readings, use_fixes=gps,
                                   shift_sd_rad=SHIFT_SD_RAD, level_sd_db=LEVEL_SD_DB,
                                   level_tau_s=LEVEL_TAU_S)
            truth = position_bound(scn, track, true_model(scn, obs, tgt),
                                   readings_per_tick=readings, use_fixes=gps)
            at = {int(k): i for i, k in enumerate(track.ticks)}
            peak = peak_rssi_dbm(scn, track)
            for label, (start, end) in windows.items():
                inside = (track.times_s >= start) & (track.times_s < end)
                figures[label]["peak_rssi"].extend(peak[inside].tolist())
            for r in est:
                k = int(r["tick"])
                if int(r["observer"]) != obs or int(r["target"]) != tgt or k not in at:
                    continue
                t = float(r["t_s"])
                for label, (start, end) in windows.items():
                    if start <= t < end:
                        f = figures[label]
                        f["errors"].append(float(r["position_error_m"]))
                        f["nees"].append(float(r["nees"]))
                        f["bound_model"].append(float(model[at[k]]))
                        f["bound_true"].append(float(truth[at[k]]))
    res = {f"{k}/{label}": float(np.mean(v)) for label, f in figures.items()
           for k, v in f.items()}
    for label, f in figures.items():  # mean squares: the ratios are RMS against RMS
        for k in ("errors", "bound_model", "bound_true"):
            res[f"ms_{k}/{label}"] = float(np.mean(np.square(f[k])))
    links = metrics["links"]
    res["pointing_rad"] = float(np.mean([links[k]["mean_abs_pointing_error_rad"] for k in LINKS]))
    res["rssi_dbm"] = float(np.mean([links[k]["mean_rssi_dbm"] for k in LINKS]))
    if "gps_denied" in links[LINKS[0]]:
        den = [links[k]["gps_denied"] for k in LINKS]
        res["denied_pointing_rad"] = float(np.mean([d["mean_abs_pointing_error_rad"]
                                                    for d in den]))
        res["denied_rssi_dbm"] = float(np.mean([d["mean_rssi_dbm"] for d in den]))
    return {"part": part, "name": name, "sets": list(sets), "seed": seed, **res}


def _jobs(parts: set[int], seeds: int) -> list[tuple]:
    jobs = []
    if 1 in parts:
        for regime, (name, extra) in REGIMES.items():
            for dt in (1.0, 0.1):
                for estimator in ("gps", "rssi", "fusion"):
                    sets = (*extra, f"run.dt_s={dt}", "run.duration_s=45", "gps.denied=[]",
                            f'onboard.estimator="{estimator}"')
                    jobs += [(f"1/{regime}/{dt}/{estimator}", name, sets, s, RUN)
                             for s in range(1, seeds + 1)]
    if 2 in parts:
        for ctl in ("mpcm_pi", "gps_align"):
            sets = (f"onboard.antenna_controller={ctl}",)
            jobs += [(f"2/{ctl}", "acda_pair", sets, s, {"denied": (35.0, 55.0)})
                     for s in range(1, seeds + 1)]
    if 3 in parts:
        for key, value in (("estimator", "gps"), ("estimator", "rssi"),
                           ("estimator", "fusion"), ("antenna_controller", "mpcm_pi"),
                           ("antenna_controller", "gps_align"),
                           ("antenna_controller", "fixed")):
            sets = (f'onboard.{key}="{value}"',)
            jobs += [(f"3/{value}", "gps_denied_pair", sets, s,
                      {"before": (0.0, 30.0), "denied": (30.0, 50.0)})
                     for s in range(1, seeds + 1)]
    return jobs


def _rms(rows: list[dict], key: str) -> float:
    """The root of a mean square over runs (each run's own mean square under ``key``)."""
    return math.sqrt(float(np.mean([r[key] for r in rows])))


def _by(rows: list[dict], part: str) -> list[dict]:
    return sorted((r for r in rows if r["part"] == part), key=lambda r: r["seed"])


def report(rows: list[dict], parts: set[int]) -> dict:
    out = {}
    if 1 in parts:
        print("\n1. regimes: 45 s, GPS always, mpcm_pi; means over seeds and both UAVs")
        print(f"{'regime':<6} {'dt':>4} {'estimator':<9} {'error m':>8} {'NEES/3':>7} "
              f"{'model bound m':>13} {'x':>5} {'true bound m':>12} {'x':>5}"
              f"   fusion - gps m [95 %]")
        for regime in REGIMES:
            for dt in (1.0, 0.1):
                for estimator in ("gps", "rssi", "fusion"):
                    rs = _by(rows, f"1/{regime}/{dt}/{estimator}")
                    err = np.array([r["errors/run"] for r in rs])
                    rms, model, true = (_rms(rs, f"ms_{k}/run") for k in
                                        ("errors", "bound_model", "bound_true"))
                    row = {"error_m": float(err.mean()), "rms_error_m": rms,
                           "nees_per_dof": float(np.mean([r["nees/run"] for r in rs]) / 3),
                           "model_bound_m": model, "x_model_bound": rms / model,
                           "true_bound_m": true, "x_true_bound": rms / true}
                    extra = ""
                    if estimator == "fusion":
                        gps = np.array([r["errors/run"]
                                        for r in _by(rows, f"1/{regime}/{dt}/gps")])
                        diff = err - gps
                        row["minus_gps_m"] = float(diff.mean())
                        row["minus_gps_ci95"] = _ci95(diff)
                        extra = (f"   {diff.mean():+.4f} [{row['minus_gps_ci95'][0]:+.4f}, "
                                 f"{row['minus_gps_ci95'][1]:+.4f}]")
                    out[f"{regime}/{dt}/{estimator}"] = row
                    print(f"{regime:<6} {dt:>4} {estimator:<9} {row['error_m']:>8.3f} "
                          f"{row['nees_per_dof']:>7.2f} {model:>13.3f} "
                          f"{row['x_model_bound']:>5.2f} {true:>12.3f} "
                          f"{row['x_true_bound']:>5.2f}{extra}")
    if 2 in parts:
        print("\n2. acda_pair's denial (35-55 s), fusion: means over seeds and both UAVs")
        print(f"{'controller':<10} {'error m':>8} {'NEES/3':>7} {'x model bound':>13} "
              f"{'x true bound':>12} {'pointing rad':>12} {'RSSI dBm':>9}")
        for ctl in ("mpcm_pi", "gps_align"):
            rs = _by(rows, f"2/{ctl}")
            row = {k: float(np.mean([r[k] for r in rs])) for k in
                   ("errors/denied", "nees/denied", "denied_pointing_rad", "denied_rssi_dbm")}
            row["x_model_bound"] = _rms(rs, "ms_errors/denied") / _rms(
                rs, "ms_bound_model/denied")
            row["x_true_bound"] = _rms(rs, "ms_errors/denied") / _rms(rs, "ms_bound_true/denied")
            out[f"denial/{ctl}"] = row
            print(f"{ctl:<10} {row['errors/denied']:>8.2f} {row['nees/denied'] / 3:>7.2f} "
                  f"{row['x_model_bound']:>13.2f} {row['x_true_bound']:>12.2f} "
                  f"{row['denied_pointing_rad']:>12.4f} {row['denied_rssi_dbm']:>9.2f}")
        mp, ga = _by(rows, "2/mpcm_pi"), _by(rows, "2/gps_align")
        for name, key, text in (
                ("rssi_advantage_db", "denied_rssi_dbm", "mpcm_pi - gps_align RSSI in the denial"),
                ("peak_advantage_db", "peak_rssi/denied", "both antennas on their true optima "
                 "- gps_align (the most any controller can gain)")):
            diff = np.array([a[key] - b["denied_rssi_dbm"] for a, b in zip(mp, ga, strict=True)])
            lo, hi = _ci95(diff)
            out[f"denial/{name}"] = {"mean": float(diff.mean()), "ci95": (lo, hi)}
            print(f"{text}: {diff.mean():+.2f} dB [{lo:+.2f}, {hi:+.2f}]")
    if 3 in parts:
        print("\n3. gps_denied_pair (dt 0.1, denied 30-50 s): means over seeds and both UAVs")
        print(f"{'variant':<10} {'error before m':>14} {'NEES/3':>7} {'error denied m':>14} "
              f"{'NEES/3':>7} {'RSSI dBm':>9} {'pointing rad':>12} {'denied':>8} {'denied':>8}")
        for value in ("gps", "rssi", "fusion", "mpcm_pi", "gps_align", "fixed"):
            b = _by(rows, f"3/{value}")
            row = {"error_before_m": float(np.mean([r["errors/before"] for r in b])),
                   "nees_before": float(np.mean([r["nees/before"] for r in b]) / 3),
                   "error_denied_m": float(np.mean([r["errors/denied"] for r in b])),
                   "nees_denied": float(np.mean([r["nees/denied"] for r in b]) / 3),
                   "rssi_dbm": float(np.mean([r["rssi_dbm"] for r in b])),
                   "pointing_rad": float(np.mean([r["pointing_rad"] for r in b])),
                   "denied_rssi_dbm": float(np.mean([r["denied_rssi_dbm"] for r in b])),
                   "denied_pointing_rad": float(np.mean([r["denied_pointing_rad"] for r in b]))}
            out[f"gps_denied_pair/{value}"] = row
            print(f"{value:<10} {row['error_before_m']:>14.2f} {row['nees_before']:>7.2f} "
                  f"{row['error_denied_m']:>14.2f} {row['nees_denied']:>7.2f} "
                  f"{row['rssi_dbm']:>9.2f} {row['pointing_rad']:>12.3f} "
                  f"{row['denied_rssi_dbm']:>8.2f} {row['denied_pointing_rad']:>8.3f}")
        print("(RSSI and pointing: the whole run, then the denial; the estimator rows fly "
              "mpcm_pi, the controller rows fusion)")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--parts", default="1,2,3")
    args = ap.parse_args()
    parts = {int(p) for p in args.parts.split(",") if p}
    jobs = _jobs(parts, args.seeds)
    print(f"{len(jobs)} runs, {args.seeds} seeds, {args.jobs} at a time", flush=True)
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(one, jobs, chunksize=4))
    summary = report(rows, parts)
    path = ROOT / "benchmarks" / "results" / "bench_gps_denied.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps({"summary": summary, "runs": rows}, indent=1) + "\n")
    print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
