"""A pursuit in the loop (docs/models.md 9), in process: the companions learn the game
under the drags' pdfs and fly it over the directional link; the ground sees the capture."""

from __future__ import annotations

import csv
import json

from comms.scenario import load_scenario
from ground.start import run_inprocess


def test_the_pursuer_captures_a_slower_evader_with_the_learned_policies(tmp_path):
    metrics = run_inprocess(load_scenario("pursuit_pair"), tmp_path)
    game = metrics["game"]
    assert 10.0 < game["capture_time_s"] < 60.0
    assert game["miss_distance_m"] <= 5.0
    for who in ("1", "2"):
        learned = game["learned"][who]
        assert learned["converged"] and learned["relative_error"] <= 1e-4
        assert learned["points"] == 9  # 3 MPCM points for each of the two drags
    assert game["cost_pursuer"] == -game["cost_evader"] > 0
    assert all(o["passed"] for o in metrics["expectations"])
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").open()]
    assert [e["t_s"] for e in events if e["kind"] == "capture"] == [game["capture_time_s"]]
    # the drags' truth: within the pdf, switching (about 12 times a UAV in 60 s)
    with (tmp_path / "dynamics.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if int(r["tick"]) > 0]
    for sysid in ("1", "2"):
        drags = [float(r["drag_per_s"]) for r in rows if r["sysid"] == sysid]
        assert all(0.3 <= k <= 0.9 for k in drags) and len(set(drags)) >= 3


def test_an_evader_as_agile_as_the_pursuer_is_not_caught(tmp_path):
    """Both saturate (5 m/s^2 under the same drag pdf): the linear policies' capture needs
    the pursuer's advantage, which here only the weights give, and they do not suffice."""
    scn = load_scenario("pursuit_pair", ("vehicle.2.dynamics.accel_max_mps2=5.0",
                                         "run.duration_s=30"))
    game = run_inprocess(scn, tmp_path)["game"]
    assert game["capture_time_s"] is None and game["miss_distance_m"] > 20.0
