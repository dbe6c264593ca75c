"""Cooperative tracking in the loop (formation5): real processes over Zenoh, seeded.

The followers' companions build their error from the neighbours' estimates and command
velocity setpoints over MAVLink; the ground computes the live graph from the link table.
The bound on the formation error is 3 m (3 GPS sigma) on average over a settled window:
each follower's error carries its own and its neighbour's estimation errors (0.3-1 m
each, see metrics.estimation) plus the lag behind a turning leader.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from comms.scenario import load_scenario, parse_scenario, read_raw, resolve_path
from controllers.formation import designed_graph, loop_margins
from ground.record.recorder import WALL_CLOCK_FIELDS
from ground.start import launch, run_inprocess
from ground.studies.batch import numeric_leaves
from tests.integration.test_recording import read_by_tick

pytestmark = pytest.mark.integration

WALL_CLOCK = (*WALL_CLOCK_FIELDS, "mode")  # and the runner


def comparable(metrics: dict) -> dict:
    return numeric_leaves({k: v for k, v in metrics.items() if k not in WALL_CLOCK})


@pytest.fixture(scope="module")
def formation(tmp_path_factory):
    base = tmp_path_factory.mktemp("formation")
    scn = load_scenario("formation5")
    return base, launch(scn, base / "live", show_progress=False), \
        run_inprocess(scn, base / "inprocess")


def test_formation5_converges_loses_its_margin_with_the_blocked_antenna_and_recovers(formation):
    base, live, _ = formation
    assert live.exit_code == 0, live.metrics.get("expectations")
    assert all(o["passed"] for o in live.metrics["expectations"])
    events = [json.loads(line) for line in (base / "live" / "events.jsonl").read_text()
              .splitlines()]
    margin = [e for e in events if e["kind"].startswith("graph_margin")]
    assert [e["kind"] for e in margin] == ["graph_margin_lost", "graph_margin_restored"]
    assert margin[0]["edges_down"] == ["1->2"] and 30.0 < margin[0]["t_s"] < 31.0
    coop = live.metrics["cooperative"]
    assert coop["no_spanning_tree_s"] == pytest.approx(10.0, abs=0.5)
    for sysid, f in coop["followers"].items():
        assert f["max_error_m"] > 10.0, sysid  # they start 11-21 m out of place
        assert f["final_error_m"] < 6.0, sysid


def test_the_in_process_runner_gives_the_same_metrics_and_files(formation):
    base, live, inproc = formation
    assert comparable(live.metrics) == comparable(inproc)
    for name in ("truth.csv", "formation.csv", "events.jsonl", "estimates.csv"):
        assert (base / "live" / name).read_bytes() == (base / "inprocess" / name).read_bytes()


def test_a_phase_beyond_the_sampled_loops_margin_breaks_the_formation():
    """+-60 deg is guaranteed for the continuous loop (lambda_R = 1); the sampled loop as the
    companions run it reaches the unit circle at 67.1 deg (`loop_margins`). At 0.9 of
    that the formation holds (the followers start 11-21 m out of place), at 1.1 it does not
    (same seed, 20 s; the acceleration limit and the clipped position error slow it)."""
    raw = read_raw(resolve_path("formation5"))
    raw["run"]["duration_s"] = 20.0
    del raw["script"], raw["expect"]  # no block: only the phase differs
    scn = parse_scenario(raw)
    margin = loop_margins(scn.cooperative, designed_graph(scn.cooperative),
                          scn.run.dt_s).phase_margin_deg
    assert 66.0 < margin < 68.0
    final = {}
    for share in (0.9, 1.1):  # (at 0 the module's formation5 run converges)
        raw["cooperative"]["perturbation"] = {"phase_deg": share * margin}
        followers = run_inprocess(parse_scenario(raw))["cooperative"]["followers"]
        final[share] = [f["final_error_m"] for f in followers.values()]
    assert max(final[0.9]) < 6.0, final
    assert max(final[1.1]) > 20.0, final  # measured 32 m (the others 4-14 m, growing)


def test_the_recording_draws_the_live_graph_and_plots_what_formation_csv_holds(formation):
    base, live, _ = formation
    table = read_by_tick(base / "live" / "run.rrd")
    order = np.argsort(table.column("tick").to_pylist())
    rows = list(csv.DictReader((base / "live" / "formation.csv").open()))
    assert len(order) == len(rows) == live.metrics["ticks"]
    lam = [table.column("/plots/formation/lambda_r:Scalars:scalars")[int(i)].as_py()
           for i in order]
    err = [table.column("/plots/formation/error_m:Scalars:scalars")[int(i)].as_py()
           for i in order]
    arrows = [table.column("/world/formation:Arrows3D:vectors")[int(i)].as_py() for i in order]
    # 8 directed links: the link plots split by receiver (UAV 2 hears 1 and 4)
    rssi_2 = table.column("/plots/links/rssi_dbm/uav_2:Scalars:scalars")[int(order[-1])].as_py()
    assert len(rssi_2) == 3 and rssi_2[-1] == -90.0
    for row, lam_k, err_k, arrows_k in zip(rows, lam, err, arrows, strict=True):
        if math.isnan(float(row["lambda_r"])):
            assert lam_k is None  # before the first whole window
        else:
            assert lam_k == [pytest.approx(float(row["lambda_r"]), abs=1e-12)]
        assert err_k == [pytest.approx(float(row[f"error_m_{f}"]), abs=1e-9)
                         for f in (2, 3, 4, 5)]
        assert len(arrows_k) == int(row["live_edges"])
