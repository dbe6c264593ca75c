"""``swarmlink batch``: one scenario over N seeds in-process, with 95 % intervals.

Seeds are ``seed, seed + 1, ...``. Every numeric leaf of each run's metrics
(except wall-clock fields) is summarised by its mean and a Student-t 95 %
confidence interval of the mean; ``batch.json`` follows docs/interfaces.md.

Variants (``--set onboard.antenna_controller=mypkg.ctl:Steer,mpcm_pi,gps_align``): each
value runs on the same seeds (`run_batch` per variant), and `compare` gives every
variant's mean and interval beside the paired differences against the first: the
difference seed by seed, its mean and its Student-t 95 % interval (the same seeds make
the comparison paired, which removes what the seeds share).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from scipy import stats

from comms.scenario import Scenario
from ground.record.outputs import write_json_atomic
from ground.record.recorder import WALL_CLOCK_FIELDS
from ground.start import run_inprocess
from ground.studies.sweep import Progress, run_map

HEADLINE = ("links.", "estimation.", "intention.", "learning.", "airspace.", "vehicles.")


def numeric_leaves(tree: Any, prefix: str = "") -> dict[str, float]:
    """Flatten nested dicts into ``{"a.b.c": number}`` (booleans count as 0/1)."""
    out: dict[str, float] = {}
    if isinstance(tree, dict):
        for key, value in tree.items():
            if not prefix and key in WALL_CLOCK_FIELDS:
                continue
            out.update(numeric_leaves(value, f"{prefix}.{key}" if prefix else str(key)))
    elif isinstance(tree, bool):
        out[prefix] = float(tree)
    elif isinstance(tree, int | float) and math.isfinite(tree):
        out[prefix] = float(tree)
    return out


def mean_ci95(values: list[float]) -> tuple[float, tuple[float, float]]:
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, (mean, mean)
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    half = stats.t.ppf(0.975, n - 1) * math.sqrt(var / n)
    return mean, (mean - half, mean + half)


def _one(scn: Scenario) -> dict[str, Any]:
    return run_inprocess(scn)


@dataclass
class BatchSummary:
    scenario: str
    seeds: list[int]
    metrics: dict[str, dict[str, Any]]

    def to_json(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "runs": len(self.seeds), "seeds": self.seeds,
                "metrics": self.metrics}

    def table(self, headline: tuple[str, ...] = HEADLINE) -> str:
        keys = [k for k in self.metrics if k.startswith(headline) and "samples" not in k]
        width = max((len(k) for k in keys), default=10)
        lines = [f"{self.scenario}: {len(self.seeds)} runs, seeds {self.seeds[0]}.."
                 f"{self.seeds[-1]}", f"{'metric':<{width}}  {'mean':>12}  95 % interval"]
        for k in keys:
            m = self.metrics[k]
            lo, hi = m["ci95"]
            lines.append(f"{k:<{width}}  {m['mean']:>12.4g}  [{lo:.4g}, {hi:.4g}]")
        return "\n".join(lines)


def run_batch(scn: Scenario, runs: int, *, jobs: int = 1, out_dir: Path | None = None,
              scheduler: str | None = None, progress: Progress | None = None) -> BatchSummary:
    """``runs`` seeds of ``scn`` in process: here, on ``jobs`` local processes, or on the
    Dask cluster of ``scheduler`` (`ground.studies.sweep`); the same summary wherever they ran."""
    if runs < 1:
        raise ValueError(f"runs: expected at least 1, found {runs}")
    seeds = [scn.run.seed + i for i in range(runs)]
    scenarios = [replace(scn, run=replace(scn.run, seed=s)) for s in seeds]
    results = run_map(_one, scenarios, jobs=jobs, scheduler=scheduler, progress=progress)
    leaves = [numeric_leaves(r) for r in results]
    common = sorted(set.intersection(*(set(lf) for lf in leaves)))
    summary: dict[str, dict[str, Any]] = {}
    for key in common:
        values = [lf[key] for lf in leaves]
        mean, ci = mean_ci95(values)
        summary[key] = {"mean": mean, "ci95": list(ci), "values": values}
    out = BatchSummary(scn.run.name, seeds, summary)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out_dir / "batch.json", out.to_json())
    return out


@dataclass
class VariantReport:
    """Variants of one scenario on the same seeds: each one's summary, and per metric the
    paired difference (variant - first) seed by seed, its mean and 95 % interval."""

    key: str  # the swept --set key
    labels: list[str]  # its values, the first the baseline
    summaries: list[BatchSummary]
    differences: dict[str, dict[str, dict[str, Any]]]  # label -> metric -> mean, ci95

    def to_json(self) -> dict[str, Any]:
        first = self.summaries[0]
        return {**first.to_json(), "variants": [
            {"set": f"{self.key}={label}", "metrics": s.metrics}
            for label, s in zip(self.labels, self.summaries, strict=True)],
            "differences": {f"{self.key}={label}": d for label, d in self.differences.items()}}

    def table(self, headline: tuple[str, ...] = HEADLINE) -> str:
        first = self.summaries[0]
        keys = [k for k in first.metrics if k.startswith(headline) and "samples" not in k
                and all(k in s.metrics for s in self.summaries)]
        width = max(len(label) for label in self.labels)
        out = [f"{first.scenario}: {len(first.seeds)} runs per variant, seeds "
               f"{first.seeds[0]}..{first.seeds[-1]}, {self.key} = {', '.join(self.labels)} "
               f"(differences are against {self.labels[0]}, paired by seed)"]
        for k in keys:
            out.append(f"\n{k}")
            out.append(f"  {'variant':<{width}}  {'mean':>11}  {'95 % interval':<24}  "
                       f"{'difference':>11}  95 % interval")
            for label, summ in zip(self.labels, self.summaries, strict=True):
                m = summ.metrics[k]
                lo, hi = m["ci95"]
                row = f"  {label:<{width}}  {m['mean']:>11.4g}  {f'[{lo:.4g}, {hi:.4g}]':<24}"
                if label in self.differences:
                    d = self.differences[label][k]
                    dlo, dhi = d["ci95"]
                    row += f"  {d['mean']:>+11.4g}  [{dlo:+.4g}, {dhi:+.4g}]"
                out.append(row)
        return "\n".join(out)


def compare(key: str, labels: list[str], summaries: list[BatchSummary]) -> VariantReport:
    """Every variant against the first, metric by metric, paired by seed."""
    first = summaries[0]
    differences: dict[str, dict[str, dict[str, Any]]] = {}
    for label, summ in zip(labels[1:], summaries[1:], strict=True):
        if summ.seeds != first.seeds:
            raise ValueError(f"variant {label}: expected the seeds {first.seeds}, found "
                             f"{summ.seeds}")
        rows = {}
        for metric, base in first.metrics.items():
            if metric not in summ.metrics:
                continue
            diff = [b - a for a, b in zip(base["values"], summ.metrics[metric]["values"],
                                          strict=True)]
            mean, ci = mean_ci95(diff)
            rows[metric] = {"mean": mean, "ci95": list(ci), "values": diff}
        differences[label] = rows
    return VariantReport(key, labels, summaries, differences)
