"""``swarmlink batch``: one scenario over N seeds in-process, with 95 % intervals.

Seeds are ``seed, seed + 1, ...``. Every numeric leaf of each run's metrics
(except wall-clock fields) is summarised by its mean and a Student-t 95 %
confidence interval of the mean; ``batch.json`` follows docs/interfaces.md.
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

    def table(self, headline: tuple[str, ...] = ("links.", "estimation.", "intention.",
                                                   "learning.", "airspace.", "vehicles.")
              ) -> str:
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
