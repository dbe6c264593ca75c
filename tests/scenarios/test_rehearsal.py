"""The rehearsal: the first ticks recorded per node, stepped through by a throwaway node,
and nothing of it in the run's results."""

from __future__ import annotations

import pickle
import tempfile
from pathlib import Path

from comms.scenario import load_scenario
from ground.live.rehearsal import record, rehearse
from ground.run.inprocess import InProcessRun
from ground.run.node_specs import node_specs


def test_every_node_gets_its_first_ticks_and_steps_a_throwaway_through_them():
    scn = load_scenario("acda_pair")
    prefix, recorded = record(scn, ticks=3)
    specs = {s.name: s for s in node_specs(scn)}
    assert set(recorded) == set(specs)
    for name, blob in recorded.items():
        steps = pickle.loads(blob)
        assert [tick for tick, *_ in steps] == [0, 1, 2], name
        assert all(key.startswith(prefix + "/") for *_, inputs in steps for key in inputs)
        assert rehearse(specs[name].build, prefix, blob) == 3


def test_a_rehearsal_leaves_the_runs_results_as_they_were():
    """The same in-process run, before and after rehearsing every node in this process."""
    scn = load_scenario("acda_pair")

    def truth() -> bytes:
        with tempfile.TemporaryDirectory() as d:
            InProcessRun(scn, Path(d)).run_all(40)
            return (Path(d) / "truth.csv").read_bytes() + (Path(d) / "estimates.csv").read_bytes()

    before = truth()
    prefix, recorded = record(scn)
    for spec in node_specs(scn):
        assert rehearse(spec.build, prefix, recorded[spec.name]) == 3
    assert truth() == before
