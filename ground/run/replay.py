"""A node's recorded inputs, replayed: how two implementations of one node are compared on
exactly the same traffic (the batched companion against its per-neighbour reference).

`record_inputs` runs a scenario in process (`ground.run.inprocess`) and keeps, for
the named nodes, every ``step``'s arguments (tick, phase, time, the input
payloads). `replay` feeds them to a freshly built node of the same kind, so its
state after each step can be compared with another's, or its cost measured on
the same inputs.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from comms.lockstep import Phase
from comms.scenario import Scenario
from ground.run.inprocess import InProcessRun


@dataclass(frozen=True)
class Step:
    tick: int
    phase: Phase
    t_s: float
    inputs: dict[str, bytes]


def record_inputs(scn: Scenario, names: Iterable[str] | None,
                  ticks: int | None = None) -> dict[str, list[Step]]:
    """Run ``scn`` in this process, to the end or for its first ``ticks``; the steps the
    named nodes (None: every node) were given."""
    run = InProcessRun(scn)
    wanted = {n.name for n in run.nodes} if names is None else set(names)
    recorded: dict[str, list[Step]] = {name: [] for name in wanted}
    for node in run.nodes:
        if node.name in wanted:
            node.step = _recording(node.step, recorded[node.name])
    missing = wanted - {n.name for n in run.nodes}
    if missing:
        raise ValueError(f"record_inputs: no node named {sorted(missing)} in {scn.run.name}")
    run.run_all(ticks)
    return recorded


def _recording(step: Callable, into: list[Step]) -> Callable:
    def wrapped(tick: int, phase: Phase, t_s: float, inputs: dict[str, bytes]):
        into.append(Step(tick, phase, t_s, dict(inputs)))
        return step(tick, phase, t_s, inputs)
    return wrapped


def replay(node, steps: Iterable[Step]) -> Iterator[dict[str, bytes]]:
    """Step ``node`` through the recorded steps; its outputs, one step at a time."""
    for s in steps:
        yield node.step(s.tick, s.phase, s.t_s, s.inputs)
