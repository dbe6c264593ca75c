"""Generated command lines for every subcommand (Hypothesis, seeded): whatever is drawn, the
command ends with exit 0, 1 or 2 and no traceback; exit 2 says what was expected and what
was found; nothing is left running (threads, child processes, signal handlers); nothing is
written outside the folder the command runs in. A failure it finds becomes a named case in
the test of that command.

What is exercised is everything a command does before its work starts: argument parsing,
scenario loading with the drawn ``--set`` values, every input check, the output folder.
The work itself (a swarm, a batch, the viewer, an agent's wait, a bridge, a Dask
cluster) is replaced by a stand-in that records that the input was accepted: the
integration tests run those for real, and a fuzzed input that started a real swarm would
make the example's time unbounded. The airspace study and the margins simulation run for
real on the drawn values, cut to a few steps.

The example budget is ``SWARMLINK_FUZZ_EXAMPLES`` (default 400, 10-25 s of the
suite; ``make fuzz`` runs 20,000).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import io
import json
import os
import signal
import socket
import subprocess
import threading
from pathlib import Path

import psutil
import pytest
from hypothesis import HealthCheck, given, seed, settings

from ground.cli import main as cli
from tests.helpers.cli_inputs import command_lines

ROOT = Path(__file__).resolve().parents[4]
EXAMPLES = int(os.environ.get("SWARMLINK_FUZZ_EXAMPLES", "400"))
HANG_S = 120  # an example still running after this long is a hang (not a speed claim)


class Accepted(Exception):
    """The input passed every check and the command's work would start here."""


def accepted(*_args, **_kwargs):
    raise Accepted


WORK = [("ground.start", "launch"), ("ground.studies.batch", "run_batch"),
        ("ground.testing.scenario_tests", "run_all"), ("ground.rerun.view", "open_viewer"),
        ("ground.rerun.view", "screenshots"), ("ground.live.agent", "serve_agent"),
        ("comms.bus", "ZenohBus"), ("ground.studies.sweep", "check_scheduler")]


def small_airspace(real):
    """The airspace study for real on the drawn parameters, cut to a few steps and small
    fleets (its engine takes the seed and sizes the checks passed: found -1 once)."""
    def run(protocols, fleet, p, threshold, **_options):
        small = dataclasses.replace(p, steps=min(p.steps, 40), burn_in=min(p.burn_in, 5),
                                    steps_per_replica=min(p.steps_per_replica, 40))
        real(protocols[:2], [min(n, 12) for n in fleet[:2]], small, threshold)
        raise Accepted
    return run


def short_simulation(real):
    """The margins simulation for real, cut to a tenth of a second of simulated time."""
    def run(*args, t_end_s, **kw):
        real(*args, t_end_s=min(t_end_s, 0.1), **kw)
        raise Accepted
    return run


REAL_BUT_SMALL = [("ground.studies.airspace.report", "run_airspace", small_airspace),
                  ("controllers.cooperative", "simulate", short_simulation)]


def _folder(where: Path, good_rrd: bytes, live_router: str) -> None:
    """The places the strategies name: a file, folders empty and not, a scenario and one
    with expectations, a run whose recording is cut short and whose router is gone, a run
    with a good recording, and a live run's bus.json (a router that answers)."""
    where.mkdir()
    good = where / "a-good-run"
    good.mkdir()
    (good / "run.rrd").write_bytes(good_rrd)
    (good / "metrics.json").write_text(json.dumps({"ticks": 10, "sim_s": 1.0}))
    live = where / "a-live-run"
    live.mkdir()
    (live / "bus.json").write_text(json.dumps({"prefix": "swarmlink/x", "router": live_router,
                                               "sysids": [1, 2]}))
    (where / "a-test.toml").write_text(
        '[run]\nname = "tiny"\nduration_s = 1\n[[vehicle]]\nsysid = 1\n'
        '[[expect]]\nmetric = "ticks"\nop = "=="\nvalue = 10\n')
    (where / "a-file").write_text("not a folder\n")
    (where / "a-folder").mkdir()
    (where / "full-folder").mkdir()
    (where / "full-folder" / "notes.txt").write_text("mine\n")
    (where / "a-scenario.toml").write_text('[run]\nname = "tiny"\nduration_s = 1\n'
                                           "[[vehicle]]\nsysid = 1\n")
    (where / "a-game.toml").write_text('kind = "zero_sum"\na = [[-1.0]]\nb = [[1.0]]\n'
                                       'c = [[1.0]]\nq = [[1.0]]\nr = [[1.0]]\ngamma = 0.5\n')
    run = where / "a-run"
    run.mkdir()
    (run / "run.rrd").write_bytes(b"RRF2\x00\x29\x00\x00" + b"\x01" * 40)
    (run / "metrics.json").write_text(json.dumps({"ticks": 10, "sim_s": 1.0}))
    (run / "bus.json").write_text(json.dumps({"prefix": "swarmlink/x",
                                              "router": "tcp/127.0.0.1:9", "sysids": [1]}))


