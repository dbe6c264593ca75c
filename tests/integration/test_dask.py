"""Sweeps on a Dask distributed cluster: a scheduler and two worker processes on loopback.

The same seeds give the same batch.json and airspace.json as the local runs, and a
worker killed mid-sweep costs only a retry of its runs in flight.
"""

from __future__ import annotations

import json
import os
import signal
import threading

import pytest

from comms.scenario import load_scenario
from ground.cli import main as cli
from ground.studies.batch import run_batch

pytestmark = pytest.mark.integration

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  silence_logs=40) as c:
        yield c


def test_a_batch_on_the_cluster_equals_the_local_batch(cluster, tmp_path, capsys):
    args = ["batch", "swarm_small", "--runs", "6", "--set", "run.duration_s=4"]
    assert cli.main([*args, "--out", str(tmp_path / "local"), "--quiet"]) == 0
    assert cli.main([*args, "--out", str(tmp_path / "dask"),
                     "--scheduler", cluster.scheduler_address]) == 0
    assert "6/6 runs done" in capsys.readouterr().err
    local = json.loads((tmp_path / "local" / "batch.json").read_text())
    remote = json.loads((tmp_path / "dask" / "batch.json").read_text())
    assert remote == local and local["runs"] == 6


def test_a_worker_lost_mid_sweep_costs_only_a_retry(cluster):
    scn = load_scenario("swarm_small", ("run.duration_s=4",))
    local = run_batch(scn, 6).to_json()
    with distributed.Client(cluster.scheduler_address) as client:
        pids = sorted(client.run(os.getpid).values())
    killed = threading.Event()

    def kill_one(done: int, _total: int) -> None:
        if done == 1 and not killed.is_set():  # the other worker is mid-run now
            os.kill(pids[0], signal.SIGKILL)
            killed.set()

    remote = run_batch(scn, 6, scheduler=cluster.scheduler_address, progress=kill_one).to_json()
    assert killed.is_set() and remote == local


def test_airspace_on_the_cluster_equals_the_local_run(cluster, tmp_path, capsys):
    args = ["airspace", "--protocol", "none,stop", "--vehicles", "2,4", "--steps", "4000"]
    assert cli.main([*args, "--out", str(tmp_path / "local")]) == 0
    assert cli.main([*args, "--out", str(tmp_path / "dask"),
                     "--scheduler", cluster.scheduler_address]) == 0
    assert "4/4 runs done" in capsys.readouterr().err
    local = json.loads((tmp_path / "local" / "airspace.json").read_text())
    remote = json.loads((tmp_path / "dask" / "airspace.json").read_text())
    assert remote == local


def test_a_bad_or_silent_scheduler_is_one_line_and_exit_2(tmp_path, capsys):
    assert cli.main(["batch", "swarm_small", "--runs", "2", "--scheduler", "localhost:8786",
                     "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tcp://HOST:PORT" in err[0]
