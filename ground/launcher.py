"""The launcher and supervisor: one OS process per node, one clock, one output folder.

`launch` opens the launcher's own bus session (a Zenoh router on a loopback
port it picks), spawns every node as ``python -m <module>`` (spawn, never
fork), waits until all have joined, runs the clock master, and shuts
everything down: the stop message, then SIGTERM, then SIGKILL, within 5 s.
It watches the children all along: a child that exits or whose liveliness
token disappears is dropped from the barrier and reported.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from comms.bus import BusConfig, ZenohBus
from comms.keys import Keys
from comms.lockstep import Mode, decode_stamp
from comms.scenario import Scenario, dump_scenario
from ground import GroundError
from ground.clock import Master, MasterStats
from ground.nodes import NodeSpec, node_specs
from ground.progress import Progress
from ground.recorder import Recorder, write_text_atomic

log = logging.getLogger(__name__)

#: Zenoh mode of the nodes. Measured here (zenoh 1.10): peers that reach each other only
#: through the launcher's router (gossip off) never receive each other's publications,
#: since a router does not forward between peers; clients are always routed.
NODE_MODE = "client"
SHUTDOWN_GRACE_S = 1.5  # after the stop message, before SIGTERM
TERM_GRACE_S = 2.5  # after SIGTERM, before SIGKILL (total stays under 5 s)


class LaunchError(GroundError):
    pass


@dataclass
class RunResult:
    out_dir: Path
    metrics: dict[str, Any]
    exit_code: int
    lost: list[str] = field(default_factory=list)
    stats: MasterStats | None = None


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


class Children:
    """The spawned node processes, by node name."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self._files: list[Any] = []

    def spawn(self, spec: NodeSpec, scenario_path: Path, bus: BusConfig) -> None:
        out = (self.log_dir / f"{spec.name}.log").open("wb")
        self._files.append(out)
        cmd = [sys.executable, "-m", spec.module, "--scenario", str(scenario_path),
               *spec.args, *bus.to_args()]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.procs[spec.name] = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                                 stdin=subprocess.DEVNULL, env=env)

    def is_dead(self, name: str) -> bool:
        proc = self.procs.get(name)
        return proc is not None and proc.poll() is not None

    def first_failure(self) -> str | None:
        for name, proc in sorted(self.procs.items()):
            if proc.poll() is not None:
                return name
        return None

    def log_tail(self, name: str, lines: int = 15) -> str:
        path = self.log_dir / f"{name}.log"
        try:
            return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def shutdown(self, grace_s: float = SHUTDOWN_GRACE_S) -> dict[str, int]:
        """Wait for a clean exit, then SIGTERM, then SIGKILL; returns the exit codes."""
        deadline = time.monotonic() + grace_s
        for proc in self.procs.values():
            _wait(proc, deadline)
        alive = [p for p in self.procs.values() if p.poll() is None]
        for proc in alive:
            proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + TERM_GRACE_S
        for proc in alive:
            _wait(proc, deadline)
        for proc in self.procs.values():
            if proc.poll() is None:
                log.warning("pid %d did not stop: SIGKILL", proc.pid)
                proc.kill()
                proc.wait()
        for f in self._files:
            f.close()
        return {name: p.returncode for name, p in self.procs.items()}


