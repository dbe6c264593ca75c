"""No silent loss: interrupted, crashed and killed runs leave complete outputs and fail loudly."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import threading

import psutil
import pytest

from comms.scenario import load_scenario
from ground.live.launcher import LiveRun
from ground.start import launch

pytestmark = pytest.mark.integration


def start_cli(out, *overrides: str) -> subprocess.Popen:
    argv = [sys.executable, "-m", "ground.cli.main", "run", "swarm_small", "--quiet",
            "--out", str(out)]
    for o in overrides:
        argv += ["--set", o]
    return subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def wait_for_line(proc: subprocess.Popen, needle: str, timeout_s: float = 60.0) -> list[str]:
    """Lines of ``proc``'s output up to the first containing ``needle`` (event-driven)."""
    seen: list[str] = []
    found = threading.Event()

    def read():
        for line in proc.stdout:
            seen.append(line)
            if needle in line:
                found.set()
                return

    threading.Thread(target=read, daemon=True).start()
    assert found.wait(timeout_s), "".join(seen[-20:])
    return seen


def test_sigint_during_start_up_writes_a_complete_folder(tmp_path):
    out = tmp_path / "run"
    proc = start_cli(out, "expect=[]", "run.record=false")
    # the launcher logs each spawn at INFO only with -v; the folder's logs/ appears first
    launcher = psutil.Process(proc.pid)
    deadline = 60.0
    while not (out / "logs").exists() and proc.poll() is None and deadline > 0:
        deadline -= 0.01
        psutil.wait_procs([launcher], timeout=0.01)  # a bounded wait on the process, no sleep
    children = launcher.children(recursive=True)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=30) == 1
    gone, alive = psutil.wait_procs(children, timeout=5)
    assert alive == []
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True and metrics["ticks"] == 0
    assert (out / "truth.csv").read_text().startswith("tick,")


def test_a_listener_that_raises_fails_and_stops_the_run_and_the_outputs_keep_up(tmp_path):
    scn = load_scenario("swarm_small", ("run.duration_s=5", "expect=[]", "run.record=false"))

    def broken_listener(_key: str, tick: int, _payload: bytes) -> None:
        if tick == 20:
            raise ValueError("listener broke at tick 20")

    with LiveRun(scn, tmp_path, show_progress=False) as run:
        run.listen(broken_listener)
        res = run.run_all()
    assert res.exit_code == 1 and res.metrics["crashed"] == ["listener"]
    assert res.metrics["interrupted"] is True and res.metrics["ticks"] >= 20
    crashed = [json.loads(line) for line in (tmp_path / "events.jsonl").open()
               if '"node_crashed"' in line]
    assert crashed and crashed[0]["error"] == "ValueError: listener broke at tick 20"
    with (tmp_path / "truth.csv").open() as f:
        ticks = {int(r["tick"]) for r in csv.DictReader(f)}
    assert set(range(20)) <= ticks  # the ticks closed before the failure are on disk


def test_a_run_that_loses_every_vehicle_fails(tmp_path):
    scn = load_scenario("swarm_small", ("run.duration_s=3", "expect=[]", "run.record=false"))
    sysids = ", ".join(map(str, scn.sysids))
    kill_all = f"script=[{{at_s = 1.0, action = 'kill', sysids = [{sysids}]}}]"
    scn = load_scenario("swarm_small", ("run.duration_s=3", "expect=[]", "run.record=false",
                                        kill_all))
    res = launch(scn, tmp_path, show_progress=False)
    assert sorted(res.lost) == sorted(f"vehicle-{s}" for s in scn.sysids)
    assert res.exit_code == 1


def test_kill_9_of_the_launcher_leaves_every_completed_tick_on_disk(tmp_path):
    out = tmp_path / "run"
    proc = start_cli(out, "expect=[]", "run.record=false", "run.duration_s=600")
    launcher = psutil.Process(proc.pid)
    truth = out / "truth.csv"
    n_vehicles = len(load_scenario("swarm_small").sysids)
    children = []
    for _ in range(6000):  # bounded: until 50 ticks are on disk
        children = launcher.children(recursive=True) or children
        if truth.exists() and truth.read_text().count("\n") - 1 >= 50 * n_vehicles:
            break
        psutil.wait_procs([launcher], timeout=0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    for child in children:  # orphans of a killed launcher: not the subject of this test
        try:
            child.kill()
        except psutil.NoSuchProcess:
            pass
    text = truth.read_text()
    assert text.endswith("\n")  # no half-written row
    rows = list(csv.DictReader(text.splitlines()))
    by_tick: dict[int, set[int]] = {}
    for r in rows:
        by_tick.setdefault(int(r["tick"]), set()).add(int(r["sysid"]))
    last = max(by_tick)
    assert last >= 49  # the loop above saw 50 ticks' rows
    assert sorted(by_tick) == list(range(last + 1))  # every tick up to the last, no gap
    assert all(len(ids) == n_vehicles for ids in by_tick.values())  # each one complete


def test_a_recorder_thread_that_dies_fails_and_stops_the_run(tmp_path):
    scn = load_scenario("swarm_small", ("run.duration_s=5", "expect=[]", "run.record=false"))
    with LiveRun(scn, tmp_path, show_progress=False) as run:
        close = run.recorder.close_tick

        def broken_close(tick: int) -> None:
            if tick == 20:
                raise RuntimeError("recorder broke at tick 20")
            close(tick)

        run.recorder.close_tick = broken_close
        res = run.run_all()
    assert res.exit_code == 1 and res.metrics["crashed"] == ["recorder-thread"]
    assert res.metrics["interrupted"] is True  # the run stopped instead of recording nothing
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").open()]
    assert {"node": "recorder-thread", "error": "RuntimeError: recorder broke at tick 20"}.items() \
        <= next(e for e in events if e["kind"] == "node_crashed").items()
