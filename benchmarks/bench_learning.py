"""RSSI-model learning in a network and in a pair (controllers.rssi_learning, docs/models.md
6.1): per antenna, the learned shift, G_max and G_min against the truth, the reported sd
and whether its 95 % interval holds the truth; per link, the pointing error against the
true optimum from ``--from-s`` to the end (mean |error| and the 95th percentile of
|error|: at least 95 % of ticks within it); and where the shift's error comes from: each
run's learner inputs replayed (`ground.studies.learning`) as recorded (``shared``), with
the neighbour's gain taken at its peak (``blind``, the learner before the network
issue), with the neighbour's true loss taken out (``truth``) and with fresh readings of
the own dither alone (``own``).

Every run in process, default ``mpcm_pi`` pointing and ``fusion`` estimator:
``acda_network5`` (40 s, 14 antennas) and ``acda_pair`` (60 s with its 20 s GPS denial,
2 antennas), seeds 1..N. The figures the learning issue asks for:

* learned shift within 3 deg of the truth on >= 90 % of antennas, within 5 deg on all,
  none at a bound; G_max within 1 dB;
* the reported 95 % interval of the shift holds the truth on >= 90 % of antennas;
* acda_network5 pointing: every link's |error| <= 0.2 rad on >= 95 % of ticks (its p95
  below 0.2) and its mean |error| <= 0.08 rad.

A link's readings see only the sum of both ends' peak gains; the learner splits it
evenly (rssi_learning), so G_max is right where both ends' environments cost the same
(acda_network5: all 11.5 dBi; acda_pair: 11.5 and 12.0).

    python benchmarks/bench_learning.py [--seeds 10] [--jobs 2] [--from-s 10]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.scenario import load_scenario  # noqa: E402
from comms.scenario.actions import SeriesExpect  # noqa: E402
from ground.studies.learning import VARIANTS, record, replay, true_side  # noqa: E402

SCENARIOS = ("acda_network5", "acda_pair")


def one(args: tuple[str, int, float]) -> dict:
    name, seed, from_s = args
    scn = load_scenario(name, (f"run.seed={seed}",))
    end = scn.run.duration_s
    series = tuple(SeriesExpect(f"links.{a}->{b}.pointing_error_rad", (from_s, end), "<", 0.2,
                                stat) for a, b in scn.links() for stat in ("abs_mean", "abs_p95"))
    scn = dataclasses.replace(scn, expect=series)
    rec = record(scn)
    found = [o.found for o in rec.outcomes]
    links = {f"{a}->{b}": (found[2 * k], found[2 * k + 1])
             for k, (a, b) in enumerate(scn.links())}
    antennas = {}
    for key, got in rec.metrics.get("learning", {}).items():
        own, peer = (int(x) for x in key.split("/"))
        gmax, gmin, shift = true_side(scn, own)
        replayed = {v: math.degrees(replay(scn, rec, own, peer, v, seed).params[2] - shift)
                    for v in VARIANTS}
        antennas[key] = {"shift_err_deg": -got["shift_deg"] - math.degrees(shift),
                         "sd_deg": math.inf if got["shift_sd_deg"] is None
                         else got["shift_sd_deg"], "gmax_err_db": got["gain_max_dbi"] - gmax,
                         "gmin_err_db": got["gain_min_dbi"] - gmin,
                         "at_bound": got["at_bound"], "converged": got["converged"],
                         "replayed": replayed}
    return {"name": name, "seed": seed, "antennas": antennas, "links": links}


def report(name: str, runs: list[dict]) -> None:
    rows = [a for r in runs for a in r["antennas"].values()]
    err = np.array([a["shift_err_deg"] for a in rows])
    sd = np.array([a["sd_deg"] for a in rows])
    gmax = np.array([a["gmax_err_db"] for a in rows])
    gmin = np.array([a["gmin_err_db"] for a in rows])
    print(f"\n{name}: {len(runs)} seeds, {len(rows)} antennas")
    print(f"  shift error: mean {err.mean():+.2f} deg, mean |e| {np.abs(err).mean():.2f}, "
          f"max |e| {np.abs(err).max():.2f}; within 3 deg {np.mean(np.abs(err) <= 3):.0%}, "
          f"within 5 deg {np.mean(np.abs(err) <= 5):.0%}")
    print(f"  reported sd: median {np.median(sd):.2f} deg; 95 % interval holds the truth on "
          f"{np.mean(np.abs(err) <= 1.96 * sd):.0%}; |e| / sd RMS "
          f"{math.sqrt(np.mean((err / sd) ** 2)):.2f}")
    print(f"  at a bound: {sum(a['at_bound'] for a in rows)}; converged at the end: "
          f"{sum(a['converged'] for a in rows)}")
    print(f"  G_max error: mean {gmax.mean():+.2f} dB, max |e| {np.abs(gmax).max():.2f}; "
          f"G_min error: mean {gmin.mean():+.2f} dB, max |e| {np.abs(gmin).max():.2f}")
    for r in runs:
        worst = max(r["antennas"].items(), key=lambda kv: abs(kv[1]["shift_err_deg"]))
        print(f"    seed {r['seed']:3d}: worst antenna {worst[0]} {worst[1]['shift_err_deg']:+.2f} "
              f"deg (sd {worst[1]['sd_deg']:.2f})")
    means = np.array([m for r in runs for m, _ in r["links"].values()])
    p95 = np.array([p for r in runs for _, p in r["links"].values()])
    print(f"  pointing (per link and seed, {len(means)}): mean |e| max {means.max():.3f} rad "
          f"(above 0.08: {np.sum(means > 0.08)}), p95 |e| max {p95.max():.3f} rad "
          f"(above 0.2: {np.sum(p95 > 0.2)})")
    print("  the shift's error, the inputs replayed (deg; the shared replay is the run's):")
    for v in VARIANTS:
        e = np.abs([a["replayed"][v] for a in rows])
        print(f"    {v:6s}: mean |e| {e.mean():.2f}, max {e.max():.2f}, "
              f"within 3 deg {np.mean(e <= 3):.0%}, within 5 deg {np.mean(e <= 5):.0%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--from-s", type=float, default=10.0)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    args = ap.parse_args()
    names = args.scenarios.split(",")
    jobs = [(n, s, args.from_s) for n in names for s in range(1, args.seeds + 1)]
    with ProcessPoolExecutor(args.jobs) as pool:
        out = list(pool.map(one, jobs))
    for n in names:
        report(n, [r for r in out if r["name"] == n])


if __name__ == "__main__":
    main()
