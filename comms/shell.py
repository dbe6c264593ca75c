"""The node shell: one `Participant` over a bus, by the rules of `comms.lockstep`.

`NodeShell` takes clock messages and stamped inputs from the bus, steps the
participant, publishes its outputs and acks; `serve` runs one on any open bus
(Zenoh, or the in-memory bus in tests); `node_main` is the body of every node
process (``python -m vehicles.node`` and the others).
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time
from collections.abc import Mapping

from comms.lockstep import (
    MASTER_NODE,
    NO_LOOSE,
    ClockMessage,
    Inbox,
    InputPlan,
    Mode,
    Participant,
    Phase,
    encode_ack,
    encode_stamp,
)
from comms.units import usec

log = logging.getLogger(__name__)


class NodeShell:
    """Runs one `Participant` over a bus: clock in, inputs in, outputs and ack out.

    Inputs go into the inbox on Zenoh's receive thread (direct callbacks, see
    `comms.bus.ZenohBus.subscribe`): no Python thread woken per input. Fast path:
    when a clock message arrives and every input it needs is already in the inbox
    (the usual case, since inputs travel the same router link ahead of the clock),
    the step runs right in the clock's subscriber callback, saving a thread
    hand-off per phase. Otherwise the message goes to the main thread, which waits
    for the inputs. One step runs at a time, in clock order.
    """

    def __init__(self, bus, keys, participant: Participant, *, input_timeout_s: float = 10.0):
        self.bus = bus
        self.keys = keys
        self.p = participant
        self.input_timeout_s = input_timeout_s
        self.inbox = Inbox()
        self.stop = threading.Event()
        # a plain lock: `with` on it runs no Python code (a Condition's does), and these
        # run for every message; the condition shares it for the rare waits
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._queue: list[ClockMessage] = []
        self._busy = False
        self._puts: dict[Phase, list] = {}  # per phase: (key, its publisher's put)
        self._ack = None
        self.missing_inputs = 0
        self.failure: str | None = None  # the error a step raised (the process fails)
        self.steps = 0
        self.step_s = 0.0  # wall time inside the participant's step
        self._cpu_joined = 0.0  # process CPU time when the first clock message came
        self.plan = InputPlan(participant.inputs)

    def _wanted(self, msg: ClockMessage) -> dict[str, tuple[int, Phase] | None]:
        return self.plan.wanted(msg.tick, msg.phase, msg.lost)

    def _loose(self, msg: ClockMessage) -> Mapping[str, int]:
        if not msg.loose:
            return NO_LOOSE
        return {k: n for k, n in msg.loose if k in self.p.inputs}

    def _on_clock(self, _key: str, payload: bytes, _att: bytes | None) -> None:
        msg = ClockMessage.decode(payload)
        if not msg.stop and msg.phase not in self.p.phases:
            return
        wanted, loose = self._wanted(msg), self._loose(msg)
        with self._lock:
            fast = (not self._queue and not self._busy and not msg.stop
                    and (msg.mode == Mode.REALTIME or self.inbox.has(wanted, loose)))
            if not fast:
                self._queue.append(msg)
                self._cv.notify_all()
                return
            self._busy = True
        try:
            self._handle(msg, wanted, loose)
        except Exception as exc:  # noqa: BLE001 - on Zenoh's thread: fail the node, loudly
            self._fail(exc)
        finally:
            with self._lock:
                self._busy = False
                if self._queue:  # wake the main thread only when it has work
                    self._cv.notify_all()

    def _fail(self, exc: Exception) -> None:
        """The participant's step raised: log it and stop, so that the process exits with
        an error (the launcher reports ``node_crashed`` with the error's line) instead of
        going silent until its ack times out."""
        log.error("%s: step failed", self.p.name, exc_info=exc)
        self.failure = f"{type(exc).__module__}.{type(exc).__name__}: {exc}"
        self.stop.set()
        with self._lock:
            self._cv.notify_all()

    def _on_master(self, _key: str, alive: bool) -> None:
        if not alive:
            log.warning("the launcher is gone: stopping")
            self.stop.set()
            with self._lock:
                self._cv.notify_all()

    def _next_queued(self) -> ClockMessage | None:
        with self._lock:
            while (not self._queue or self._busy) and not self.stop.is_set():
                self._cv.wait(0.2)
            if self.stop.is_set() or not self._queue:
                return None
            self._busy = True
            return self._queue.pop(0)

    def _handle(self, msg: ClockMessage, wanted: Mapping[str, tuple[int, Phase] | None],
                loose: Mapping[str, int]) -> None:
        lockstep = msg.mode == Mode.LOCKSTEP
        inputs, absent = self.inbox.take(wanted, self.input_timeout_s, lockstep, self.stop,
                                         loose)
        if absent:
            self.missing_inputs += len(absent)
            log.error("tick %d %s: inputs never arrived: %s", msg.tick, msg.phase.name,
                      ", ".join(absent))
        if self.steps == 0:
            self._cpu_joined = time.process_time()
        started = time.perf_counter()
        outputs = self.p.step(msg.tick, msg.phase, msg.t_s, inputs)
        took = time.perf_counter() - started
        self.step_s += took
        step_us = min(2**32 - 1, usec(took))
        stamp = encode_stamp(msg.tick, msg.phase)
        for key, put in self._puts[msg.phase]:
            put(outputs.get(key, b""), stamp)
        self._ack.put(encode_ack(msg.tick, msg.phase, step_us))
        self.steps += 1

    def install_signal_handlers(self) -> None:
        stop_on_signals(self.stop)

    def join(self) -> None:
        """Declare the publishers and subscriptions, then the liveliness token."""
        self._puts = {phase: [(key, self.bus.publisher(key).put)
                              for key in self.p.outputs.get(phase, ())] for phase in Phase}
        self._ack = self.bus.publisher(self.keys.ack(self.p.name))
        for key in self.p.inputs:  # Inbox.add is short and never blocks: on Zenoh's thread
            self.bus.subscribe(key, self.inbox.add, direct=True)
        for phase in self.p.phases:  # its phases only (the stop comes on every phase's key)
            self.bus.subscribe(self.keys.clock_phase(phase.name), self._on_clock)
        # no orphans: when the launcher's token goes, so do we
        self.bus.subscribe_liveliness(self.keys.alive(MASTER_NODE), self._on_master)
        # the token goes last: once the master sees it, our subscriptions are known
        self.bus.declare_token(self.keys.alive(self.p.name))

    def run(self) -> int:
        """Serve clock messages until the stop message or a signal; returns an exit code."""
        self.join()
        log.info("%s joined", self.p.name)
        while not self.stop.is_set():
            msg = self._next_queued()
            if msg is None:
                continue
            try:
                if msg.stop:
                    log.info("stop at tick %d after %d steps: %.3f s in steps, %.3f s of "
                             "process CPU since the first (%.3f s before it); peak RSS %.1f MB",
                             msg.tick, self.steps, self.step_s,
                             time.process_time() - self._cpu_joined, self._cpu_joined,
                             peak_rss_mb())
                    self.stop.set()
                    break
                self._handle(msg, self._wanted(msg), self._loose(msg))
            except Exception as exc:  # noqa: BLE001 - the same as on the callback path
                self._fail(exc)
            finally:
                with self._lock:
                    self._busy = False
                    self._cv.notify_all()
        return 0 if self.failure is None else 1


def serve(scn, keys, bus, participant: Participant, *, signals: bool = True) -> int:
    """Run ``participant`` under a `NodeShell` on an open bus (Zenoh, or the in-memory one in
    tests) until the stop message or a signal; returns the exit code."""
    shell = NodeShell(bus, keys, participant, input_timeout_s=scn.run.ack_timeout_s)
    if signals:
        shell.install_signal_handlers()
    return shell.run()


def peak_rss_mb() -> float:
    """This process's peak resident set (Linux reports ru_maxrss in KiB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


LOG_FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"  # every node's log


def stop_on_signals(stop: threading.Event, what: str = "stopping",
                    level: int = logging.INFO) -> dict:
    """SIGTERM and SIGINT set ``stop`` (and say so in the log at ``level``): how every
    process ends cleanly. Returns the handlers they replaced (for `stopping_on_signals`)."""
    def handler(signum, _frame):
        log.log(level, "signal %d: %s", signum, what)
        stop.set()

    return {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}


@contextlib.contextmanager
def stopping_on_signals(stop: threading.Event, what: str = "stopping",
                        level: int = logging.INFO):
    """`stop_on_signals` for a stretch of code, then the handlers from before again: for
    commands that may run inside another program (the CLI called from a test), which must
    not be left deaf to its own SIGTERM."""
    previous = stop_on_signals(stop, what, level)
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def process_start(scenario_path: str, bus_json: str):
    """What every node process does first (the lockstep nodes' `node_main` and the Rerun
    recorder's): log to stderr, read the resolved scenario and the bus configuration.
    Returns (scenario, `comms.bus.BusConfig`, `comms.keys.Keys`)."""
    import sys

    from comms.bus import BusConfig
    from comms.keys import Keys
    from comms.scenario import load_scenario

    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format=LOG_FORMAT)
    scn = load_scenario(scenario_path)
    cfg = BusConfig.from_json(bus_json)
    return scn, cfg, Keys(cfg.prefix)


def node_main(scenario_path: str, bus_json: str, build, after=None) -> int:
    """The body of every lockstep node process: `process_start`, then ``build(scenario,
    keys)`` under a `NodeShell` on the Zenoh bus until stopped (as `serve` does on any bus).

    ``after(participant)``, if given, runs once the bus is closed (a last log line). A step
    that raised ends the process with exit 1 and the error as the log's last line.
    """
    from comms.bus import ZenohBus

    scn, cfg, keys = process_start(scenario_path, bus_json)
    participant = build(scn, keys)
    with ZenohBus(cfg) as bus:
        shell = NodeShell(bus, keys, participant, input_timeout_s=scn.run.ack_timeout_s)
        shell.install_signal_handlers()
        code = shell.run()
    if after is not None:
        after(participant)
    if shell.failure is not None:  # the log's last line: what the launcher reports
        log.error("%s", shell.failure)
    return code
