"""Sense-and-avoid in the loop: the multi-process airspace_rd run against the airspace engine."""

from __future__ import annotations

import json

import numpy as np
import pytest

from comms.scenario import load_scenario
from ground.start import launch, run_inprocess
from ground.studies.airspace.engine import AirspaceParams, simulate

pytestmark = pytest.mark.integration


@pytest.mark.slow  # 28 s of the default suite's 7 minutes; the engine's agreement with the
#                   theory and the scenario's digest stay in make test
def test_airspace_rd_multi_process_agrees_with_the_engine(tmp_path):
    scn = load_scenario("airspace_rd")
    res = launch(scn, tmp_path, show_progress=False)
    m = res.metrics
    assert res.exit_code == 0 and m["ticks"] == 600
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    kinds = {e["kind"] for e in events}
    assert {"avoidance_start", "avoidance_end"} <= kinds
    # every vehicle that started avoiding also ended or is still avoiding at the end
    assert all(0 < r < 1 for r in m["airspace"]["avoidance_ratio"].values())
    # the same dynamics in the vectorised engine: 8 UAVs, 100 m torus, 0.5 m per step,
    # heading redrawn every 10 steps, sense 10 m, collide 1 m; 4,000 runs of the same
    # 600 steps give the distribution of a single run's estimate (its 95 % prediction
    # interval); the multi-process estimate must fall inside it
    engine = simulate("stop", 8, AirspaceParams(
        box_m=100.0, speed_mps=0.5, sense_m=10.0, collide_m=1.0, travel_steps=10,
        steps=600 * 4000, steps_per_replica=600, burn_in=0, seed=3))
    lo, hi = np.percentile(engine.replica_means, [2.5, 97.5])
    assert lo <= m["airspace"]["collision_probability"] <= hi
    # and the in-process runner reproduces the run exactly
    ip = run_inprocess(scn)
    assert ip["airspace"] == m["airspace"]
