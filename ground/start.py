"""Where a run starts: `open_run` picks a runner, above both (`ground.run.runner.Runner` is
their interface; `ground.run.inprocess` and `ground.live.launcher` implement it). The CLI,
batch, ``swarmlink test`` and the pytest fixture start every run here; `launch` and
`run_inprocess` are its two shorthands for a whole run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from comms.scenario import Scenario
from ground.run.runner import Runner, RunResult

MODES = ("inprocess", "multiprocess")


def open_run(scn: Scenario, out_dir: Path | None, mode: str = "inprocess", **options) -> Runner:
    """A runner of ``scn``: ``inprocess`` (same participants, no processes) or
    ``multiprocess`` (one OS process per node over Zenoh; ``options`` as `LiveRun`'s)."""
    if mode == "inprocess":
        from ground.run.inprocess import InProcessRun

        if options:
            raise TypeError(f"the in-process runner takes no options, found {sorted(options)}")
        return InProcessRun(scn, out_dir)
    if mode == "multiprocess":
        from ground.live.launcher import LiveRun

        return LiveRun(scn, out_dir, **options)
    raise ValueError(f"mode: expected one of {', '.join(MODES)}, found {mode!r}")


def launch(scn: Scenario, out_dir: Path, **options) -> RunResult:
    """Run ``scn`` to the end as a multi-process co-simulation and write ``out_dir``
    (``options`` as `ground.live.launcher.LiveRun`'s: ``show_progress``, ``stop``,
    ``on_tick(tick, children)`` after each tick, ``viewer``, ``gcs``, ``gcs_per_vehicle``)."""
    with open_run(scn, out_dir, "multiprocess", **options) as run:
        return run.run_all()


def run_inprocess(scn: Scenario, out_dir: Path | None = None) -> dict[str, Any]:
    """Run ``scn`` to the end in this process; its metrics."""
    with open_run(scn, out_dir, "inprocess") as run:
        return run.run_all().metrics
