"""Soaks (slow; `make soak`): long runs with recording on lose nothing and hold their memory.

Each samples the resident memory of the launcher and of the Rerun recorder from
/proc while the run goes, and checks that after the first minute of wall time
neither grows by more than 10 %.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import threading

import psutil
import pytest

from comms.scenario import load_scenario

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def soak(out, scenario: str, duration_s: float, *overrides: str) -> dict:
    argv = [sys.executable, "-m", "ground.cli.main", "run", scenario, "--quiet", "--out", str(out),
            "--duration-s", str(duration_s), "--set", "expect=[]"]
    for o in overrides:
        argv += ["--set", o]
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    launcher = psutil.Process(proc.pid)
    samples: list[tuple[float, int, int]] = []  # (wall s, launcher rss, recorder rss)
    done = threading.Event()

    def sample():
        t = 0.0
        while not done.wait(2.0):
            t += 2.0
            try:
                rec = [c for c in launcher.children() if "ground.rerun.node" in " ".join(
                    c.cmdline())]
                samples.append((t, launcher.memory_info().rss,
                                rec[0].memory_info().rss if rec else 0))
            except psutil.Error:
                return

    threading.Thread(target=sample, daemon=True).start()
    output = proc.communicate(timeout=3 * 3600)[0]
    done.set()
    assert proc.returncode == 0, output[-3000:]
    return {"samples": samples, "output": output}


def check(out, scenario: str, duration_s: float, result: dict) -> None:
    scn = load_scenario(scenario, (f"run.duration_s={duration_s}",))
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["ticks"] == scn.run.ticks
    assert not any(v["lost"] for v in metrics["vehicles"].values())
    events = [json.loads(line) for line in (out / "events.jsonl").open()]
    assert not [e for e in events if e["kind"] in ("node_lost", "vehicle_lost", "node_crashed",
                                                   "recorder_incomplete")]
    with (out / "truth.csv").open() as f:
        ticks = {int(r["tick"]) for r in csv.DictReader(f)}
    assert ticks == set(range(scn.run.ticks))
    log = (out / "logs" / "recorder.log").read_text()
    assert f"{len(scn.sysids) * scn.run.ticks} truth samples, {scn.run.ticks} ticks" in log
    later = [s for s in result["samples"] if s[0] >= 60.0]
    assert len(later) >= 2, "the run ended within its first minute: no memory trend to judge"
    for index, who in ((1, "launcher"), (2, "recorder")):
        first, peak = later[0][index], max(s[index] for s in later)
        assert peak <= 1.10 * first, f"{who} resident memory grew {peak / first:.2f}x"


def test_swarm_small_for_an_hour_of_sim_with_recording(tmp_path):
    res = soak(tmp_path, "swarm_small", 3600.0)
    check(tmp_path, "swarm_small", 3600.0, res)


def test_sixteen_uavs_for_ten_minutes_with_recording(tmp_path):
    import tomli_w

    from comms.scenario.generate import ring

    path = tmp_path / "ring16.toml"
    path.write_text(tomli_w.dumps(ring(16)))
    res = soak(tmp_path / "run", str(path), 600.0)
    check(tmp_path / "run", str(path), 600.0, res)
