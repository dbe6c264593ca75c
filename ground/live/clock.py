"""The clock master: runs the phased barrier of `comms.lockstep` over the bus.

Lockstep: for every tick and every phase that has participants, publish the
clock message and wait until each live participant of that phase has acked.
A participant whose process died (liveliness token gone, or the supervisor's
``is_dead``) is dropped at once; one that stays silent for ``ack_timeout_s``
is dropped too. Either way ``on_lost`` is called and the run goes on.

Realtime: the same phases, paced by the wall clock (each phase gets an equal
share of ``dt``); acks that miss their phase are counted as late, not awaited.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from comms.keys import Keys, node_of
from comms.lockstep import MASTER_NODE, ClockMessage, Mode, Phase, decode_acks

log = logging.getLogger(__name__)


@dataclass
class MasterStats:
    ticks: int = 0
    phases: int = 0
    barrier_wait_s: float = 0.0
    late: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    late_ticks: set[int] = field(default_factory=set)  # realtime: ticks with a late ack
    stopped_early: bool = False


class Master:
    def __init__(
        self,
        bus,
        keys: Keys,
        participants: Mapping[str, frozenset[Phase]],
        *,
        dt_s: float,
        ticks: int,
        mode: Mode,
        ack_timeout_s: float,
        on_tick: Callable[[int], None] = lambda tick: None,
        on_started: Callable[[int], None] = lambda tick: None,
        before_tick: Callable[[int], dict[str, int] | None] = lambda tick: None,
        on_lost: Callable[[str, int, str], None] = lambda name, tick, reason: None,
        is_dead: Callable[[str], bool] = lambda name: False,
        dead_reason: Callable[[str], str] = lambda name: "process ended",
        stop: threading.Event | None = None,
    ) -> None:
        self.bus = bus
        self.keys = keys
        self.participants = dict(participants)
        self.dt_s = dt_s
        self.ticks = ticks
        self.mode = mode
        self._realtime = mode == Mode.REALTIME
        self.ack_timeout_s = ack_timeout_s
        self.on_tick = on_tick
        self.on_started = on_started
        self.before_tick = before_tick
        self._t0: float | None = None
        self.on_lost = on_lost
        self.is_dead = is_dead
        self.dead_reason = dead_reason
        self.stop = stop or threading.Event()
        self.lost: list[str] = []
        # a plain lock: `with` on it runs no Python code (a Condition's does), and the ack
        # callback takes it once per participant per phase; the condition shares it
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._acks: dict[tuple[int, int], set[str]] = defaultdict(set)
        self._alive: set[str] = set()
        self._gone: set[str] = set()
        self._last_ack: dict[str, float] = {}
        self._waiting_for: tuple[int, int] | None = None
        self._expected: set[str] = set()
        self.stats = MasterStats()
        self._clock = bus.publisher(keys.clock)
        # each node hears only its phases' clock messages (a delivery costs every node CPU)
        self._clock_phase = {p: bus.publisher(keys.clock_phase(p.name)) for p in Phase}
        bus.subscribe(keys.ack_all, self._on_ack)
        bus.subscribe_liveliness(keys.alive_all, self._on_alive)
        bus.declare_token(keys.alive(MASTER_NODE))

    # ------------------------------------------------------------------ callbacks
    def _on_ack(self, key: str, payload: bytes, _att: bytes | None) -> None:
        ack = decode_acks(node_of(key), payload)  # a node's, or a pod's for its members
        if ack is None:
            return
        key = (ack[0], int(ack[1]))
        with self._lock:
            acked = self._acks[key]
            for name, _ in ack[2]:
                acked.add(name)
                if self._realtime:  # only realtime drops the silent ones by the clock
                    self._last_ack[name] = time.monotonic()
            # wake the master only when the phase it waits for is complete
            if key == self._waiting_for and self._expected <= acked:
                self._cv.notify_all()

    def _on_alive(self, key: str, alive: bool) -> None:
        name = node_of(key)
        with self._lock:
            if alive:
                self._alive.add(name)
            elif name in self._alive:
                self._gone.add(name)
            self._cv.notify_all()

    # ------------------------------------------------------------------ joining
    def joined(self) -> set[str]:
        """The nodes whose liveliness token is seen now: those that hear the clock (a node
        declares its token after its subscriptions)."""
        with self._lock:
            return set(self._alive)

    def wait_joined(self, timeout_s: float, failed: Callable[[], str | None],
                    also: tuple[str, ...] = ()) -> list[str]:
        """Wait until every participant's token (and those named in ``also``) is seen;
        returns the names still missing."""
        deadline = time.monotonic() + timeout_s
        wanted = set(self.participants) | set(also)
        with self._lock:
            while not self.stop.is_set():
                missing = sorted(wanted - self._alive)
                if not missing or time.monotonic() > deadline or failed() is not None:
                    return missing
                self._cv.wait(0.05)
        return sorted(wanted - self._alive)

    # ------------------------------------------------------------------ running
    def _drop(self, name: str, tick: int, reason: str) -> None:
        if name in self.lost:
            return
        self.lost.append(name)
        log.warning("tick %d: %s lost (%s)", tick, name, reason)
        self.on_lost(name, tick, reason)

    def _live(self, phase: Phase) -> list[str]:
        return sorted(n for n, phases in self.participants.items()
                      if phase in phases and n not in self.lost)

    def _publish(self, msg: ClockMessage) -> None:
        payload = msg.encode()
        self._clock.put(payload)
        for phase in (Phase if msg.stop else (msg.phase,)):
            self._clock_phase[phase].put(payload)

    def _wait_phase(self, tick: int, phase: Phase, deadline: float, lockstep: bool) -> None:
        key = (tick, int(phase))
        started = time.monotonic()
        first = True
        with self._lock:
            while True:
                self._waiting_for, self._expected = key, set(self._live(phase))
                waiting = [n for n in self._expected if n not in self._acks[key]]
                if not waiting:
                    break
                for name in waiting:
                    # a process's exit is polled only once a wait has passed: every
                    # participant is still at work when the phase starts
                    if name in self._gone or (not first and self.is_dead(name)):
                        self._drop(name, tick, self.dead_reason(name))
                first = False
                if self.stop.is_set():
                    break
                now = time.monotonic()
                if now >= deadline:
                    for name in [n for n in self._live(phase) if n not in self._acks[key]]:
                        if lockstep:
                            self._drop(name, tick, f"no ack within {self.ack_timeout_s:g} s")
                        else:
                            self.stats.late[name] += 1
                            self.stats.late_ticks.add(tick)
                    break
                self._cv.wait(min(0.05, deadline - now))
            self._acks.pop(key, None)
            self._waiting_for = None
        self.stats.barrier_wait_s += time.monotonic() - started
        self.stats.phases += 1

    def run_tick(self, tick: int) -> bool:
        """Run every phase of one tick; False when ``stop`` was set (the tick is abandoned)."""
        lockstep = self.mode == Mode.LOCKSTEP
        phases = [p for p in Phase if any(p in ph for ph in self.participants.values())]
        if self._t0 is None:
            self._t0 = time.monotonic() - tick * self.dt_s
        t0 = self._t0
        sent = self.before_tick(tick) or {}  # unstamped payloads just sent, per key
        loose = tuple(sorted(sent.items()))
        for i, phase in enumerate(phases):
            if self.stop.is_set():
                self.stats.stopped_early = True
                return False
            self._publish(ClockMessage(tick, phase, tick * self.dt_s, self.mode,
                                       lost=tuple(self.lost), loose=loose))
            if i == 0:
                self.on_started(tick)
            if lockstep:
                deadline = time.monotonic() + self.ack_timeout_s
            else:
                deadline = t0 + (tick + (i + 1) / len(phases)) * self.dt_s
            self._wait_phase(tick, phase, deadline, lockstep)
            if not lockstep:
                self._drop_silent(tick, phase, t0)
        self.on_tick(tick)
        self.stats.ticks = tick + 1
        if not lockstep:
            self.stop.wait(max(0.0, t0 + (tick + 1) * self.dt_s - time.monotonic()))
        return True

    def run(self) -> MasterStats:
        """Run every tick; returns early (``stopped_early``) when ``stop`` is set."""
        for tick in range(self.stats.ticks, self.ticks):
            if not self.run_tick(tick):
                break
        return self.stats

    def _drop_silent(self, tick: int, phase: Phase, t0: float) -> None:
        """In realtime a late node is counted; one silent for ``ack_timeout_s`` is lost."""
        now = time.monotonic()
        for name in self._live(phase):
            if now - self._last_ack.get(name, t0) > self.ack_timeout_s:
                self._drop(name, tick, f"silent for {self.ack_timeout_s:g} s")

    def send_stop(self, tick: int) -> None:
        self._publish(ClockMessage(tick, Phase.SENSE, tick * self.dt_s, self.mode, stop=True,
                                   lost=tuple(self.lost)))
