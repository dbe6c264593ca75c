"""The launcher and supervisor: one OS process per node, one clock, one output folder.

`LiveRun` opens the launcher's own bus session (a Zenoh router on a loopback
port it picks), has the fork server (`ground.live.forkserver`: one process that
imports the node modules once) fork every local node before the node opens its
own Zenoh session (no session crosses a fork), asks agents on other hosts for
theirs, waits until all have joined, runs the clock master, and shuts
everything down: the stop message, then SIGTERM, then SIGKILL, within 5 s.
It watches the children all along: a child that exits or whose liveliness
token disappears is dropped from the barrier and reported.
"""

from __future__ import annotations

import json
import logging
import queue
import signal
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from comms.bus import BusConfig, ZenohBus, ZError, error_text, free_port
from comms.keys import RECORDER_NODE, Keys
from comms.lockstep import Mode, decode_stamp
from comms.scenario import Scenario
from ground import GroundError
from ground.live.access import router_access
from ground.live.agent import AgentError, AgentLink
from ground.live.bridge import Bridge
from ground.live.clock import Master
from ground.live.processes import SHUTDOWN_GRACE_S, Children
from ground.live.progress import Progress
from ground.record.outputs import write_text_atomic
from ground.run.node_specs import PRELOAD, NodeSpec, host_of, node_specs, pods
from ground.run.runner import Runner, RunResult, resolved_scenario

log = logging.getLogger(__name__)

#: Zenoh mode of the nodes. Measured here (zenoh 1.10): peers that reach each other only
#: through the launcher's router (gossip off) never receive each other's publications,
#: since a router does not forward between peers; clients are always routed.
NODE_MODE = "client"
RECORDER_DRAIN_S = 120.0  # the Rerun recorder may take this long to log its queue, then SIGTERM


class LaunchError(GroundError):
    pass


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


