"""The Rerun recording of a run, read back with Rerun's own tools (rrd verify, dataframe API)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from comms.scenario import load_scenario
from ground.live.launcher import RECORDER_DRAIN_S, LiveRun
from ground.start import launch

pytestmark = pytest.mark.integration

RERUN = Path(sys.executable).with_name("rerun")
ENV = {**os.environ, "RERUN_ANALYTICS": "0"}


def verify(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True,
                          text=True, env=ENV, timeout=60, stdin=subprocess.DEVNULL)


def read_by_tick(path: Path):
    import rerun as rr

    with rr.server.Server(host="127.0.0.1", datasets={"run": [str(path)]}) as server:
        client = server.client()  # keep it alive while the query runs
        dataset = client.get_dataset("run")
        return dataset.reader(index="tick").to_arrow_table()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec")
    scn = load_scenario("acda_pair", ("run.duration_s=20",))
    res = launch(scn, out, show_progress=False)
    return res, out


def test_the_recording_verifies(recorded):
    _, out = recorded
    proc = verify(out / "run.rrd")
    assert proc.returncode == 0, proc.stderr


def test_entity_paths_and_one_sample_per_vehicle_per_tick(recorded):
    res, out = recorded
    table = read_by_tick(out / "run.rrd")
    cols = set(table.column_names)
    for path in ("/world/uav/1:Points3D:positions", "/world/uav/2:Points3D:positions",
                 "/world/uav/1/antenna:Arrows3D:vectors", "/world/links:LineStrips3D:strips",
                 "/plots/links/rssi_dbm:Scalars:scalars", "/events:TextLog:text",
                 "/plots/links/pointing_error_deg:Scalars:scalars",
                 "/plots/links/delivered_ratio:Scalars:scalars",
                 "/plots/nodes/vehicle-1/step_ms:Scalars:scalars",
                 "/plots/nodes/comms/step_ms:Scalars:scalars"):
        assert path in cols, path
    ticks = res.metrics["ticks"]
    assert table.num_rows == ticks
    for sysid in (1, 2):
        col = table.column(f"/world/uav/{sysid}:Points3D:positions")
        assert col.null_count == 0 and len(col) == ticks


def test_a_links_rssi_series_is_what_metrics_summarises(recorded):
    res, out = recorded
    table = read_by_tick(out / "run.rrd")
    order = table.column("tick").to_pylist()
    rssi = np.array([table.column("/plots/links/rssi_dbm:Scalars:scalars")[i].as_py()
                     for i in np.argsort(order)])
    # series order is the sorted link list: 1->2, 2->1
    for k, link in enumerate(("1->2", "2->1")):
        series = rssi[:, k]
        assert np.nanmean(series) == pytest.approx(res.metrics["links"][link]["mean_rssi_dbm"],
                                                   abs=1e-9)


def test_the_recording_is_complete_after_sigint(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "ground.cli.main", "run", "acda_pair", "--duration-s", "3000",
           "--out", str(out), "--mode", "realtime"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            stdin=subprocess.DEVNULL, env=ENV)
    ticking = threading.Event()

    def watch():
        for line in proc.stderr:
            if "RTF" in line:
                ticking.set()

    threading.Thread(target=watch, daemon=True).start()
    assert ticking.wait(60)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=10) == 1
    assert json.loads((out / "metrics.json").read_text())["interrupted"] is True
    check = verify(out / "run.rrd")
    assert check.returncode == 0, check.stderr


def test_a_run_stopped_while_starting_does_not_wait_for_a_recorder_that_missed_the_stop(
        tmp_path):
    """A signal during start-up: the stop message goes out before the Rerun recorder has
    joined, so it never hears it. The launcher gives it no drain time (it used to wait
    RECORDER_DRAIN_S, 120 s, for it) and the folder is still written."""
    stop = threading.Event()
    stop.set()  # the signal came before any node joined
    scn = load_scenario("acda_pair", ("run.duration_s=5",))
    with LiveRun(scn, tmp_path, show_progress=False, stop=stop) as run:
        result = run.run_all()
    assert run.recorder_patience_s == 0.0 < RECORDER_DRAIN_S
    assert result.metrics["interrupted"] is True and result.metrics["ticks"] == 0
    assert (tmp_path / "metrics.json").exists()


def test_no_recording_when_switched_off(tmp_path):
    launch(load_scenario("swarm_small", ("run.duration_s=1", "run.record=false")), tmp_path,
           show_progress=False)
    assert not (tmp_path / "run.rrd").exists()
    assert shutil.which(str(RERUN))  # the viewer script ships in the wheel


def test_onboard_estimates_are_recorded_at_the_tick_they_refer_to(recorded):
    import csv

    _, out = recorded
    table = read_by_tick(out / "run.rrd")
    col = "/world/uav/1/estimate/2:Points3D:positions"
    assert col in table.column_names
    assert "/world/uav/1/estimate/2/ellipse:LineStrips3D:strips" in table.column_names
    by_tick = dict(zip(table.column("tick").to_pylist(), table.column(col).to_pylist(),
                       strict=True))
    rows = [r for r in csv.DictReader((out / "estimates.csv").open())
            if r["observer"] == "1" and r["target"] == "2"]
    assert len(rows) > 100
    for r in rows:  # every one, to the last (they used to stop seconds before the end)
        (x, y, _z), = by_tick[int(r["tick"])]
        assert (x, y) == pytest.approx((float(r["x_m"]), float(r["y_m"])), abs=1e-3)


def test_every_tick_has_its_link_strip_drawn_at_that_ticks_positions(recorded):
    """Truth and link tables arrive in no fixed order: a tick's strip waits for that tick's
    positions (measured before: the strip was missing on 35 % of acda_pair's ticks, and
    drawn only on ticks that happened to deliver a frame)."""
    res, out = recorded
    table = read_by_tick(out / "run.rrd")
    strips = table.column("/world/links:LineStrips3D:strips").to_pylist()
    p1 = table.column("/world/uav/1:Points3D:positions").to_pylist()
    p2 = table.column("/world/uav/2:Points3D:positions").to_pylist()
    assert len(strips) == res.metrics["ticks"]
    for row, a, b in zip(strips, p1, p2, strict=True):
        assert row is not None and len(row) == 1  # one pair, active on every tick
        ends = np.array(row[0])
        np.testing.assert_allclose(ends, [a[0], b[0]], rtol=0, atol=1e-3)
