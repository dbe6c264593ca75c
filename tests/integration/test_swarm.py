"""Real processes over Zenoh on loopback: determinism, telemetry rates, lost nodes, shutdown."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading

import psutil
import pytest

from comms.scenario import load_scenario
from ground.record.recorder import WALL_CLOCK_FIELDS
from ground.start import launch, run_inprocess
from ground.studies.batch import numeric_leaves

pytestmark = pytest.mark.integration

DETERMINISTIC_EXCLUDED = WALL_CLOCK_FIELDS


def comparable(metrics: dict) -> dict:
    return numeric_leaves({k: v for k, v in metrics.items() if k not in DETERMINISTIC_EXCLUDED})


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("swarm")
    scn = load_scenario("swarm_small", ("run.duration_s=20",))
    out = {}
    # another seed's truth differs within seconds: a short run shows it
    for label, s in (("a", scn), ("b", scn), ("seed2", load_scenario(
            "swarm_small", ("run.duration_s=3",), seed=2))):
        out[label] = launch(s, base / label, show_progress=False)
    run_inprocess(scn, base / "inprocess")
    return scn, base, out


def test_every_vehicle_telemetry_decodes_at_the_configured_rates(runs):
    scn, _, out = runs
    m = out["a"].metrics
    assert out["a"].exit_code == 0 and m["ticks"] == 200
    for sysid in ("1", "2", "3", "4"):
        tel = m["telemetry"][sysid]
        assert tel["bad_frames"] == 0
        for name, rate in scn.telemetry.rates_hz:
            if name == "GIMBAL_DEVICE_ATTITUDE_STATUS":
                continue  # swarm_small carries no antenna plates
            assert tel["messages"][name]["rate_hz"] == pytest.approx(rate), (sysid, name)


def test_same_seed_gives_identical_outputs_and_another_seed_differs(runs):
    _, base, out = runs
    for name in ("truth.csv", "events.jsonl", "plates.csv"):
        assert (base / "a" / name).read_bytes() == (base / "b" / name).read_bytes(), name
    assert comparable(out["a"].metrics) == comparable(out["b"].metrics)
    # the other seed's 3 s against the first 3 s of this one's: same header, other rows
    this = (base / "a" / "truth.csv").read_text().splitlines()
    other = (base / "seed2" / "truth.csv").read_text().splitlines()
    assert len(other) > 1 and this[0] == other[0]
    assert this[1:len(other)] != other[1:]


def test_in_process_runner_reproduces_the_multi_process_truth(runs):
    _, base, out = runs
    assert (base / "inprocess" / "truth.csv").read_bytes() == \
        (base / "a" / "truth.csv").read_bytes()
    ip = json.loads((base / "inprocess" / "metrics.json").read_text())
    ip["mode"] = out["a"].metrics["mode"]
    assert comparable(ip) == comparable(out["a"].metrics)


def test_output_folder_is_complete(runs):
    _, base, _ = runs
    for name in ("scenario.toml", "metrics.json", "events.jsonl", "truth.csv",
                 "logs/vehicle-1.log"):
        assert (base / "a" / name).exists(), name
    assert load_scenario(str(base / "a" / "scenario.toml")) == load_scenario(
        "swarm_small", ("run.duration_s=20",))


def test_kill_9_of_one_vehicle_is_reported_and_the_run_finishes(tmp_path):
    scn = load_scenario("swarm_small", ("run.duration_s=30", "run.ack_timeout_s=10",
                                        "expect=[]"))
    killed = {}

    def on_tick(tick, children):
        if tick == 100:
            proc = children.procs["vehicle-3"]
            killed["pid"] = proc.pid
            os.kill(proc.pid, signal.SIGKILL)

    res = launch(scn, tmp_path, show_progress=False, on_tick=on_tick)
    assert res.exit_code == 0
    assert res.metrics["ticks"] == 300
    assert res.lost == ["vehicle-3"]
    assert res.metrics["vehicles"]["3"]["lost"] is True
    assert 10.0 <= res.metrics["vehicles"]["3"]["lost_at_s"] <= 10.2
    assert res.metrics["vehicles"]["1"]["samples"] == 300
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    lost = [e for e in events if e["kind"] == "vehicle_lost"]
    assert len(lost) == 1 and lost[0]["sysid"] == 3


def test_nothing_listens_beyond_loopback(tmp_path):
    scn = load_scenario("swarm_small", ("run.duration_s=3",))
    seen = {}

    def on_tick(tick, children):
        if tick == 10:
            procs = [psutil.Process()] + [psutil.Process(p.pid) for p in children.procs.values()]
            seen["listen"] = [(p.pid, c.laddr) for p in procs
                              for c in p.net_connections(kind="inet")
                              if c.status == psutil.CONN_LISTEN]

    launch(scn, tmp_path, show_progress=False, on_tick=on_tick)
    assert len(seen["listen"]) >= 1  # the launcher's router (nodes are clients)
    assert all(addr.ip == "127.0.0.1" for _pid, addr in seen["listen"]), seen["listen"]


def test_sigint_to_the_launcher_ends_every_child_within_5_s(tmp_path):
    """Every node, the recorder and the fork server (whose forks the nodes are) are gone."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "ground.cli.main", "run", "swarm_small", "--duration-s", "3000",
           "--out", str(out), "--mode", "realtime"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)
    started = threading.Event()

    def watch():
        for line in proc.stderr:
            if "sim" in line and "RTF" in line:  # the first progress line: ticking
                started.set()

    threading.Thread(target=watch, daemon=True).start()
    try:
        assert started.wait(60), "the run never started"
        children = psutil.Process(proc.pid).children(recursive=True)
        from ground.run.node_specs import node_specs

        # the launcher's one child is the fork server; every node is a fork of it
        server = [c for c in children if c.ppid() == proc.pid]
        assert len(server) == 1 and "ground.live.forkserver" in " ".join(server[0].cmdline())
        nodes = node_specs(load_scenario("swarm_small"))  # vehicles, companions, the channel
        forks = [c for c in children if c.ppid() == server[0].pid]
        assert len(forks) == len(children) - 1 == len(nodes) + 1  # and the Rerun recorder
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=5)
        gone, alive = psutil.wait_procs(children, timeout=0.5)
        assert alive == []
        assert code == 1
    finally:  # a failed check must not leave a 3000 s swarm running
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True and metrics["ticks"] > 0


def test_realtime_mode_runs_every_tick_and_records_late_payloads(tmp_path):
    scn = load_scenario("swarm_small", ("run.duration_s=3", "run.mode=realtime", "expect=[]"))
    res = launch(scn, tmp_path, show_progress=False)
    m = res.metrics
    assert res.exit_code == 0 and m["mode"] == "realtime" and m["ticks"] == scn.run.ticks
    assert m["vehicles"]["1"]["samples"] >= scn.run.ticks - 2  # late payloads still recorded


@pytest.mark.slow
def test_realtime_mode_is_paced_by_the_wall_clock(tmp_path):
    """Timing claim (slow: it holds on an idle machine only): 3 s of sim take 3 s of wall time
    (RTF 0.8-1.1), against ~0.2 s in lockstep."""
    scn = load_scenario("swarm_small", ("run.duration_s=3", "run.mode=realtime", "expect=[]"))
    m = launch(scn, tmp_path, show_progress=False).metrics
    assert 0.8 <= m["real_time_factor"] <= 1.1
