"""Antenna control at several step sizes (issue 16, deliverable 5): mpcm_pi against gps_align.

The acceptance setting, ``comms.scenario.generate.shifted_pair``: acda_pair for
2 min without the GPS denial, each side's environment shifted by 10-20 deg and
each plate starting up to 90 deg off, drawn per seed; the same scenarios for
both controllers. Per dt prints, over the seeds and both links:

* mean |pointing error| of each controller (target for mpcm_pi: <= 0.07 rad at dt
  0.1 and 0.5);
* the paired RSSI advantage of mpcm_pi over gps_align (per seed, the mean of both
  links), its mean and 95 % t interval (target: >= 2 dB, interval above 0);
* the learned shift against the truth (mean |error|), which is what limits the
  pointing when the step grows;
* ``ideal``: the advantage of pointing perfectly at the shifted optimum against
  pointing at the line of sight, from the pattern and the drawn shifts (the most
  any controller can gain over gps_align on these seeds).

    python benchmarks/bench_antenna_dt.py [--seeds 6] [--first-seed 1] [--dts 0.1,0.5,1.0]
        [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.radio import Pattern  # noqa: E402
from comms.scenario import load_scenario  # noqa: E402
from comms.scenario.generate import shifted_pair  # noqa: E402
from ground.start import run_inprocess  # noqa: E402

LINKS = ("1->2", "2->1")


def ideal_advantage_db(scn) -> float:
    """Per link, both sides' gain at the line of sight below their gain at the optimum."""
    pattern = Pattern(scn.antenna.elements, scn.antenna.spacing_wavelengths)
    loss = 0.0
    for sysid in (1, 2):
        env = scn.vehicle(sysid).environment
        gmax = scn.antenna.gain_max_dbi if env.gain_max_dbi is None else env.gain_max_dbi
        gmin = scn.antenna.gain_min_dbi if env.gain_min_dbi is None else env.gain_min_dbi
        g = pattern.gain_dbi(np.radians([0.0, env.shift_deg]), gmax, gmin)
        loss += float(g[0] - g[1])
    return loss


def one(args: tuple[int, float, str]) -> dict:
    seed, dt_s, controller = args
    sets = shifted_pair(seed, dt_s, controller)
    scn = load_scenario("acda_pair", sets)
    metrics = run_inprocess(scn)
    learned = [abs(metrics["learning"][f"{a}/{b}"]["shift_deg"]
                   - scn.vehicle(a).environment.shift_deg)
               for a, b in ((1, 2), (2, 1))
               if f"{a}/{b}" in metrics.get("learning", {})]
    return {"seed": seed, "dt_s": dt_s, "controller": controller,
            "pointing": [metrics["links"][k]["mean_abs_pointing_error_rad"] for k in LINKS],
            "rssi": [metrics["links"][k]["mean_rssi_dbm"] for k in LINKS],
            "shift_error_deg": learned, "ideal_db": ideal_advantage_db(scn)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--first-seed", type=int, default=1, help="seeds first..first+seeds-1")
    ap.add_argument("--dts", default="0.1,0.5,1.0")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    dts = [float(x) for x in args.dts.split(",")]
    jobs = [(seed, dt, ctl) for dt in dts
            for seed in range(args.first_seed, args.first_seed + args.seeds)
            for ctl in ("mpcm_pi", "gps_align")]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(one, jobs))
    print(f"{'dt':>4} {'err mpcm_pi':>11} {'err gps_align':>13} {'dRSSI dB':>8} "
          f"{'95 % interval':>16} {'ideal dB':>8} {'shift err deg':>13}")
    summary = []
    for dt in dts:
        mp = sorted((r for r in rows if r["dt_s"] == dt and r["controller"] == "mpcm_pi"),
                    key=lambda r: r["seed"])
        ga = sorted((r for r in rows if r["dt_s"] == dt and r["controller"] == "gps_align"),
                    key=lambda r: r["seed"])
        diff = np.array([np.mean(a["rssi"]) - np.mean(b["rssi"])
                         for a, b in zip(mp, ga, strict=True)])
        half = stats.t.ppf(0.975, len(diff) - 1) * diff.std(ddof=1) / math.sqrt(len(diff))
        row = {"dt_s": dt, "mpcm_pi_pointing_rad": float(np.mean([r["pointing"] for r in mp])),
               "gps_align_pointing_rad": float(np.mean([r["pointing"] for r in ga])),
               "rssi_advantage_db": float(diff.mean()),
               "rssi_advantage_ci95": [float(diff.mean() - half), float(diff.mean() + half)],
               "shift_error_deg": float(np.mean([e for r in mp for e in r["shift_error_deg"]])),
               "ideal_db": float(np.mean([r["ideal_db"] for r in mp]))}
        summary.append(row)
        lo, hi = row["rssi_advantage_ci95"]
        print(f"{dt:4.1f} {row['mpcm_pi_pointing_rad']:11.3f} "
              f"{row['gps_align_pointing_rad']:13.3f} "
              f"{row['rssi_advantage_db']:8.2f} [{lo:6.2f}, {hi:6.2f}] {row['ideal_db']:8.2f} "
              f"{row['shift_error_deg']:13.1f}", flush=True)
    out = ROOT / "benchmarks" / "results" / "bench_antenna_dt.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"summary": summary, "runs": rows}, indent=1))


if __name__ == "__main__":
    main()
