"""Onboard estimation in the loop: acda_pair in lockstep, real processes, GPS and fusion."""

from __future__ import annotations

import csv
import math

import pytest

from comms.scenario import load_scenario
from ground.start import launch, run_inprocess

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("estimator", ["gps", "fusion"])
def test_acda_pair_estimates_are_recorded_and_match_the_replay(tmp_path, estimator):
    scn = load_scenario("acda_pair", ("run.duration_s=30", f"onboard.estimator={estimator}"))
    res = launch(scn, tmp_path, show_progress=False)
    est, intent = res.metrics["estimation"], res.metrics["intention"]
    assert sorted(est) == ["1/1", "1/2", "2/1", "2/2"]
    for pair in ("1/2", "2/1"):
        m = est[pair]
        assert m["estimator"] == estimator
        # the neighbour's state refers to the tick its relayed fix was taken: 299 of 300
        assert m["samples"] == 299
        # the plates face each other, but the link budget is tight (0 dBm) and the learning
        # dither costs a few frames: most relayed fixes arrive
        assert m["gps_samples"] >= 270
        assert m["mean_position_error_m"] < 0.8 * m["raw_gps_mean_error_m"]
        assert set(intent[pair]) >= {"speed_mean_mps", "speed_var", "curvature_mean_per_m",
                                     "curvature_var", "mean_hold_s"}
    for own in ("1/1", "2/2"):
        assert est[own]["estimator"] == "own"
        assert est[own]["mean_position_error_m"] < 0.5 * est[own]["raw_gps_mean_error_m"]
    # offline replay of the recorded estimates against truth gives the same metrics
    rows = list(csv.DictReader((tmp_path / "estimates.csv").open()))
    for pair, m in est.items():
        i, j = pair.split("/")
        mine = [r for r in rows if r["observer"] == i and r["target"] == j]
        assert len(mine) == m["samples"]
        replay = [math.hypot(float(r["x_m"]) - float(r["true_x_m"]),
                             float(r["y_m"]) - float(r["true_y_m"])) for r in mine]
        assert sum(replay) / len(replay) == pytest.approx(m["mean_position_error_m"], rel=1e-9)
    # and the in-process runner (swarmlink batch) reproduces the run exactly
    ip = run_inprocess(scn)
    assert ip["estimation"] == res.metrics["estimation"]
    assert ip["intention"] == res.metrics["intention"]
