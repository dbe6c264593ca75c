"""Rehearsal: a forked node steps a throwaway copy of itself through its first ticks, then joins.

Why: a node's first steps allocate what its later ones reuse, and touch for the first
time code and data of its own. Measured on the 32-UAV ring: a companion takes about 300
page faults in its first two steps and 2 a tick later, and at tick 1 the 32 companions
cost 190 ms of CPU against 65 at later ticks (the tick: 150 ms against 70). In realtime
the first ticks were late in almost every run. Real-time loops warm up before they start;
so do the nodes.

How: the fork server asks for it once per run (`record`, in a forked helper whose memory
goes with it): the run's own scenario, in process (`ground.run.inprocess`), for `TICKS`
ticks, keeping every node's step arguments. Before a forked node runs its main, it builds
a participant of its own kind and sysid, steps it through its recorded steps with logging
off, and drops it and its outputs (`rehearse`). The real participant is built afterwards,
from scratch, with its own random streams: the run's outputs are those of a run without
rehearsal (the digest and parity tests hold them).
"""

from __future__ import annotations

import logging
import pickle
from collections.abc import Callable

from comms.keys import Keys
from comms.lockstep import Participant, Phase
from comms.scenario import Scenario

TICKS = 3  # the page faults settle within two steps (measured); one more for the phases


def record(scn: Scenario, ticks: int = TICKS) -> tuple[str, dict[str, bytes]]:
    """Run ``scn`` in process for its first ``ticks`` ticks: the run's key prefix, and per
    node its steps pickled as ``[(tick, phase, t_s, inputs), ...]`` (plain values, so that
    unpickling them imports nothing)."""
    from ground.run.inprocess import PREFIX  # the helper's imports, not the fork server's
    from ground.run.replay import record_inputs

    recorded = record_inputs(scn, None, ticks)
    return PREFIX, {name: pickle.dumps([(s.tick, int(s.phase), s.t_s, s.inputs) for s in steps],
                                       protocol=pickle.HIGHEST_PROTOCOL)
                    for name, steps in recorded.items()}


def rehearse(build: Callable[[Keys], Participant], prefix: str, recorded: bytes) -> int:
    """Step a participant made by ``build`` (its `ground.run.node_specs.NodeSpec`'s, keys under
    ``prefix`` as recorded) through ``recorded`` and drop it; the steps taken."""
    steps = pickle.loads(recorded)  # noqa: S301 - our own helper's, for this very run
    node = build(Keys(prefix))
    previous = logging.root.manager.disable
    logging.disable(logging.CRITICAL)  # its messages would read as the real node's
    try:
        for tick, phase, t_s, inputs in steps:
            node.step(tick, Phase(phase), t_s, inputs)
    finally:
        logging.disable(previous)
    return len(steps)
