"""One swarm over two hosts: two network namespaces joined by a veth pair stand in for them.

The launcher runs in namespace A (198.18.0.1), an agent in B (198.18.0.2); vehicles 3-4
and their companions run on the agent, over mutual TLS. Made and deleted by the
fixture (also when a test fails); skipped where namespaces cannot be made (not root).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import tomli_w

from comms.bus import BusConfig, ZenohBus, free_port
from comms.scenario import read_raw, resolve_path
from ground.live.certs import make_certs
from ground.start import run_inprocess
from tests.helpers.netns import A_ADDR, NetnsUnavailable, ip, kill_all, two_hosts

pytestmark = pytest.mark.integration

SWARMLINK = str(Path(sys.executable).with_name("swarmlink"))


@pytest.fixture
def hosts():
    try:
        with two_hosts() as h:
            yield h.a, h.b, h.b_dev
    except NetnsUnavailable as exc:
        pytest.skip(str(exc))


def scenario_file(tmp: Path, certs: Path, duration_s: float, **bus) -> Path:
    """swarm_small without its expectations, listening on A's address over TLS. The ack
    timeout and the nodes' lease outlast the ~10 s for which a Zenoh 1.10 router stops
    forwarding (keep-alives too) when it drops a silently dead peer's link
    (eclipse-zenoh/zenoh#2718: SO_LINGER 10 s); the agent's own lease (2 s) is what
    finds the lost host."""
    raw = read_raw(resolve_path("swarm_small"))
    raw.pop("expect", None)
    raw["run"].update(duration_s=duration_s, ack_timeout_s=20.0)
    raw["bus"] = {"listen": [f"tls/{A_ADDR}:7447"], "lease_s": 20.0,
                  "tls": {"ca": str(certs / "ca.pem"), "cert": str(certs / "router.pem"),
                          "key": str(certs / "router.key")}, **bus}
    raw["hosts"] = {"b": {"sysids": "3-4"}}
    path = tmp / "two_hosts.toml"
    path.write_text(tomli_w.dumps(raw))
    return path


def start(ns: str, *argv: str, log: Path) -> subprocess.Popen:
    return subprocess.Popen(["ip", "netns", "exec", ns, SWARMLINK, *argv],
                            stdout=log.open("w"), stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, cwd=log.parent)


@pytest.fixture
def certs(tmp_path):
    make_certs(tmp_path / "certs", [A_ADDR], ["b"])
    return tmp_path / "certs"


def test_two_hosts_over_tls_give_the_one_host_truth(hosts, certs, tmp_path):
    a, b, _ = hosts
    path = scenario_file(tmp_path, certs, 10.0)
    agent = start(b, "agent", "--connect", f"tls/{A_ADDR}:7447", "--name", "b",
                  "--certs", str(certs), "--logs", str(tmp_path / "agent-logs"),
                  "--join-timeout-s", "60", log=tmp_path / "agent.out")
    run = start(a, "run", str(path), "--out", str(tmp_path / "two"), "--quiet",
                log=tmp_path / "run.out")
    assert run.wait(timeout=120) == 0, (tmp_path / "run.out").read_text()[-2000:]
    assert agent.wait(timeout=30) == 0, (tmp_path / "agent.out").read_text()[-2000:]
    from comms.scenario import load_scenario

    run_inprocess(load_scenario(str(path)), tmp_path / "one")
    assert (tmp_path / "two" / "truth.csv").read_bytes() == \
        (tmp_path / "one" / "truth.csv").read_bytes()
    logs = sorted(p.name for p in (tmp_path / "agent-logs").glob("*/*.log"))
    assert logs == ["companion-3.log", "companion-4.log", "vehicle-3.log", "vehicle-4.log"]
    assert not (tmp_path / "two" / "logs" / "vehicle-3.log").exists()  # kept on its host


def test_an_agent_claiming_another_name_is_refused_and_changes_nothing(hosts, tmp_path):
    """An intruder on host B with a valid certificate for ``c`` that claims ``--name b``
    (started first, so that it would be the one to take b's assignment): the router's
    access control drops its token and its subscription, the real b runs vehicles 3-4,
    and the truth is the one-host truth, byte for byte."""
    a, b, _ = hosts
    certs = tmp_path / "certs"
    make_certs(certs, [A_ADDR], ["b", "c"])
    path = scenario_file(tmp_path, certs, 10.0)
    # past the CLI, whose own check (the certificate's name against --name) would stop it
    intruder_code = (
        "import logging, sys, threading; from pathlib import Path; "
        "from comms.shell import stop_on_signals; from ground.live.agent import serve_agent; "
        "logging.basicConfig(level=logging.INFO); stop = threading.Event(); "
        f"stop_on_signals(stop); d = Path({str(certs)!r}); "
        f"sys.exit(serve_agent('tls/{A_ADDR}:7447', 'b', (str(d / 'ca.pem'), "
        "str(d / 'c.pem'), str(d / 'c.key')), Path('intruder-logs'), 300.0, stop=stop))")
    intruder = subprocess.Popen(["ip", "netns", "exec", b, sys.executable, "-c", intruder_code],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                stdin=subprocess.DEVNULL, cwd=tmp_path)
    said: list[str] = []
    waiting = threading.Event()

    def read() -> None:  # its log, line by line, as it comes (the pipe is the event)
        for line in intruder.stdout:
            said.append(line)
            if "waiting for a run" in line:
                waiting.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    run = start(a, "run", str(path), "--out", str(tmp_path / "two"), "--quiet",
                log=tmp_path / "run.out")
    try:
        assert waiting.wait(60), "".join(said)  # the intruder is in before b
        agent = start(b, "agent", "--connect", f"tls/{A_ADDR}:7447", "--name", "b",
                      "--certs", str(certs), "--logs", str(tmp_path / "agent-logs"),
                      "--join-timeout-s", "60", log=tmp_path / "agent.out")
        assert run.wait(timeout=120) == 0, (tmp_path / "run.out").read_text()[-2000:]
        assert agent.wait(timeout=30) == 0, (tmp_path / "agent.out").read_text()[-2000:]
        assert intruder.poll() is None  # still waiting: nothing reached it
        intruder.terminate()  # and SIGTERM ends an agent's wait cleanly
        assert intruder.wait(timeout=30) == 1
    finally:
        intruder.kill()
        run.kill()
    reader.join(timeout=10)
    assert "stopped before a run was assigned" in "".join(said)
    assert not (tmp_path / "intruder-logs").exists()  # it never ran a node
    from comms.scenario import load_scenario

    run_inprocess(load_scenario(str(path)), tmp_path / "one")
    assert (tmp_path / "two" / "truth.csv").read_bytes() == \
        (tmp_path / "one" / "truth.csv").read_bytes()
    logs = sorted(p.name for p in (tmp_path / "agent-logs").glob("*/*.log"))
    assert logs == ["companion-3.log", "companion-4.log", "vehicle-3.log", "vehicle-4.log"]


def test_a_lost_host_loses_its_nodes_and_the_run_goes_on(hosts, certs, tmp_path):
    a, b, dev = hosts
    path = scenario_file(tmp_path, certs, 20.0)
    start(b, "agent", "--connect", f"tls/{A_ADDR}:7447", "--name", "b", "--certs", str(certs),
          "--logs", str(tmp_path / "agent-logs"), "--lease-s", "2", log=tmp_path / "agent.out")
    run = start(a, "run", str(path), "--out", str(tmp_path / "out"), "--quiet",
                log=tmp_path / "run.out")
    truth = tmp_path / "out" / "truth.csv"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:  # until the swarm has flown 10 s
        if truth.exists() and truth.stat().st_size > 0 and \
                int(truth.read_text().rsplit("\n", 2)[-2].split(",")[0] or 0) >= 100:
            break
        assert run.poll() is None, (tmp_path / "run.out").read_text()[-2000:]
        time.sleep(0.2)  # polling a file the run writes: no event to wait on across netns
    ip("-n", b, "link", "set", dev, "down")  # the host drops off the network, then dies
    kill_all(b)
    assert run.wait(timeout=120) == 0, (tmp_path / "run.out").read_text()[-2000:]
    events = [json.loads(line) for line in
              (tmp_path / "out" / "events.jsonl").read_text().splitlines()]
    lost = {(e.get("sysid") or e.get("node")): e["reason"] for e in events
            if e["kind"] in ("vehicle_lost", "node_lost")}
    assert lost == {3: "host lost", 4: "host lost", "companion-3": "host lost",
                    "companion-4": "host lost"}
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["ticks"] == 200 and metrics["vehicles"]["1"]["lost"] is False


def test_an_unauthenticated_client_cannot_subscribe_over_the_tls_endpoint(tmp_path):
    """The router of a run listens with mutual TLS: a client that shows no certificate, or
    one signed by another CA, cannot open a session, so it can neither read nor inject."""
    import zenoh

    good, other = tmp_path / "good", tmp_path / "other"
    make_certs(good, [], ["b"])
    make_certs(other, [], ["b"])
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router_tls = (str(good / "ca.pem"), str(good / "router.pem"), str(good / "router.key"))
    with ZenohBus(BusConfig("t", mode="router", listen=(endpoint,), tls=router_tls)):
        agent = (str(good / "ca.pem"), str(good / "b.pem"), str(good / "b.key"))
        with ZenohBus(BusConfig("t", mode="client", connect=(endpoint,), tls=agent)):
            pass  # the CA's own client joins
        no_cert = zenoh.Config()
        no_cert.insert_json5("mode", '"client"')
        no_cert.insert_json5("connect/endpoints", json.dumps([endpoint]))
        no_cert.insert_json5("scouting/multicast/enabled", "false")
        no_cert.insert_json5("transport/link/tls/root_ca_certificate",
                             json.dumps(str(good / "ca.pem")))
        with pytest.raises(zenoh.ZError):
            zenoh.open(no_cert)
        stranger = (str(other / "ca.pem"), str(other / "b.pem"), str(other / "b.key"))
        with pytest.raises(zenoh.ZError):
            ZenohBus(BusConfig("t", mode="client", connect=(endpoint,), tls=stranger)).__enter__()


def launch_with_loopback_agent(scn, name: str, port: int, tmp_path: Path):
    """``scn`` launched here, with agent ``name`` on this host (plain TCP on loopback)."""
    from ground.start import launch

    agent = subprocess.Popen([SWARMLINK, "agent", "--connect", f"tcp/127.0.0.1:{port}", "--name",
                              name, "--logs", str(tmp_path / "agent-logs"), "--join-timeout-s",
                              "60"], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL)
    try:
        res = launch(scn, tmp_path / "two", show_progress=False)
        assert agent.wait(timeout=30) == 0
    finally:
        agent.kill()
    return res


def test_an_agent_on_loopback_can_run_the_channel_and_a_vehicle(tmp_path):
    """No namespaces needed: the agent on this host, the channel model and vehicle 1 (with
    its companion) placed on it, plain TCP on loopback; the one-host truth again."""
    from comms.scenario import load_scenario

    port = free_port()
    scn = load_scenario("swarm_small", ("run.duration_s=8", f'bus.listen=["tcp/127.0.0.1:{port}"]',
                                        "hosts.c.channel=true", 'hosts.c.sysids="1"'))
    res = launch_with_loopback_agent(scn, "c", port, tmp_path)
    assert res.exit_code == 0
    run_inprocess(scn, tmp_path / "one")
    assert (tmp_path / "two" / "truth.csv").read_bytes() == \
        (tmp_path / "one" / "truth.csv").read_bytes()
    logs = sorted(p.name for p in (tmp_path / "agent-logs").glob("*/*.log"))
    assert logs == ["comms.log", "companion-1.log", "vehicle-1.log"]


@pytest.mark.parametrize("pack", [1, 2])
def test_kill_and_freeze_reach_the_nodes_on_an_agent(tmp_path, pack):
    """A script's freeze and kill of vehicles an agent runs: the same losses, at the same
    ticks and with the same reasons, and the same truth as the in-process runner; packed,
    vehicles 3 and 4 are one pod on the agent, and each is lost alone."""
    from comms.scenario import parse_scenario

    port = free_port()
    raw = read_raw(resolve_path("swarm_small"))
    raw.pop("expect", None)
    raw["run"].update(duration_s=6.0, ack_timeout_s=2.0, pack=pack)
    raw["bus"] = {"listen": [f"tcp/127.0.0.1:{port}"]}
    raw["hosts"] = {"b": {"sysids": "3-4"}}
    raw["script"] = [{"at_s": 3.0, "action": "freeze", "sysids": [3]},
                     {"at_s": 5.0, "action": "kill", "sysids": [4]}]
    scn = parse_scenario(raw, "freeze_kill.toml")
    res = launch_with_loopback_agent(scn, "b", port, tmp_path)
    run_inprocess(scn, tmp_path / "one")

    def losses(d: Path) -> list[tuple]:
        return [(e["t_s"], e.get("sysid"), e["reason"]) for e in
                map(json.loads, (d / "events.jsonl").read_text().splitlines())
                if e["kind"] == "vehicle_lost"]

    assert losses(tmp_path / "two") == losses(tmp_path / "one") == [
        (3.0, 3, "no ack within 2 s"), (5.0, 4, "process ended")]
    assert res.exit_code == 0
    if pack == 2:  # each member's log beside its pod's, on the agent's host
        logs = sorted(p.name for p in (tmp_path / "agent-logs").glob("*/*.log"))
        assert logs == ["companion-3.log", "companion-4.log", "pod-companion-3-4.log",
                        "pod-vehicle-3-4.log", "vehicle-3.log", "vehicle-4.log"]
    assert (tmp_path / "two" / "truth.csv").read_bytes() == \
        (tmp_path / "one" / "truth.csv").read_bytes()


def test_a_run_whose_agent_never_joins_leaves_its_reason(tmp_path, capsys):
    """No agent comes: the launcher says it waits, then ends with exit 1 and a folder that
    says why (metrics.json's start_failed and a start_failed event)."""
    from ground.cli import main as cli

    port = free_port()
    code = cli.main(["run", "swarm_small", "--hosts", "b=3-4", "--out", str(tmp_path / "o"),
                     "--set", f'bus.listen=["tcp/127.0.0.1:{port}"]',
                     "--set", "run.join_timeout_s=1"])
    err = capsys.readouterr().err
    assert code == 1 and "waiting for agent b: " in err and " s of 1 s" in err
    assert "swarmlink run: agent b did not join within the join timeout" in err
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["start_failed"].startswith("agent b did not join") and metrics["ticks"] == 0
    events = [json.loads(line) for line in
              (tmp_path / "o" / "events.jsonl").read_text().splitlines()]
    assert [e["kind"] for e in events] == ["start_failed"]


def test_an_agent_ends_cleanly_on_sigint_and_sigterm(tmp_path):
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        agent = subprocess.Popen([SWARMLINK, "agent", "--connect",
                                  f"tcp/127.0.0.1:{free_port()}", "--name", "b",
                                  "--logs", str(tmp_path / "logs")], stderr=subprocess.PIPE,
                                 stdout=subprocess.DEVNULL, stdin=subprocess.DEVNULL, text=True)
        try:
            for line in agent.stderr:  # no router there: it says so, and retries
                if "no router yet" in line:
                    break
            agent.send_signal(sig)
            rest = agent.stderr.read()
            assert agent.wait(timeout=30) == 1
        finally:
            agent.kill()
        assert "Traceback" not in rest and "KeyboardInterrupt" not in rest, rest
