"""The node shell: one `Participant` over a bus, by the rules of `comms.lockstep`.

`NodeShell` takes clock messages and stamped inputs from the bus, steps the
participant, publishes its outputs and acks; `serve` runs one on any open bus
(Zenoh, or the in-memory bus in tests); `comms.process.node_main` is the body of
every node process (``python -m vehicles.node`` and the others).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import threading
import time
from collections.abc import Mapping, Sequence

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
    encode_pod_ack,
    encode_stamp,
)
from comms.member_logs import member_log
from comms.units import usec

log = logging.getLogger(__name__)


class NodeShell:
    """Runs participants over a bus: clock in, inputs in, outputs and acks out.

    One participant is a node process (the default); several are a pod (``[run] pack``):
    one process, one clock wake per phase, one inbox and one ack per phase (naming the
    members it stepped, `comms.lockstep.encode_pod_ack`), each member with its own
    liveliness token, outputs and log (`member_log`). A pod also hears per-member
    signals on ``<prefix>/pod/<pod>/signal`` (a scripted kill or freeze ends or stops
    that member only; `ground.live.pods`) and says which members have ended, and how, on
    ``<prefix>/pod/<pod>/status``. A member whose step raises ends alone (exit 1, the
    error its log's last line); the process ends when no member is left, or at the stop.

    Inputs go into the inbox on Zenoh's receive thread (direct callbacks, see
    `comms.bus.ZenohBus.subscribe`): no Python thread woken per input. Fast path:
    when a clock message arrives and every input it needs is already in the inbox
    (the usual case, since inputs travel the same router link ahead of the clock),
    the step runs right in the clock's subscriber callback, saving a thread
    hand-off per phase. Otherwise the message goes to the main thread, which waits
    for the inputs. One step runs at a time, in clock order.
    """

    def __init__(self, bus, keys, participants: Participant | Sequence[Participant], *,
                 input_timeout_s: float = 10.0, pod: str | None = None):
        self.bus = bus
        self.keys = keys
        members = list(participants) if isinstance(participants, list | tuple) \
            else [participants]
        self.members = {m.name: m for m in members}
        self.pod = pod
        self.name = pod or members[0].name
        self.input_timeout_s = input_timeout_s
        self.inbox = Inbox()
        self.stop = threading.Event()
        # a plain lock: `with` on it runs no Python code (a Condition's does), and these
        # run for every message; the condition shares it for the rare waits
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._queue: list[ClockMessage] = []
        self._busy = False
        self._puts: dict[str, dict[Phase, list]] = {}  # member -> phase -> (key, its put)
        # a member's optional work for its later steps, once a step's outputs and ack are out
        self._between = {m.name: m.between_ticks for m in members
                         if callable(getattr(m, "between_ticks", None))}
        self._ack = None  # the ack publisher (a pod's acks for the members it stepped)
        self._status = None  # a pod's status publisher
        self.ended: dict[str, int] = {}  # member -> its exit code (-SIGKILL: killed, 1: failed)
        self.frozen: set[str] = set()  # members stopped by a signal: never stepped again
        self.missing_inputs = 0
        self.failures: dict[str, str] = {}  # member -> the error its step raised
        self.steps = 0
        self.step_s = 0.0  # wall time inside the participants' steps
        self._cpu_joined = 0.0  # process CPU time when the first clock message came
        self.phases = frozenset().union(*(m.phases for m in members))
        self._plan()

    @property
    def failure(self) -> str | None:
        """The first error a member's step raised (the process then exits 1)."""
        return next(iter(self.failures.values()), None)

    def _plan(self) -> None:
        """The inputs of the members still running, and who acts in each phase."""
        live = [m for n, m in self.members.items() if n not in self.ended]
        inputs = {k: v for m in live for k, v in m.inputs.items()}
        self.inputs = inputs
        self.plan = InputPlan(inputs)
        self.acting = {ph: [m for m in live if ph in m.phases] for ph in Phase}

    def _wanted(self, msg: ClockMessage) -> dict[str, tuple[int, Phase] | None]:
        return self.plan.wanted(msg.tick, msg.phase, msg.lost)

    def _loose(self, msg: ClockMessage) -> Mapping[str, int]:
        if not msg.loose:
            return NO_LOOSE
        return {k: n for k, n in msg.loose if k in self.inputs}

    def _on_clock(self, _key: str, payload: bytes, _att: bytes | None) -> None:
        msg = ClockMessage.decode(payload)
        if not msg.stop and msg.phase not in self.phases:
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
            self._fail(self.name, exc)
        finally:
            with self._lock:
                self._busy = False
                if self._queue:  # wake the main thread only when it has work
                    self._cv.notify_all()

    def _fail(self, name: str, exc: Exception) -> None:
        """A step raised: log it and end that member (the process, for a single node), so
        that it exits with an error (the launcher reports ``node_crashed`` with the
        error's line) instead of going silent until its ack times out. Once stopping (the
        session closing under a step), a failure is the stop's: logged, not counted."""
        if self.stop.is_set():
            log.info("%s: step abandoned at stop (%s: %s)", name, type(exc).__name__, exc)
            return
        log.error("%s: step failed", name, exc_info=exc)
        error = f"{type(exc).__module__}.{type(exc).__name__}: {exc}"
        self.failures[name] = error
        if self.pod is None or name not in self.members:
            self.stop.set()
        else:
            log.error("%s", error)  # the member's log's last line, as a process's would be
            self._end(name, 1)
        with self._lock:
            self._cv.notify_all()

    def _end(self, name: str, code: int) -> None:
        """A pod's member leaves: no more steps, its token withdrawn, its exit said."""
        with self._lock:
            if name in self.ended:
                return
            self.ended[name] = code
            self._plan()
            left = len(self.ended) < len(self.members)
        self._report()  # before the token goes: the launcher reads the exit code it lost
        self.bus.drop_token(self.keys.alive(name))
        if not left:
            self.stop.set()

    def _report(self) -> None:
        if self._status is not None:
            self._status.put(json.dumps({"ended": self.ended,
                                         "frozen": sorted(self.frozen)}).encode())

    def _on_signal(self, _key: str, payload: bytes, _att: bytes | None) -> None:
        """A member's kill or freeze (`ground.live.pods`); anything else is logged."""
        try:
            msg = json.loads(payload)
            name, what = msg["node"], msg["signal"]
        except (ValueError, TypeError, KeyError):
            log.warning("%s: unreadable member signal %r", self.name, payload[:80])
            return
        if name not in self.members or what not in ("kill", "freeze"):
            log.warning("%s: no member signal %r for %r", self.name, what, name)
            return
        with member_log(name):
            log.info("signal %s: %s", what, "stopping" if what == "kill" else "frozen")
        if what == "kill":
            self._end(name, -signal.SIGKILL)
            return
        with self._lock:
            self.frozen.add(name)
        self._report()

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
        stamp = encode_stamp(msg.tick, msg.phase)
        stepped: list[tuple[str, int]] = []  # a pod's members that ack (one ack for all)
        out: list[tuple] = []  # every member's outputs, published together after the steps
        for member in self.acting[msg.phase]:
            name = member.name
            if name in self.frozen or name in self.ended:
                continue
            started = time.perf_counter()
            if self.pod is None:
                outputs = member.step(msg.tick, msg.phase, msg.t_s, inputs)
            else:  # a member's failure is its own: the others go on
                try:
                    with member_log(name):
                        outputs = member.step(msg.tick, msg.phase, msg.t_s, inputs)
                except Exception as exc:  # noqa: BLE001 - reported as its exit, loudly
                    with member_log(name):
                        self._fail(name, exc)
                    continue
            took = time.perf_counter() - started
            self.step_s += took
            out += [(put, outputs.get(key, b"")) for key, put in self._puts[name][msg.phase]]
            stepped.append((name, min(2**32 - 1, usec(took))))
        for put, payload in out:  # in one burst: Zenoh batches what is queued together
            put(payload, stamp)
        if self.pod is None:
            self._ack.put(encode_ack(msg.tick, msg.phase, stepped[0][1]))
        elif stepped:
            self._ack.put(encode_pod_ack(msg.tick, msg.phase, stepped))
        self.steps += 1
        for name, _took in stepped:  # nothing waits on this before the member's next step
            between = self._between.get(name)
            if between is None:
                continue
            if self.pod is None:
                between()
                continue
            try:
                with member_log(name):
                    between()
            except Exception as exc:  # noqa: BLE001 - reported as its exit, as a step's
                with member_log(name):
                    self._fail(name, exc)

    def install_signal_handlers(self) -> None:
        stop_on_signals(self.stop)

    def join(self) -> None:
        """Declare the publishers and subscriptions, then the liveliness tokens."""
        for name, m in self.members.items():
            self._puts[name] = {phase: [(key, self.bus.publisher(key).put)
                                        for key in m.outputs.get(phase, ())] for phase in Phase}
        self._ack = self.bus.publisher(self.keys.ack(self.name))  # a pod's: one for all
        for key in self.inputs:  # Inbox.add is short and never blocks: on Zenoh's thread
            self.bus.subscribe(key, self.inbox.add, direct=True)
        for phase in self.phases:  # its phases only (the stop comes on every phase's key)
            self.bus.subscribe(self.keys.clock_phase(phase.name), self._on_clock)
        if self.pod is not None:
            self._status = self.bus.publisher(self.keys.pod_status(self.pod))
            self.bus.subscribe(self.keys.pod_signal(self.pod), self._on_signal)
        # no orphans: when the launcher's token goes, so do we
        self.bus.subscribe_liveliness(self.keys.alive(MASTER_NODE), self._on_master)
        # the tokens go last: once the master sees one, our subscriptions are known
        for name in self.members:
            self.bus.declare_token(self.keys.alive(name))

    def run(self) -> int:
        """Serve clock messages until the stop message or a signal; returns an exit code."""
        self.join()
        log.info("%s joined", self.name if self.pod is None
                 else f"{self.pod} ({', '.join(self.members)})")
        for name in self.members if self.pod is not None else ():  # in each member's log
            with member_log(name):
                log.info("%s joined, in pod %s (pid %d)", name, self.pod, os.getpid())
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
                self._fail(self.name, exc)
            finally:
                with self._lock:
                    self._busy = False
                    self._cv.notify_all()
        # a pod's member that failed has said so as its own exit (`_report`): the pod's is 1
        # only for a failure of its own
        return 1 if any(self.pod is None or n not in self.members for n in self.failures) \
            else 0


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
