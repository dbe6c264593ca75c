"""Agents: the launcher's nodes on other hosts, through its Zenoh router.

``swarmlink agent --connect tls/HOST:PORT --name b`` (`serve_agent`) joins the
launcher's router as a Zenoh client, announces itself by the liveliness token
``swarmlink/agents/<name>/alive`` and waits for its assignment on
``swarmlink/agents/<name>/assign``: the run's prefix, the resolved scenario and the
nodes to run. It forks them from its own fork server (`ground.live.processes`), each a
Zenoh client of the same router with the agent's endpoint and certificate, keeps
their logs on its host, and reports on ``<prefix>/agent/<name>/status``: the pids
once started, and each exit with the tail of its log. Signals for its nodes come on
``<prefix>/agent/<name>/signal``. It exits when the run's stop message has come and
its nodes have ended, or when the launcher's liveliness token disappears.

The launcher's side is `AgentLink` (one per named host in the scenario's
``[hosts]``): it waits for the agent, sends the assignment until it is accepted,
and gives the launcher a `RemoteNode` per node, which polls, waits and signals as a
local child does. An agent whose token disappears (its host lost) ends all its
nodes at once: code -9 and the reason ``host lost``.
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

from comms.bus import BusConfig, ZenohBus
from comms.keys import AGENTS_ROOT, Keys, agent_alive, agent_assign
from comms.lockstep import MASTER_NODE, ClockMessage
from ground import GroundError
from ground.live.processes import Children
from ground.run.node_specs import NodeSpec

log = logging.getLogger(__name__)

HOST_LOST = "host lost"
ASSIGN_EVERY_S = 0.5
FREEZE_CONFIRM_S = 5.0
WAITING_EVERY_S = 10.0  # how often the launcher says it still waits for an agent


class AgentError(GroundError):
    pass


# --------------------------------------------------------------------------- launcher side
class RemoteNode:
    """A node an agent runs, with the part of ``subprocess.Popen`` the launcher uses."""

    def __init__(self, link: AgentLink, name: str) -> None:
        self.link, self.name = link, name
        self.pid = -1  # on the agent's host

    @property
    def returncode(self) -> int | None:
        return self.link.codes.get(self.name)

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        with self.link.cv:
            self.link.cv.wait_for(lambda: self.name in self.link.codes, timeout)
        code = self.returncode
        if code is None:
            raise TimeoutError(f"{self.name} on {self.link.name} still running after {timeout} s")
        return code

    def send_signal(self, sig: int) -> None:
        if self.returncode is None:
            self.link.signal(self.name, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def freeze(self, timeout_s: float = FREEZE_CONFIRM_S) -> None:
        """SIGSTOP through the agent, which confirms once the kernel shows it stopped."""
        if self.returncode is not None:
            return
        with self.link.cv:
            self.link.frozen.discard(self.name)
        self.link.signal(self.name, signal.SIGSTOP)
        with self.link.cv:
            if not self.link.cv.wait_for(lambda: self.name in self.link.frozen
                                         or self.returncode is not None, timeout_s):
                log.warning("agent %s did not confirm %s stopped within %g s", self.link.name,
                            self.name, timeout_s)


class AgentLink:
    """The launcher's end of one agent: join, assignment, exits, signals, host loss."""

    def __init__(self, bus: ZenohBus, keys: Keys, name: str, specs: list[NodeSpec],
                 scenario_toml: str, lease_s: float) -> None:
        self.bus, self.keys, self.name, self.specs = bus, keys, name, specs
        self.cv = threading.Condition()
        self.alive = False
        self.accepted = False
        self.lost = False
        self.codes: dict[str, int] = {}
        self.tails: dict[str, str] = {}
        self.frozen: set[str] = set()  # nodes the agent confirmed stopped
        self.nodes = {s.name: RemoteNode(self, s.name) for s in specs}
        self._assignment = json.dumps({
            "prefix": keys.prefix, "scenario": scenario_toml, "lease_s": lease_s,
            "nodes": [{"name": s.name, "module": s.module, "args": list(s.args)}
                      for s in specs]}).encode()
        self._assign = bus.publisher(agent_assign(name))
        self._signal = bus.publisher(keys.agent_signal(name))
        bus.subscribe(keys.agent_status(name), self._on_status)
        bus.subscribe_liveliness(agent_alive(name), self._on_alive)

    def _on_alive(self, _key: str, alive: bool) -> None:
        with self.cv:
            if alive:
                self.alive = True
            elif self.alive and not self.lost:  # its host (or the agent) is gone
                self.lost = True
                for n in self.nodes:
                    self.codes.setdefault(n, -signal.SIGKILL)
                log.warning("agent %s lost: its nodes %s end", self.name, ", ".join(self.nodes))
            self.cv.notify_all()

    def _on_status(self, _key: str, payload: bytes, _att: bytes | None) -> None:
        msg = json.loads(payload)
        with self.cv:
            if msg.get("accepted"):
                self.accepted = True
                for n, pid in msg.get("pids", {}).items():
                    if n in self.nodes:
                        self.nodes[n].pid = int(pid)
            if msg.get("stopped") and msg.get("node") in self.nodes:
                self.frozen.add(msg["node"])
            if "code" in msg and msg.get("node") in self.nodes:
                self.codes.setdefault(msg["node"], int(msg["code"]))
                self.tails[msg["node"]] = str(msg.get("tail", ""))
            self.cv.notify_all()

    def start(self, deadline: float, stop: threading.Event,
              waiting: Callable[[float], None] | None = None) -> None:
        """Wait for the agent, then send the assignment until it is accepted; ``waiting``
        (seconds waited so far) every `WAITING_EVERY_S` while the agent is not there."""
        t0 = next_report = time.monotonic()
        with self.cv:
            while not self.alive and not stop.is_set():
                now = time.monotonic()
                if now >= deadline:
                    raise AgentError(f"agent {self.name} did not join within the join timeout "
                                     f"(start `swarmlink agent --name {self.name} --connect "
                                     f"...` on its host)")
                if waiting is not None and now >= next_report:
                    waiting(now - t0)
                    next_report = now + WAITING_EVERY_S
                self.cv.wait(0.1)
        while not stop.is_set():
            self._assign.put(self._assignment)
            with self.cv:
                if self.cv.wait_for(lambda: self.accepted or self.lost, ASSIGN_EVERY_S):
                    break
            if time.monotonic() >= deadline:
                raise AgentError(f"agent {self.name} did not accept its nodes in time")
        if self.lost:
            raise AgentError(f"agent {self.name} disappeared while starting")

    def signal(self, node: str, sig: int) -> None:
        self._signal.put(json.dumps({"node": node, "signal": int(sig)}).encode())

    def dead_reason(self, node: str) -> str | None:
        """Host lost, for a node of this agent whose exit the agent never reported (its
        token can vanish before the agent's own, each session having its lease)."""
        if node not in self.nodes:
            return None
        return HOST_LOST if self.lost or node not in self.tails else "process ended"