class LiveRun(Runner):
    """A multi-process run (`ground.run.runner.Runner`): ``with LiveRun(...) as run: run.step()``.

    Entering (`start`) opens the launcher's router, spawns every node and waits
    until all have joined; `step` runs one tick (script actions first); leaving
    (or `finish`) sends the stop message, shuts the children down and writes the
    output folder. `launch` is ``with LiveRun(...) as run: run.run_all()``.
    """

    mode = "lockstep"  # metrics.json's mode is the scenario's (set per run below)

    def __init__(self, scn: Scenario, out_dir: Path, *, show_progress: bool = True,
                 stop: threading.Event | None = None,
                 on_tick: Callable[[int, Children], None] | None = None,
                 viewer: bool = False, gcs: tuple[str, int] | None = None,
                 gcs_per_vehicle: bool = False) -> None:
        super().__init__(scn, out_dir, Keys(f"swarmlink/{scn.run.name}-{uuid.uuid4().hex[:8]}"),
                         stop)
        self.mode = scn.run.mode
        self.viewer = viewer
        self.gcs, self.gcs_per_vehicle = gcs, gcs_per_vehicle
        self.bridge: Bridge | None = None
        self._send_lock = threading.Lock()
        self._events_sent = 0
        self.on_tick = on_tick
        self.recorder_patience_s = RECORDER_DRAIN_S  # at the stop: none if it never joined
        self.specs = node_specs(scn)
        self.agents: list[AgentLink] = []  # one per [hosts] entry, made at start
        self.children = Children(out_dir / "logs", preload=tuple(
            m for m in PRELOAD if any(s.module == m for s in self.specs)))
        self.progress = Progress(scn.run.ticks, scn.run.dt_s, enabled=show_progress)
        self._closing: queue.SimpleQueue[int | None] = queue.SimpleQueue()
        self._closed = threading.Condition()

    # ------------------------------------------------------------------ start
    def start(self) -> None:
        scn, keys = self.scn, self.keys
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "logs").mkdir(exist_ok=True)
        scenario_path = self.out_dir / "scenario.toml"
        write_text_atomic(scenario_path, resolved_scenario(scn))
        if not any(v.external_companion for v in scn.vehicles):  # a program is not there
            self.children.rehearse(scenario_path)  # recorded while the launcher sets up
        router_port = free_port()
        tls = scn.bus.tls
        self.t_wall = time.monotonic()
        self.bus = ZenohBus(BusConfig(keys.prefix, mode="router",
                                      listen=(endpoint(router_port), *scn.bus.listen),
                                      connect=scn.bus.zenoh_connect, lease_s=scn.bus.lease_s,
                                      tls=(tls.ca, tls.cert, tls.key) if tls.given else None,
                                      access_control=router_access(scn, keys)))
        try:
            self.bus.__enter__()
        except ZError as exc:  # a listen endpoint taken, a router refusing us
            self.children.shutdown(grace_s=0.5)
            raise self._failed_start(f"the bus did not open: {error_text(exc)}") \
                from None
        # where other tools (`swarmlink bridge`) find this run's bus
        write_text_atomic(self.out_dir / "bus.json", json.dumps(
            {"prefix": keys.prefix, "router": endpoint(router_port),
             "sysids": list(scn.sysids)}) + "\n")
        # what the recorder reads is queued in Zenoh and drained by the recorder thread:
        # no Python callback per sample competes with the master's acks for the GIL
        self._queues = [self.bus.subscribe_queue(keys.uav_all(leaf))
                        for leaf in ("truth", "fc/tx", "onboard")]
        self._queues.append(self.bus.subscribe_queue(keys.links))
        self._closer = threading.Thread(target=self._close_ticks, name="recorder", daemon=True)
        self._closer.start()
        self.master = Master(self.bus, keys, {s.name: s.phases for s in self.specs},
                             dt_s=scn.run.dt_s, ticks=scn.run.ticks,
                             mode=Mode.REALTIME if scn.run.mode == "realtime" else Mode.LOCKSTEP,
                             ack_timeout_s=scn.run.ack_timeout_s, on_tick=self._ticked,
                             on_started=self._started, before_tick=self._act, on_lost=self._on_lost,
                             is_dead=self.children.is_dead, dead_reason=self._dead_reason,
                             stop=self.stop)
        self.children.bus, self.children.keys = self.bus, keys  # a pod's members' signals
        self._publishers: dict[str, Any] = {}
        self._events = self.bus.publisher(keys.events)
        if self.gcs is not None:
            self.bridge = Bridge(keys, scn.sysids, self.gcs, self.send,
                                 per_vehicle=self.gcs_per_vehicle)
            self.listen(self.bridge.telemetry)
            log.warning("ground stations: telemetry to udp:%s:%d from 127.0.0.1 port(s) %s",
                        *self.gcs, ", ".join(map(str, self.bridge.ports)))
        node_bus = BusConfig(keys.prefix, mode=NODE_MODE, connect=(endpoint(router_port),),
                             lease_s=scn.bus.lease_s)
        also: tuple[str, ...] = ()
        if scn.run.record:  # the Rerun recorder: listens only, never in the barrier
            args = ("--rrd", str(self.out_dir / "run.rrd"), *(("--viewer",) if self.viewer else ()))
            self.children.spawn(NodeSpec(RECORDER_NODE, "ground.rerun.node", args, None),
                                scenario_path, node_bus)
            also = (RECORDER_NODE,)
        self._start_agents(scenario_path)
        for spec in pods(scn, self.specs):
            if host_of(scn, spec) is None:
                self.children.spawn(spec, scenario_path, node_bus)
        missing = self.master.wait_joined(scn.run.join_timeout_s, self.children.first_failure,
                                          also)
        failed = self.children.first_failure()
        if self.stop.is_set():  # interrupted while starting: finish() writes what there is
            log.warning("interrupted during start-up")
        elif missing or failed:
            self.master.send_stop(0)
            self.children.shutdown(grace_s=0.5)
            self._closing.put(None)
            self.bus.close()
            who = failed or missing[0]
            raise self._failed_start(
                f"{who} did not join within {scn.run.join_timeout_s:g} s "
                f"(missing: {', '.join(missing) or 'none'})",
                f"; its log ends:\n{self.children.log_tail(who)}")
        log.info("all %d nodes joined in %.2f s", len(self.specs),
                 time.monotonic() - self.t_wall)
        self.t_run = time.monotonic()
        self.progress.start()

    def _failed_start(self, reason: str, detail: str = "") -> LaunchError:
        """A start that cannot complete still leaves its record: a ``start_failed`` event
        and metrics.json with the reason (exit 1). The error to raise, with ``detail``."""
        self.recorder.event(0.0, "start_failed", reason=reason)
        metrics = self.recorder.metrics(mode=self.mode, wall_s=time.monotonic() - self.t_wall)
        metrics["start_failed"] = reason
        self.recorder.write(metrics)
        self.result = RunResult(self.out_dir, metrics, 1, [], [])
        return LaunchError(reason + detail)

    def _start_agents(self, scenario_path: Path) -> None:
        """The nodes of ``[hosts]``: wait for each agent, hand it its nodes, supervise them."""
        deadline = time.monotonic() + self.scn.run.join_timeout_s
        text = scenario_path.read_text()
        processes = pods(self.scn, self.specs)
        for host in self.scn.hosts:
            specs = [s for s in processes if host_of(self.scn, s) == host.name]
            link = AgentLink(self.bus, self.keys, host.name, specs, text, self.scn.bus.lease_s)
            self.agents.append(link)
        limit = self.scn.run.join_timeout_s
        try:
            for link in self.agents:
                link.start(deadline, self.stop, lambda waited, name=link.name:
                           self.progress.waiting(f"agent {name}", waited, limit))
        except AgentError as exc:
            self.children.shutdown(grace_s=0.5)
            self._closing.put(None)
            self.bus.close()
            raise self._failed_start(str(exc)) from None
        for link in self.agents:
            for spec in link.specs:
                self.children.adopt(spec, link.nodes[spec.name], link.tails)
            log.info("agent %s runs %s", link.name, ", ".join(link.nodes))

    def _dead_reason(self, name: str) -> str:
        for link in self.agents:
            reason = link.dead_reason(name)
            if reason is not None:
                return reason
        return "process ended"

    # ------------------------------------------------------------------ callbacks
    def _feed(self, key: str, payload: bytes, att: bytes | None) -> None:
        stamp = decode_stamp(att)
        if stamp is not None:
            self._emit(key, stamp[0], payload)

    def _close_ticks(self) -> None:
        # the recorder decodes each closed tick on its own thread, off the barrier's path;
        # every payload of a closed tick is queued by then (it came before its sender's ack)
        try:
            while (tick := self._closing.get()) is not None:
                for q in self._queues:
                    for key, payload, att in q.drain():
                        self._feed(key, payload, att)
                self.recorder.close_tick(tick)
                self._publish_events()
                with self._closed:
                    self._closed.notify_all()
        except Exception as exc:  # outputs would stop silently: stop the run, fail it
            log.exception("the recorder thread died")
            self.crash("recorder-thread", f"{type(exc).__name__}: {exc}", self.master.stats.ticks)
            self.stop.set()
            with self._closed:
                self._closed.notify_all()

    def _publish_events(self) -> None:
        """New events to the bus, for the Rerun recorder (and any listener)."""
        events = self.recorder.events
        while self._events_sent < len(events):
            self._events.put(json.dumps(events[self._events_sent], sort_keys=True).encode())
            self._events_sent += 1

    def sync(self, timeout_s: float = 30.0) -> None:
        """Wait until the recorder has processed every tick run so far."""
        if self.master.stats.ticks:
            self._closing.put(self.master.stats.ticks - 1)
        with self._closed:
            self._closed.wait_for(lambda: self.recorder.ticks_closed >= self.master.stats.ticks,
                                  timeout_s)

    def _started(self, tick: int) -> None:
        # tick k-1 goes to the recorder once tick k's clock is out: recording then runs
        # while the nodes step, not when the master needs the GIL to start the next tick
        if tick > 0:
            self._closing.put(tick - 1)

    def _ticked(self, tick: int) -> None:
        self.progress.update(tick + 1)
        if self.on_tick is not None:
            self.on_tick(tick, self.children)

    def _on_lost(self, name: str, tick: int, reason: str) -> None:
        code = self.children.procs[name].poll() if name in self.children.procs else None
        if code is not None and code > 0:  # died of an error (a signal gives code < 0)
            self.crash(name, self.children.last_line(name), tick)
        last = self.children.last_line(name) if name in self.children.procs else ""
        if "in its step for" in last:  # the companion's watchdog named the app that held it
            reason += "; " + last.split(" WARNING ", 1)[-1]
        self.lose(name, tick, reason)

    def _act(self, tick: int) -> dict[str, int]:
        """The script's actions for this tick, before its clock message goes out.

        Returns how many payloads went to each key: the clock message carries the
        counts, so each receiver waits for them (the order of two publishers is not
        guaranteed on the wire) and the commands take effect at exactly this tick.
        """
        step = self.script.get(tick)
        if step is None:
            return {}
        sent: dict[str, int] = {}
        for key, frames in step.frames:
            self.send(key, frames)
            sent[key] = sent.get(key, 0) + 1
        for name in step.kill:
            if name in self.children.procs:
                self.children.procs[name].send_signal(signal.SIGKILL)
                self.children.procs[name].wait()
        for name in step.freeze:
            if name in self.children.procs:
                self.children.freeze(name)  # stopped for sure before this tick goes out
        if step.pause_s > 0:
            self.stop.wait(step.pause_s)
        return sent

    # ------------------------------------------------------------------ driving
    def send(self, key: str, frames: bytes) -> None:
        """Unstamped MAVLink frames onto a key, as a ground station would send them."""
        with self._send_lock:  # the script (master thread) and the GCS bridge both send
            if key not in self._publishers:
                self._publishers[key] = self.bus.publisher(key)
            self._publishers[key].put(frames)

    def step(self) -> bool:
        """Run one tick; False once the run is over (all ticks done, or stopped).

        Listeners run on the recorder thread as each tick closes (`sync` waits for it)."""
        if self.over or not self.master.run_tick(self.tick):
            return False
        self.tick += 1
        return True

    def _teardown(self) -> RunResult:
        stats = self.master.stats
        wall_s = time.monotonic() - self.t_run
        if stats.ticks:  # stragglers (realtime) of ticks already closed
            self._closing.put(stats.ticks - 1)
        self._closing.put(None)
        self._closer.join()
        self._publish_events()  # before the stop message, so the recording has them all
        # a recorder that had not joined (a run stopped while starting) never hears the stop:
        # it gets no time to drain, only the SIGTERM, which closes its recording
        hears_stop = self.master.joined()
        self.master.send_stop(stats.ticks)
        self.progress.finish()
        for proc in self.children.processes():  # frozen nodes must run to die cleanly
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
        t_stop = time.monotonic()
        self.recorder_patience_s = RECORDER_DRAIN_S if RECORDER_NODE in hears_stop else 0.0
        codes = self.children.shutdown(patient={RECORDER_NODE: self.recorder_patience_s})
        if self.bridge is not None:
            self.bridge.close()
        self.bus.close()
        rec = self.recorder
        rec.late = dict(stats.late)
        rec.late_ticks = len(stats.late_ticks)
        t_end = stats.ticks * self.scn.run.dt_s
        self._judge_recorder(codes, time.monotonic() - t_stop, t_end)
        for name, code in sorted(codes.items()):
            if name in self.crashed:
                continue
            if code is not None and code > 0:  # died of an error, before or after it was lost
                self.crash(name, self.children.last_line(name), stats.ticks)
            elif name in self.lost:
                continue
            elif code not in (0, -signal.SIGTERM, -signal.SIGKILL):
                rec.node_lost(name, t_end, f"exit code {code}")
        return self._conclude(wall_s=wall_s, stats=stats, extra={
            "startup_s": self.t_run - self.t_wall,
            "barrier": {"phases": stats.phases,
                        "mean_phase_ms": 1e3 * stats.barrier_wait_s / max(1, stats.phases)}})


    def _judge_recorder(self, codes: dict[str, int], drain_s: float, t_end: float) -> None:
        """The Rerun recorder exits by itself once its queue is logged; say if it could not."""
        if RECORDER_NODE not in codes or RECORDER_NODE in self.lost:
            return
        code = codes[RECORDER_NODE]
        if code != 0 and drain_s >= RECORDER_DRAIN_S:
            self.crashed.append(RECORDER_NODE)  # fails the run, as a crash does
            self.recorder.event(t_end, "recorder_incomplete", node=RECORDER_NODE,
                                reason=f"still logging {RECORDER_DRAIN_S:g} s after the stop")
        elif drain_s > SHUTDOWN_GRACE_S:
            self.recorder.event(t_end, "recorder_behind", node=RECORDER_NODE,
                                drain_s=round(drain_s, 3))
