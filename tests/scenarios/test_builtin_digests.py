"""No behaviour change: every built-in gives the outputs whose digests were stored.

The digests in ``tests/data/builtin_digests.json`` were made by this module's
``digests()`` on the code before a refactor; a change that is meant to alter
results regenerates them (``python -m tests.scenarios.test_builtin_digests``)
and says so in its commit message.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import pytest

from comms.scenario import builtin_names, load_scenario
from ground.record.recorder import WALL_CLOCK_FIELDS
from ground.run.inprocess import InProcessRun

STORED = Path(__file__).resolve().parents[1] / "data" / "builtin_digests.json"
FILES = ("truth.csv", "plates.csv", "estimates.csv")
WALL_CLOCK = WALL_CLOCK_FIELDS


def digests(name: str, ticks: int) -> dict[str, str]:
    """sha256 of the output files and of the metrics (less wall-clock fields) after ``ticks``."""
    with tempfile.TemporaryDirectory() as d:
        metrics = InProcessRun(load_scenario(name), Path(d)).run_all(ticks).metrics
        out = {f: hashlib.sha256((Path(d) / f).read_bytes()).hexdigest() for f in FILES}
    for key in WALL_CLOCK:
        metrics.pop(key, None)
    out["metrics"] = hashlib.sha256(json.dumps(metrics, sort_keys=True).encode()).hexdigest()
    return out


STORE = json.loads(STORED.read_text())


def test_every_builtin_has_a_stored_digest():
    assert sorted(STORE["digests"]) == builtin_names()


@pytest.mark.parametrize("name", sorted(STORE["digests"]))
def test_builtin_outputs_are_byte_identical_to_the_stored_digests(name):
    assert digests(name, STORE["ticks"]) == STORE["digests"][name]


if __name__ == "__main__":  # regenerate (only for a change that is meant to alter results)
    ticks = STORE["ticks"]
    STORED.write_text(json.dumps({"ticks": ticks, "digests": {
        n: digests(n, ticks) for n in builtin_names()}}, indent=1, sort_keys=True) + "\n")
    sys.exit(0)