# --------------------------------------------------------------------------- agent side
def serve_agent(connect: str, name: str, tls: tuple[str, str, str] | None, logs: Path,
                join_timeout_s: float = 3600.0, lease_s: float = 10.0,
                stop: threading.Event | None = None) -> int:
    """Run one assignment of the launcher at ``connect``; 0 once its nodes have ended.

    ``lease_s``: how long the router waits on a silent agent before its host counts as
    lost (the transport lease; the scenario's ``[bus] lease_s`` is its nodes'). ``stop``
    (set by SIGINT or SIGTERM) ends the wait, or the job with its nodes, and returns 1."""
    stop = threading.Event() if stop is None else stop
    cfg = BusConfig(AGENTS_ROOT, mode="client", connect=(connect,), tls=tls, lease_s=lease_s)
    got: dict[str, dict] = {}
    arrived = threading.Event()

    def on_assign(_key: str, payload: bytes, _att: bytes | None) -> None:
        if not arrived.is_set():
            got["job"] = json.loads(payload)
            arrived.set()

    deadline = time.monotonic() + join_timeout_s
    bus = _connect(cfg, deadline, stop)
    if bus is None:
        if not stop.is_set():
            log.error("agent %s: no router answered at %s within %g s", name, connect,
                      join_timeout_s)
        return 1
    with bus:
        bus.subscribe(agent_assign(name), on_assign)
        bus.declare_token(agent_alive(name))
        log.info("agent %s: connected to %s, waiting for a run", name, connect)
        while not arrived.wait(min(0.2, max(0.0, deadline - time.monotonic()))):
            if stop.is_set():
                log.warning("agent %s: stopped before a run was assigned", name)
                return 1
            if time.monotonic() >= deadline:
                log.error("agent %s: no run assigned within %g s (a router that refuses "
                          "this certificate's name looks the same)", name, join_timeout_s)
                return 1
        job = got["job"]
        return _run_job(bus, job, name, connect, tls, logs, stop)


