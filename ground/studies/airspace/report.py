"""``swarmlink airspace``: theory beside simulation for each protocol and fleet size.

Runs the airspace engine for every (protocol, N), prints a table, and writes
``airspace.json`` (docs/interfaces.md) and two PNG plots: the inter-vehicle
distance density with the theory curve, and the collision probability
against fleet size per protocol with the theory and its bounds.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ground.record.outputs import write_json_atomic
from ground.studies.airspace import theory as th
from ground.studies.airspace.engine import AirspaceParams, AirspaceResult, simulate
from ground.studies.sweep import Progress, run_map


def _simulate(job: tuple[str, int, AirspaceParams]) -> AirspaceResult:
    return simulate(*job)


def run_airspace(protocols: list[str], fleet: list[int], p: AirspaceParams,
                 threshold: float, *, scheduler: str | None = None, jobs: int = 1,
                 progress: Progress | None = None
                 ) -> tuple[dict[str, Any], list[AirspaceResult]]:
    """Every (protocol, fleet size) simulated (here, on ``jobs`` processes or a Dask
    cluster: `ground.studies.sweep`), beside its theory, and the capacity for ``threshold``."""
    jobs_list = [(proto, n, p) for proto in protocols for n in fleet]
    results = run_map(_simulate, jobs_list, jobs=jobs, scheduler=scheduler, progress=progress)
    rows = []
    for (proto, n, _), res in zip(jobs_list, results, strict=True):
        value, kind = th.theory(proto, n, p.collide_m, p.sense_m, p.speed_mps, p.box_m)
        rows.append({"protocol": proto, "vehicles": n,
                     "collision_probability": res.collision_probability,
                     "ci95": [float(c) for c in res.ci95], "theory": value,
                     "theory_kind": kind, "collision_steps": res.collision_steps,
                     "steps": res.steps})
    capacity: dict[str, Any] = {}
    for proto in protocols:
        ok = [r["vehicles"] for r in rows if r["protocol"] == proto
              and r["collision_probability"] <= threshold]
        theory_cap = None
        if proto == "none":
            theory_cap = th.capacity(threshold, p.collide_m, p.box_m)
        elif proto == "stop" and p.sense_m > p.speed_mps:
            theory_cap = th.stop_capacity_bound(threshold, p.collide_m, p.sense_m,
                                                p.speed_mps, p.box_m)
        capacity[proto] = {"simulated": max(ok) if ok else 0, "theory": theory_cap,
                           "theory_kind": {"none": "exact", "stop": "lower_bound"}.get(proto)
                           if theory_cap is not None else None}
    params = {**{k: v for k, v in asdict(p).items()}, "threshold": threshold,
              "replicas": p.replicas}
    return {"params": params, "results": rows, "capacity": capacity}, results


def table(report: dict[str, Any]) -> str:
    lines = [f"{'protocol':<8} {'N':>3} {'P_collision':>11} {'95 % interval':>21} "
             f"{'theory':>9} {'kind':<11}"]
    for r in report["results"]:
        lo, hi = r["ci95"]
        theory = "-" if r["theory"] is None else f"{r['theory']:.5f}"
        lines.append(f"{r['protocol']:<8} {r['vehicles']:>3} {r['collision_probability']:>11.5f} "
                     f"[{lo:.5f}, {hi:.5f}] {theory:>9} {r['theory_kind'] or '-':<11}")
    lines.append(f"capacity at P_t = {report['params']['threshold']:g}:")
    for proto, c in report["capacity"].items():
        lines.append(f"  {proto:<8} simulated {c['simulated']}  theory {c['theory']} "
                     f"({c['theory_kind'] or 'none'})")
    return "\n".join(lines)


def plots(report: dict[str, Any], results: list[AirspaceResult], p: AirspaceParams,
          out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for res in results:
        if res.vehicles != min(r.vehicles for r in results):
            continue
        e = res.distance_edges
        width = np.diff(e)
        ax.plot(0.5 * (e[:-1] + e[1:]), res.distance_hist / (res.distance_hist.sum() * width),
                label=f"{res.protocol}, N = {res.vehicles}")
    grid = np.linspace(0, p.box_m / math.sqrt(2), 400)
    ax.plot(grid, th.distance_pdf(grid, p.box_m), "k--", label="theory, independent RD")
    ax.axvline(p.sense_m, color="grey", lw=0.8, ls=":")
    paths.append(_save(plt, fig, ax, "inter-vehicle distance (m)", "density (1/m)",
                       out_dir / "distance_pdf.png"))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for proto in dict.fromkeys(r["protocol"] for r in report["results"]):
        rows = [r for r in report["results"] if r["protocol"] == proto]
        n = [r["vehicles"] for r in rows]
        y = [r["collision_probability"] for r in rows]
        err = [[r["collision_probability"] - r["ci95"][0] for r in rows],
               [r["ci95"][1] - r["collision_probability"] for r in rows]]
        line = ax.errorbar(n, y, yerr=err, marker="o", capsize=3, label=f"{proto} (sim)")
        theory = [r["theory"] for r in rows]
        if all(t is not None for t in theory):
            ax.plot(n, theory, ls="--", color=line[0].get_color(),
                    label=f"{proto} ({rows[0]['theory_kind']})")
    ax.axhline(report["params"]["threshold"], color="grey", lw=0.8, ls=":", label="threshold")
    paths.append(_save(plt, fig, ax, "fleet size N", "collision probability per step",
                       out_dir / "collision_probability.png"))
    return paths


def _save(plt, fig, ax, xlabel: str, ylabel: str, path: Path) -> Path:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write(report: dict[str, Any], results: list[AirspaceResult], p: AirspaceParams,
          out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out_dir / "airspace.json", report)
    return [out_dir / "airspace.json", *plots(report, results, p, out_dir)]
