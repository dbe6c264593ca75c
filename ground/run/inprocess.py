"""The in-process runner: the same participants, in the same order, without Zenoh.

It drives exactly the objects the node processes run (`ground.run.node_specs`), passes
their stamped payloads through a dictionary with the inputs each node's
`comms.lockstep.InputPlan` names (the rule a `NodeShell` follows over the bus),
and feeds the same `Recorder`. For the same scenario and seed it therefore
reproduces a multi-process lockstep run. A script's kill or freeze removes the
node, as the launcher's supervisor would report it.
"""

from __future__ import annotations

import time
from pathlib import Path

from comms.keys import Keys
from comms.lockstep import InputPlan, Phase
from comms.scenario import Scenario
from ground.record.outputs import write_text_atomic
from ground.run.node_specs import node_specs
from ground.run.runner import Runner, RunResult, resolved_scenario

PREFIX = "swarmlink/inprocess"


class InProcessRun(Runner):
    """A lockstep run in this process (`ground.run.runner.Runner`)."""

    mode = "inprocess"

    def __init__(self, scn: Scenario, out_dir: Path | None = None) -> None:
        super().__init__(scn, out_dir, Keys(PREFIX))
        self.nodes = sorted((s.build(self.keys) for s in node_specs(scn)), key=lambda p: p.name)
        self.plans = {n.name: InputPlan(n.inputs) for n in self.nodes}
        self.store: dict[tuple[str, int, int], bytes] = {}
        self.loose: dict[str, list[bytes]] = {}  # unstamped frames, as a ground station sends
        self.t0 = time.monotonic()

    def send(self, key: str, frames: bytes) -> None:
        """Unstamped frames for ``key``, delivered at the next step of its subscriber."""
        self.loose.setdefault(key, []).append(frames)

    def _act(self, k: int) -> None:
        """The script's actions for tick k: frames in, and nodes that die or freeze."""
        step = self.script.get(k)
        if step is None:
            return
        for key, frames in step.frames:
            self.send(key, frames)
        reasons = {**{n: "process ended" for n in step.kill},
                   **{n: f"no ack within {self.scn.run.ack_timeout_s:g} s" for n in step.freeze}}
        for name, reason in sorted(reasons.items()):
            if name in self.lost or name not in self.plans:
                continue
            self.nodes = [n for n in self.nodes if n.name != name]
            self.lose(name, k, reason)

    def _inputs(self, node, k: int, phase: Phase) -> dict[str, bytes]:
        inputs = {}
        for key, stamp in sorted(self.plans[node.name].wanted(k, phase, self.lost).items()):
            stamped = b"" if stamp is None else self.store.pop((key, stamp[0], int(stamp[1])), b"")
            inputs[key] = stamped + b"".join(self.loose.pop(key, []))
        return inputs

    def step(self) -> bool:
        if self.over:
            return False
        k = self.tick
        t_s = k * self.scn.run.dt_s
        self._act(k)
        for phase in Phase:
            for node in self.nodes:
                if phase not in node.phases:
                    continue
                outputs = node.step(k, phase, t_s, self._inputs(node, k, phase))
                for key in node.outputs.get(phase, ()):
                    payload = outputs.get(key, b"")
                    self.store[(key, k, int(phase))] = payload
                    self._emit(key, k, payload)
                between = getattr(node, "between_ticks", None)
                if between is not None:  # as the shell does once the outputs are out
                    between()
        # payloads nobody consumed (e.g. fc/tx without a companion) are not kept
        for key in [key for key in self.store if key[1] < k]:
            del self.store[key]
        self.recorder.close_tick(k)
        self.tick += 1
        return True

    def _teardown(self) -> RunResult:
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            write_text_atomic(self.out_dir / "scenario.toml", resolved_scenario(self.scn))
        return self._conclude(wall_s=time.monotonic() - self.t0)
