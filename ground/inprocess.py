"""The in-process runner: the same participants, in the same order, without Zenoh.

It drives exactly the objects the node processes run (`ground.nodes`), passes
their stamped payloads through a dictionary with the same expected-input rule
(`comms.lockstep.expected_stamp`), and feeds the same `Recorder`. For the same
scenario and seed it therefore reproduces a multi-process lockstep run.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from comms.keys import Keys
from comms.lockstep import Phase, expected_stamp
from comms.scenario import Scenario, dump_scenario
from ground.nodes import node_specs
from ground.recorder import Recorder, write_text_atomic
from ground.script import schedule

PREFIX = "swarmlink/inprocess"


class InProcessRun:
    """A lockstep run you can step; `run_inprocess` runs it to the end."""

    def __init__(self, scn: Scenario, out_dir: Path | None = None) -> None:
        self.scn = scn
        self.keys = Keys(PREFIX)
        self.nodes = sorted((s.build(self.keys) for s in node_specs(scn)), key=lambda p: p.name)
        self.recorder = Recorder(scn, out_dir)
        self.store: dict[tuple[str, int, int], bytes] = {}
        self.loose: dict[str, list[bytes]] = {}  # unstamped frames, as a ground station sends
        self.tick = 0
        self.out_dir = out_dir
        self.script = schedule(scn, self.keys)
        self.lost: list[str] = []
        self.t0 = time.monotonic()
        self.outcomes: list = []
        self.listeners: list = []  # callback(key, tick, payload) for every output

    def inject(self, key: str, frames: bytes) -> None:
        """Unstamped frames for ``key``, delivered at the next step of its subscriber."""
        self.loose.setdefault(key, []).append(frames)

    def _act(self, k: int, t_s: float) -> None:
        """The script's actions for tick k: frames in, and nodes that die or freeze."""
        step = self.script.get(k)
        if step is None:
            return
        for key, frames in step.frames:
            self.inject(key, frames)
        reasons = {**{n: "process ended" for n in step.kill},
                   **{n: f"no ack within {self.scn.run.ack_timeout_s:g} s" for n in step.freeze}}
        for name, reason in sorted(reasons.items()):
            if name in self.lost or name not in {n.name for n in self.nodes}:
                continue
            self.lost.append(name)
            self.nodes = [n for n in self.nodes if n.name != name]
            if name.startswith("vehicle-"):
                self.recorder.vehicle_lost(int(name.split("-")[1]), t_s, reason)
            else:
                self.recorder.node_lost(name, t_s, reason)

    def step(self) -> None:
        k = self.tick
        t_s = k * self.scn.run.dt_s
        self._act(k, t_s)
        for phase in Phase:
            for node in self.nodes:
                if phase not in node.phases:
                    continue
                inputs = {}
                for key, (_producer, producer_phase) in sorted(node.inputs.items()):
                    stamp = None if producer_phase is None else \
                        expected_stamp(k, phase, producer_phase)
                    stamped = b"" if stamp is None else \
                        self.store.pop((key, stamp[0], int(stamp[1])), b"")
                    inputs[key] = stamped + b"".join(self.loose.pop(key, []))
                outputs = node.step(k, phase, t_s, inputs)
                for key in node.outputs.get(phase, ()):
                    payload = outputs.get(key, b"")
                    self.store[(key, k, int(phase))] = payload
                    self.recorder.add(key, k, payload)
                    for listener in self.listeners:
                        listener(key, k, payload)
        # payloads nobody consumed (e.g. fc/tx without a companion) are not kept
        for key in [key for key in self.store if key[1] < k]:
            del self.store[key]
        self.recorder.close_tick(k)
        self.tick += 1

    def finish(self) -> dict[str, Any]:
        """Metrics so far, with the expectations checked; writes the output folder if any."""
        metrics = self.recorder.metrics(mode="inprocess", wall_s=time.monotonic() - self.t0)
        self.outcomes = self.recorder.evaluate(metrics)
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            write_text_atomic(self.out_dir / "scenario.toml", dump_scenario(self.scn))
            self.recorder.write(metrics)
        return metrics

    @property
    def passed(self) -> bool:
        return all(o.passed for o in self.outcomes)

    def run(self, ticks: int | None = None) -> dict[str, Any]:
        self.t0 = time.monotonic()
        for _ in range(self.scn.run.ticks if ticks is None else ticks):
            self.step()
        return self.finish()


def run_inprocess(scn: Scenario, out_dir: Path | None = None) -> dict[str, Any]:
    return InProcessRun(scn, out_dir).run()
