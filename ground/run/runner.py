"""One interface for both ways of running a scenario: in one process, or one process per node.

    with ground.start.open_run(scn, out_dir, mode="multiprocess") as run:   # or "inprocess"
        run.listen(callback)             # callback(key, tick, payload) for every output
        while run.step():                # one tick, script actions first
            run.send(key, frames)        # unstamped frames, as a ground station sends them
        result = run.finish()            # metrics, expectations, output folder, exit code

`Runner` holds what the two share: the scenario's script (by tick), how a lost
or crashed node is recorded, and how a run ends (metrics, expectations, the
output folder, one rule for the exit code). `ground.run.inprocess.InProcessRun` and
`ground.live.launcher.LiveRun` implement the rest: how a tick is driven and how
frames reach the nodes. The CLI, batch, ``swarmlink test`` and the pytest
fixture use only this interface.
"""

from __future__ import annotations

import abc
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from comms.keys import Keys
from comms.scenario import Scenario, dump_scenario
from ground.record.expect import Outcome
from ground.record.recorder import Recorder
from ground.run.script import Step, schedule

log = logging.getLogger(__name__)

Listener = Callable[[str, int, bytes], None]


@dataclass
class RunResult:
    out_dir: Path | None
    metrics: dict[str, Any]
    exit_code: int  # 0 success; 1 interrupted, a node crashed, every vehicle lost, or an
    #                 expectation failed
    lost: list[str] = field(default_factory=list)
    outcomes: list[Outcome] = field(default_factory=list)
    stats: Any = None  # the clock master's statistics (multi-process runs)

    @property
    def passed(self) -> bool:
        return self.exit_code == 0


def resolved_scenario(scn: Scenario) -> str:
    """The resolved scenario as ``scenario.toml`` holds it: the TOML, then (as comments,
    so the file stays loadable) each vehicle's onboard apps with where each came from and
    the version of its package (`controllers.app_loading`)."""
    from controllers.app_loading import resolved_lines

    lines = resolved_lines(scn) if scn.onboard.companions else []
    tail = "\n# onboard apps (resolved):\n" + "\n".join(lines) + "\n" if lines else ""
    return dump_scenario(scn) + tail


class Runner(abc.ABC):
    """The shared part of a run; subclasses implement `step`, `send` and `_teardown`."""

    mode = ""  # metrics.json's "mode" of this runner, set by each subclass

    def __init__(self, scn: Scenario, out_dir: Path | None, keys: Keys,
                 stop: threading.Event | None = None) -> None:
        self.scn, self.out_dir, self.keys = scn, out_dir, keys
        self.stop = stop or threading.Event()
        self.recorder = Recorder(scn, out_dir)
        self.script: dict[int, Step] = schedule(scn, keys)
        self.tick = 0  # ticks run so far
        self.lost: list[str] = []
        self.crashed: list[str] = []  # nodes (or a recorder thread) that died of an error
        self.result: RunResult | None = None
        self._listeners: list[Listener] = []

    # ------------------------------------------------------------------ the interface
    def __enter__(self) -> Runner:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.result is None:
            self.finish()

    def start(self) -> None:
        """Bring the nodes up (nothing to do in one process)."""
        return None

    @abc.abstractmethod
    def step(self) -> bool:
        """Run one tick; False once the run is over (all ticks done, or stopped)."""

    @abc.abstractmethod
    def send(self, key: str, frames: bytes) -> None:
        """Unstamped MAVLink frames onto ``key``, as a ground station sends them."""

    def listen(self, callback: Listener) -> None:
        """Also call ``callback(key, tick, payload)`` for every stamped output (`sync` waits
        until it has seen every tick run so far)."""
        self._listeners.append(callback)

    def sync(self) -> None:
        """Until the recorder and the listeners have seen every tick run so far (at once in
        one process, where they run within `step`)."""
        return None

    def run_all(self, ticks: int | None = None) -> RunResult:
        """Step to the end (or ``ticks`` ticks), then `finish`."""
        end = self.scn.run.ticks if ticks is None else min(ticks, self.scn.run.ticks)
        while self.tick < end and self.step():
            pass
        return self.finish()

    def finish(self) -> RunResult:
        """Stop the nodes, judge the run, write the output folder; safe to call twice."""
        if self.result is None:
            self.result = self._teardown()
        return self.result

    # ------------------------------------------------------------------ shared parts
    @abc.abstractmethod
    def _teardown(self) -> RunResult:
        """Stop the nodes, then return ``self._conclude(...)``."""

    @property
    def over(self) -> bool:
        return self.tick >= self.scn.run.ticks or self.stop.is_set()

    def lose(self, name: str, tick: int, reason: str) -> None:
        """A node is gone (its process ended, or it went silent): record it, once."""
        if name in self.lost:
            return
        self.lost.append(name)
        t_s = tick * self.scn.run.dt_s
        if name.startswith("vehicle-"):
            self.recorder.vehicle_lost(int(name.split("-")[1]), t_s, reason)
        else:
            self.recorder.node_lost(name, t_s, reason)

    def crash(self, name: str, line: str, tick: int | None = None) -> None:
        """A node or thread died of an error: the run fails (``node_crashed``)."""
        if name in self.crashed:
            return
        self.crashed.append(name)
        t_s = (self.tick if tick is None else tick) * self.scn.run.dt_s
        self.recorder.event(t_s, "node_crashed", node=name, error=line)

    def _emit(self, key: str, tick: int, payload: bytes) -> None:
        """An output to the recorder and the listeners. A listener that raises is dropped
        and fails the run (``node_crashed``, node ``listener``), which stops; the recorder
        goes on, so the outputs keep every tick up to the stop."""
        self.recorder.add(key, tick, payload)
        for listener in list(self._listeners):
            try:
                listener(key, tick, payload)
            except Exception as exc:
                log.exception("a listener failed at tick %d", tick)
                self._listeners.remove(listener)
                self.crash("listener", f"{type(exc).__name__}: {exc}", tick)
                self.stop.set()

    def _conclude(self, *, wall_s: float, extra: dict[str, Any] | None = None,
                  stats: Any = None) -> RunResult:
        """Metrics, expectations and the output folder; the one exit-code rule."""
        interrupted = self.stop.is_set() and self.tick < self.scn.run.ticks
        metrics = self.recorder.metrics(mode=self.mode, wall_s=wall_s, interrupted=interrupted)
        metrics.update(extra or {})
        if self.crashed:
            metrics["crashed"] = sorted(self.crashed)
        outcomes = self.recorder.evaluate(metrics)
        if self.out_dir is not None:
            self.recorder.write(metrics)
        every_vehicle_lost = all(f"vehicle-{s}" in self.lost for s in self.scn.sysids)
        failed = (interrupted or bool(self.crashed) or every_vehicle_lost
                  or not all(o.passed for o in outcomes))
        return RunResult(self.out_dir, metrics, 1 if failed else 0, list(self.lost), outcomes,
                         stats)