def _wait(proc: subprocess.Popen, deadline: float) -> None:
    try:
        proc.wait(timeout=max(0.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        pass


def launch(scn: Scenario, out_dir: Path, *, show_progress: bool = True,
           stop: threading.Event | None = None,
           on_tick: Callable[[int, Children], None] | None = None) -> RunResult:
    """Run ``scn`` as a multi-process co-simulation and write ``out_dir``.

    ``on_tick(tick, children)`` runs on the master thread after each tick (tests
    and scripted actions use it to act at an exact sim time).
    """
    stop = stop or threading.Event()
    out_dir.mkdir(parents=True, exist_ok=True)
    log_dir = out_dir / "logs"
    log_dir.mkdir(exist_ok=True)
    scenario_path = out_dir / "scenario.toml"
    write_text_atomic(scenario_path, dump_scenario(scn))
    mode = Mode.REALTIME if scn.run.mode == "realtime" else Mode.LOCKSTEP
    prefix = f"swarmlink/{scn.run.name}-{uuid.uuid4().hex[:8]}"
    keys = Keys(prefix)
    router_port = free_port()
    router = BusConfig(prefix, mode="router", listen=(endpoint(router_port),),
                       connect=scn.bus.zenoh_connect, lease_s=scn.bus.lease_s)
    specs = node_specs(scn)
    recorder = Recorder(scn, out_dir)
    children = Children(log_dir)
    by_name = {s.name: s for s in specs}
    t_wall = time.monotonic()
    with ZenohBus(router) as bus:
        def feed(key: str, payload: bytes, att: bytes | None) -> None:
            stamp = decode_stamp(att)
            if stamp is not None:
                recorder.add(key, stamp[0], payload)

        bus.subscribe(keys.uav_all("truth"), feed)
        bus.subscribe(keys.uav_all("fc/tx"), feed)
        bus.subscribe(keys.links, feed)
        bus.subscribe(keys.uav_all("onboard"), feed)

        def on_lost(name: str, tick: int, reason: str) -> None:
            spec = by_name.get(name)
            t_s = tick * scn.run.dt_s
            if spec is not None and spec.sysid is not None and name.startswith("vehicle-"):
                recorder.vehicle_lost(spec.sysid, t_s, reason)
            else:
                recorder.node_lost(name, t_s, reason)

        progress = Progress(scn.run.ticks, scn.run.dt_s, enabled=show_progress)

        # the recorder decodes each closed tick on its own thread, off the barrier's path
        closing: queue.SimpleQueue[int | None] = queue.SimpleQueue()

        def close_ticks() -> None:
            while (tick := closing.get()) is not None:
                recorder.close_tick(tick)

        closer = threading.Thread(target=close_ticks, name="recorder", daemon=True)
        closer.start()

        def ticked(tick: int) -> None:
            closing.put(tick)
            progress.update(tick + 1)
            if on_tick is not None:
                on_tick(tick, children)

        master = Master(bus, keys, {s.name: s.build(keys).phases for s in specs},
                        dt_s=scn.run.dt_s, ticks=scn.run.ticks, mode=mode,
                        ack_timeout_s=scn.run.ack_timeout_s,
                        on_tick=ticked,
                        on_lost=on_lost, is_dead=children.is_dead, stop=stop)
        for spec in specs:
            node_bus = BusConfig(prefix, mode=NODE_MODE, connect=(endpoint(router_port),),
                                 lease_s=scn.bus.lease_s)
            children.spawn(spec, scenario_path, node_bus)
        missing = master.wait_joined(scn.run.join_timeout_s, children.first_failure)
        failed = children.first_failure()
        if missing or failed:
            master.send_stop(0)
            children.shutdown(grace_s=0.5)
            who = failed or missing[0]
            raise LaunchError(f"{who} did not join within {scn.run.join_timeout_s:g} s "
                              f"(missing: {', '.join(missing) or 'none'}); its log ends:\n"
                              f"{children.log_tail(who)}")
        log.info("all %d nodes joined in %.2f s", len(specs), time.monotonic() - t_wall)
        t_run = time.monotonic()
        progress.start()
        stats = master.run()
        wall_s = time.monotonic() - t_run
        master.send_stop(stats.ticks)
        progress.finish()
        codes = children.shutdown()
        if stats.ticks:  # stragglers (realtime) of ticks already closed
            closing.put(stats.ticks - 1)
        closing.put(None)
        closer.join()
    recorder.late = dict(stats.late)
    for name, code in sorted(codes.items()):
        if code not in (0, -signal.SIGTERM) and name not in master.lost:
            recorder.node_lost(name, stats.ticks * scn.run.dt_s, f"exit code {code}")
    metrics = recorder.metrics(mode=scn.run.mode, wall_s=wall_s,
                               interrupted=stats.stopped_early)
    metrics["startup_s"] = t_run - t_wall
    metrics["barrier"] = {"phases": stats.phases,
                          "mean_phase_ms": 1e3 * stats.barrier_wait_s / max(1, stats.phases)}
    recorder.write(metrics)
    return RunResult(out_dir, metrics, 1 if stats.stopped_early else 0, list(master.lost),
                     stats)
