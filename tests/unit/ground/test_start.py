"""In-process runs: determinism, the recorder's metrics, and batch statistics."""

from __future__ import annotations

import math

import pytest

from comms.scenario import load_scenario
from ground.run.inprocess import InProcessRun
from ground.start import run_inprocess
from ground.studies.batch import mean_ci95, numeric_leaves, run_batch
from tests.conftest import make_scenario


def test_same_seed_same_truth_and_metrics_other_seed_differs(tmp_path):
    scn = load_scenario("swarm_small", ("run.duration_s=5",))
    a = run_inprocess(scn, tmp_path / "a")
    b = run_inprocess(scn, tmp_path / "b")
    other = load_scenario("swarm_small", ("run.duration_s=5",), seed=2)
    run_inprocess(other, tmp_path / "c")
    for name in ("truth.csv", "events.jsonl"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    truth = "truth.csv"
    assert (tmp_path / "a" / truth).read_bytes() != (tmp_path / "c" / truth).read_bytes()
    assert numeric_leaves(a) == numeric_leaves(b)
    assert a["ticks"] == 50


def test_recorder_counts_telemetry_at_the_configured_rates():
    m = run_inprocess(make_scenario(run={"duration_s": 20.0},
                                    telemetry={"rates_hz": {"ATTITUDE": 5.0}}))
    msgs = m["telemetry"]["1"]["messages"]
    assert msgs["HEARTBEAT"]["rate_hz"] == pytest.approx(1.0)
    assert msgs["ATTITUDE"]["rate_hz"] == pytest.approx(5.0)
    assert msgs["GPS_RAW_INT"]["rate_hz"] == pytest.approx(10.0)
    assert msgs["GIMBAL_DEVICE_ATTITUDE_STATUS"]["count"] == 200  # one plate, 10 Hz
    assert "GIMBAL_DEVICE_ATTITUDE_STATUS" not in m["telemetry"]["2"]["messages"]
    assert m["telemetry"]["1"]["bad_frames"] == 0


def test_gps_denial_window_shows_up_as_events_and_fix_ratio(tmp_path):
    scn = make_scenario(gps={"denied": [{"start_s": 2.0, "end_s": 4.0, "sysids": [2]}]})
    run = InProcessRun(scn, tmp_path)
    m = run.run_all().metrics
    events = [e for e in run.recorder.events if e["kind"].startswith("gps")]
    assert events == [{"t_s": 2.0, "kind": "gps_denied", "sysid": 2},
                      {"t_s": 4.0, "kind": "gps_restored", "sysid": 2}]
    assert m["vehicles"]["2"]["gps_fix_ratio"] == pytest.approx(0.8)
    assert m["vehicles"]["1"]["gps_fix_ratio"] == 1.0


def test_distance_matches_speed_times_time_for_straight_flight():
    scn = make_scenario(vehicle=[{"sysid": 1, "mobility": {
        "model": "smooth_turn", "speed_min_mps": 12.0, "speed_max_mps": 12.0,
        "curvature_sigma_per_m": 0.0}}])
    m = run_inprocess(scn)
    # 100 ticks: 99 intervals of 0.1 s at 12 m/s
    assert m["vehicles"]["1"]["distance_m"] == pytest.approx(12.0 * 9.9)
    assert m["vehicles"]["1"]["mean_speed_mps"] == pytest.approx(12.0)


def test_mean_ci95_matches_the_t_interval():
    mean, (lo, hi) = mean_ci95([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5
    # s = 1.291, t(0.975, 3) = 3.182: half width 3.182 * 1.291 / 2 = 2.054
    assert hi - mean == pytest.approx(2.054, abs=1e-3) and mean - lo == pytest.approx(hi - mean)


def test_numeric_leaves_skip_wall_clock_and_flatten():
    leaves = numeric_leaves({"wall_s": 3.0, "links": {"2->1": {"x": 1, "ok": True}},
                             "name": "n", "nan": math.nan})
    assert leaves == {"links.2->1.x": 1.0, "links.2->1.ok": 1.0}


def test_batch_runs_seeds_and_writes_batch_json(tmp_path):
    scn = load_scenario("swarm_small", ("run.duration_s=3",))
    out = run_batch(scn, 3, out_dir=tmp_path)
    assert out.seeds == [1, 2, 3]
    d = out.metrics["vehicles.1.distance_m"]
    assert len(d["values"]) == 3 and len(set(d["values"])) == 3
    assert d["ci95"][0] <= d["mean"] <= d["ci95"][1]
    assert (tmp_path / "batch.json").exists()
    parallel = run_batch(scn, 3, jobs=2)
    assert parallel.metrics["vehicles.1.distance_m"]["values"] == d["values"]