def _error_lines(err: str) -> list[str]:
    """stderr without argparse's usage block and without warnings."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if any(": error: " in ln for ln in lines):  # argparse: usage lines, then the error
        return [ln for ln in lines if ": error: " in ln]
    return [ln for ln in lines if "warning:" not in ln]


@pytest.fixture
def stand_ins(monkeypatch):
    import importlib

    for module, name in WORK:
        monkeypatch.setattr(importlib.import_module(module), name, accepted)
    for module, name, cut in REAL_BUT_SMALL:
        mod = importlib.import_module(module)
        monkeypatch.setattr(mod, name, cut(getattr(mod, name)))


def test_every_generated_command_line_ends_cleanly(tmp_path, monkeypatch, stand_ins):
    monkeypatch.chdir(tmp_path)
    before_repo = _repo_state()
    good_rrd = _small_recording(tmp_path / "good.rrd")
    router = socket.socket()  # stands for a live run's router: it accepts a connection
    router.bind(("127.0.0.1", 0))
    router.listen(64)
    live_router = f"tcp/127.0.0.1:{router.getsockname()[1]}"
    count = iter(range(10**9))
    outcomes: collections.Counter = collections.Counter()  # printed: what the examples reached

    @seed(20261221)
    @settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=False,
              suppress_health_check=list(HealthCheck), print_blob=True)
    @given(line=command_lines)
    def one(line: list[str]) -> None:
        where = tmp_path / f"ex{next(count)}"
        _folder(where, good_rrd, live_router)
        os.chdir(where)
        threads = set(threading.enumerate())
        handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        out, err = io.StringIO(), io.StringIO()
        signal.alarm(HANG_S)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    code = cli.main(line)
                except Accepted:
                    code = None
        finally:
            signal.alarm(0)
            os.chdir(tmp_path)
        text = err.getvalue()
        outcomes[f"{line[0]}: {'accepted' if code is None else f'exit {code}'}"] += 1
        assert code in (None, 0, 1, 2), (line, code, text)
        assert "Traceback" not in text, (line, text)
        if code == 2:
            lines = _error_lines(text)
            assert lines, (line, "exit 2 said nothing")
            assert all("expected" in ln or ": error: " in ln or "found" in ln
                       for ln in lines), (line, lines)
        assert set(threading.enumerate()) <= threads, (line, "a thread left running")
        assert psutil.Process().children() == [], (line, "a child process left running")
        assert {s: signal.getsignal(s) for s in handlers} == handlers, (line, "signals")

    try:
        one()
    finally:
        router.close()
    print("outcomes:", dict(sorted(outcomes.items())))
    assert _repo_state() <= before_repo  # nothing new written into the repository


def _small_recording(path: Path) -> bytes:
    import rerun as rr

    rec = rr.RecordingStream("swarmlink-fuzz")
    rec.save(str(path))
    for tick in range(10):
        rec.set_time("tick", sequence=tick)
        rec.log("plots/x", rr.Scalars([float(tick)]))
    rec.flush()
    rec.disconnect()
    return path.read_bytes()


def _repo_state() -> set[str]:
    """The repository's untracked files: what a command that wrote outside its folder
    would leave (edits to tracked files, a developer's while the suite runs, are not).
    Without git (an exported tree), every file outside the venv and the caches."""
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"],
                             cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        skip = {".venv", ".git", "__pycache__", ".pytest_cache", ".hypothesis"}
        found = set()
        for folder, dirs, files in os.walk(ROOT):
            dirs[:] = [d for d in dirs if d not in skip]  # os.walk descends into these only
            found |= {str(Path(folder, f).relative_to(ROOT)) for f in files}
        return found
    return {line[3:] for line in out.splitlines() if line.startswith("??")}
