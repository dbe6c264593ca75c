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

PREFIX = "swarmlink/inprocess"


class InProcessRun:
    """A lockstep run you can step; `run_inprocess` runs it to the end."""

    def __init__(self, scn: Scenario, out_dir: Path | None = None) -> None:
        self.scn = scn
        self.keys = Keys(PREFIX)
        self.nodes = sorted((s.build(self.keys) for s in node_specs(scn)), key=lambda p: p.name)
        self.recorder = Recorder(scn, out_dir)
        self.store: dict[tuple[str, int, int], bytes] = {}
        self.tick = 0
        self.out_dir = out_dir

    def step(self) -> None:
        k = self.tick
        t_s = k * self.scn.run.dt_s
        for phase in Phase:
            for node in self.nodes:
                if phase not in node.phases:
                    continue
                inputs = {}
                for key, (_producer, producer_phase) in sorted(node.inputs.items()):
                    stamp = expected_stamp(k, phase, producer_phase)
                    inputs[key] = b"" if stamp is None else \
                        self.store.pop((key, stamp[0], int(stamp[1])), b"")
                outputs = node.step(k, phase, t_s, inputs)
                for key in node.outputs.get(phase, ()):
                    payload = outputs.get(key, b"")
                    self.store[(key, k, int(phase))] = payload
                    self.recorder.add(key, k, payload)
        # payloads nobody consumed (e.g. fc/tx without a companion) are not kept
        for key in [key for key in self.store if key[1] < k]:
            del self.store[key]
        self.recorder.close_tick(k)
        self.tick += 1

    def run(self, ticks: int | None = None) -> dict[str, Any]:
        t0 = time.monotonic()
        for _ in range(self.scn.run.ticks if ticks is None else ticks):
            self.step()
        metrics = self.recorder.metrics(mode="inprocess", wall_s=time.monotonic() - t0)
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            write_text_atomic(self.out_dir / "scenario.toml", dump_scenario(self.scn))
            self.recorder.write(metrics)
        return metrics


def run_inprocess(scn: Scenario, out_dir: Path | None = None) -> dict[str, Any]:
    return InProcessRun(scn, out_dir).run()
