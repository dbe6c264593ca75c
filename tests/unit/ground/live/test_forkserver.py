"""The fork server: nodes are real processes with Popen's exit codes, and nothing is left."""

from __future__ import annotations

import signal

import psutil
import pytest

from ground.live.processes import ForkServer, NodeProcess, wait_stopped

PROBE = "tests.helpers.forkserver_probe"


@pytest.fixture
def server():
    s = ForkServer()
    yield s
    s.close()


def _fork(server: ForkServer, tmp_path, *argv: str) -> tuple[NodeProcess, object]:
    log = tmp_path / f"{'-'.join(argv)}.log"
    return NodeProcess(server, server.spawn(PROBE, list(argv), log)), log


def test_exit_codes_are_popens(server, tmp_path):
    ok, ok_log = _fork(server, tmp_path, "exit", "0")
    three, _ = _fork(server, tmp_path, "exit", "3")
    boom, boom_log = _fork(server, tmp_path, "raise")
    assert (ok.wait(30), three.wait(30), boom.wait(30)) == (0, 3, 1)
    # the log has the child's output and, for the crash, its traceback as the last line
    assert "probe exit; zenoh imported before the fork: False" in ok_log.read_text()
    assert boom_log.read_text().strip().splitlines()[-1] == \
        "RuntimeError: the probe failed on purpose"


def test_a_node_can_be_stopped_continued_and_killed(server, tmp_path):
    node, log = _fork(server, tmp_path, "wait")
    assert node.poll() is None
    assert psutil.Process(node.pid).ppid() == server.proc.pid  # a fork of the server
    node.send_signal(signal.SIGSTOP)
    wait_stopped(node.pid)
    assert psutil.Process(node.pid).status() == psutil.STATUS_STOPPED
    node.send_signal(signal.SIGCONT)
    node.kill()
    assert node.wait(30) == -signal.SIGKILL
    node.send_signal(signal.SIGTERM)  # an exited node: no signal to a recycled pid


def test_a_session_opens_after_the_fork(server, tmp_path):
    """Zenoh is not imported (let alone opened) in the server, and a fork opens its own."""
    node, log = _fork(server, tmp_path, "zenoh")
    assert node.wait(60) == 0, log.read_text()
    text = log.read_text()
    assert "zenoh imported before the fork: False" in text and "heard hello" in text


def test_closing_the_server_ends_its_nodes_and_leaves_no_process(tmp_path):
    server = ForkServer()
    node, _ = _fork(server, tmp_path, "wait")
    pid, server_pid = node.pid, server.proc.pid
    server.close()  # EOF: SIGTERM to what still runs, reaped, then the server exits
    assert node.poll() == -signal.SIGTERM
    assert server.proc.returncode == 0
    assert not psutil.pid_exists(pid) and not psutil.pid_exists(server_pid)


def test_a_node_rehearses_its_first_ticks_before_its_main(server, tmp_path):
    """After a rehearse request a forked node steps a throwaway copy of itself through the
    run's recorded first ticks, then runs its main; a name with no recording does not."""
    from comms.scenario import dump_scenario, load_scenario

    path = tmp_path / "scenario.toml"
    path.write_text(dump_scenario(load_scenario("acda_pair")))
    server.rehearse(path)
    logs = {}
    for node in ("companion-1", "comms", "recorder"):
        logs[node] = tmp_path / f"{node}.log"
        proc = NodeProcess(server, server.spawn(PROBE, ["exit", "0"], logs[node], node))
        assert proc.wait(60) == 0, logs[node].read_text()
    for node in ("companion-1", "comms"):
        first, second = logs[node].read_text().splitlines()[:2]
        assert first.startswith("rehearsal: 3 steps in "), (node, first)
        assert second.startswith("probe exit"), (node, second)
    assert logs["recorder"].read_text().startswith("probe exit")  # not a participant


def test_a_rehearsal_that_cannot_be_recorded_leaves_nodes_cold_and_says_why(server, tmp_path):
    """(The fork server also says it in one line on its stderr, the launcher's.)"""
    server.rehearse(tmp_path / "missing.toml")
    log = tmp_path / "vehicle-1.log"
    node = NodeProcess(server, server.spawn(PROBE, ["exit", "0"], log, "vehicle-1"))
    assert node.wait(60) == 0
    first, second = log.read_text().splitlines()[:2]
    assert first.startswith("rehearsal: none (ScenarioError: ") and "missing.toml" in first
    assert second.startswith("probe exit")