def _connect(cfg: BusConfig, deadline: float, stop: threading.Event) -> ZenohBus | None:
    """The agent's session, once the launcher's router answers (it may start first)."""
    import zenoh

    while not stop.is_set():
        bus = ZenohBus(cfg)
        try:
            bus.__enter__()
            return bus
        except zenoh.ZError as exc:
            if time.monotonic() >= deadline:
                return None
            log.info("agent: no router yet (%s); retrying", str(exc).split("!")[0])
            stop.wait(1.0)  # a router that is not up yet: there is nothing to wait on
    return None


def _run_job(bus: ZenohBus, job: dict, name: str, connect: str,
             tls: tuple[str, str, str] | None, logs: Path, stop: threading.Event) -> int:
    prefix = job["prefix"]
    keys = Keys(prefix)
    run_dir = logs / prefix.replace("/", "_")
    run_dir.mkdir(parents=True, exist_ok=True)
    scenario = run_dir / "scenario.toml"
    scenario.write_text(job["scenario"])
    children = Children(run_dir)
    node_bus = BusConfig(prefix, mode="client", connect=(connect,),
                         lease_s=float(job["lease_s"]), tls=tls)
    status = bus.publisher(keys.agent_status(name))
    stopped, launcher_gone = threading.Event(), threading.Event()

    def on_clock(_key: str, payload: bytes, _att: bytes | None) -> None:
        if ClockMessage.decode(payload).stop:
            stopped.set()

    def on_signal(_key: str, payload: bytes, _att: bytes | None) -> None:
        msg = json.loads(payload)
        name = msg.get("node")
        if name not in children.procs:
            return
        if int(msg["signal"]) == signal.SIGSTOP:  # the launcher ticks on once confirmed
            children.freeze(name)
            status.put(json.dumps({"node": name, "stopped": True}).encode())
        else:
            children.procs[name].send_signal(int(msg["signal"]))

    def on_master(_key: str, alive: bool) -> None:
        if not alive:
            launcher_gone.set()

    bus.subscribe(keys.clock, on_clock)
    bus.subscribe(keys.agent_signal(name), on_signal)
    bus.subscribe_liveliness(keys.alive(MASTER_NODE), on_master)
    for node in job["nodes"]:
        children.spawn(NodeSpec(node["name"], node["module"], tuple(node["args"]), None),
                       scenario, node_bus)
    status.put(json.dumps({"accepted": True, "pids": {n: p.pid for n, p in
                                                      children.procs.items()}}).encode())
    log.info("agent %s: running %s for %s", name, ", ".join(children.procs), prefix)
    reported: set[str] = set()

    def report() -> None:
        for n, proc in children.procs.items():
            code = proc.poll()
            if code is not None and n not in reported:
                reported.add(n)
                status.put(json.dumps({"node": n, "code": code,
                                       "tail": children.log_tail(n)}).encode())

    while not (stopped.is_set() or launcher_gone.is_set() or stop.is_set()) \
            and len(reported) < len(children.procs):
        report()
        stopped.wait(0.1)
    children.shutdown()
    report()
    log.info("agent %s: run %s over (%s)", name, prefix,
             "launcher gone" if launcher_gone.is_set() else
             "stopped" if stopped.is_set() else "interrupted")
    # Zenoh sends asynchronously: give the last exit reports a moment before the session
    # closes (a lost report only costs the launcher its wait, which is bounded)
    time.sleep(0.2)
    return 1 if (launcher_gone.is_set() or stop.is_set()) and not stopped.is_set() else 0
