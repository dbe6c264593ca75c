"""The Rerun recorder's worker: queued subscriptions drained into their handlers (`Drain`).

What the recorder logs is queued in Zenoh (`comms.bus.ZenohBus.subscribe_queue`: no
Python callback per sample, so no Zenoh thread waits for the GIL) and one worker thread
at a time takes it, queue by queue in arrival order, and calls each sample's handler.

In realtime the worker runs at ``SCHED_IDLE``: it takes only the CPU that no node of the
tick needs (at N = 64 the recorder costs a sixth of the swarm's CPU, and at equal
priority it took that share from the companions at their deadline), and catches up
whenever a core is idle. On a machine too slow for the run it would fall ever further
behind and hold the backlog in memory, so once it is ``LAG_S`` of sim time behind the
clock a worker at normal priority takes over, and lowers itself again once it is within
``NEAR_S``. Linux does not let an unprivileged thread raise its own priority back
(``SCHED_IDLE`` to ``SCHED_OTHER`` needs ``CAP_SYS_NICE``), so the idle worker is retired
after the sample it is on and the new one is started from the main thread, whose
priority it inherits.
"""

from __future__ import annotations

import logging
import os
import threading
from collections import deque
from collections.abc import Callable

from comms.timebase import ticks_in

log = logging.getLogger(__name__)

BACKLOG_WARN = 10_000  # samples taken in one pass before the first "backlog" warning
LAG_S = 5.0  # realtime: how far (sim time) an idle worker may fall behind the clock
NEAR_S = 1.0  # a worker at normal priority lowers itself again within this of the clock

Handler = Callable[[str, bytes, "bytes | None"], None]


def can_idle() -> bool:
    return hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_IDLE")


class Drain:
    """Queues and their handlers, drained by one worker thread at a time.

    ``clock_tick`` (the latest tick the clock announced) and ``logged_tick`` (the latest
    tick of a sample handled) are set by the caller's handlers; ``supervise`` (from the
    main thread, every fraction of a second) compares them. ``failure`` holds what
    killed a worker (then ``on_failure`` was called)."""

    def __init__(self, dt_s: float, idle: bool, on_failure: Callable[[], None]) -> None:
        self.queues: list[tuple[object, Handler]] = []
        self.idle = idle and can_idle()
        self.lag_ticks, self.near_ticks = ticks_in(LAG_S, dt_s), ticks_in(NEAR_S, dt_s)
        self.clock_tick = self.logged_tick = 0
        self.work = threading.Event()  # set when samples may have come (a clock message)
        self.done = threading.Event()
        self.failure: list[BaseException] = []
        self.takeovers = 0
        self._on_failure = on_failure
        self._pending: deque = deque()  # taken from the queues, not yet handled
        self._lowered = False  # the running worker is at SCHED_IDLE
        self._hurried = False  # the run has stopped: no more SCHED_IDLE
        self._retire = threading.Event()
        self._thread: threading.Thread | None = None

    def add(self, queue, handler: Handler) -> None:
        self.queues.append((queue, handler))

    def start(self, lowered: bool | None = None) -> None:
        """A worker, at SCHED_IDLE if ``lowered`` (default: in realtime)."""
        self._retire = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(self._retire, self.idle if lowered is None else lowered),
            name="rerun-worker", daemon=True)
        self._thread.start()

    @property
    def behind_ticks(self) -> int:
        return self.clock_tick - self.logged_tick

    def supervise(self) -> None:
        """A worker at normal priority in place of an idle one that fell ``LAG_S`` behind."""
        if self._lowered and self.behind_ticks > self.lag_ticks and not self.failure:
            log.warning("recording %d ticks behind the clock: logging at normal priority "
                        "until it is within %g s", self.behind_ticks, NEAR_S)
            self._take_over()

    def hurry(self) -> None:
        """From now on at normal priority (the run has stopped: nothing to yield to)."""
        self._hurried = True
        if self._lowered and not self.failure:
            self._take_over()

    def finish(self) -> None:
        """Handle everything queued, then end the worker."""
        self.hurry()
        self.done.set()
        self.work.set()
        if self._thread is not None:
            self._thread.join()

    def _take_over(self) -> None:
        self._retire.set()
        self.work.set()
        if self._thread is not None:
            self._thread.join()  # the idle worker ends after the sample it is on
        self.takeovers += 1
        self.start(lowered=False)

    def _lower(self) -> None:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))  # this thread only
        self._lowered = True

    def _fill(self) -> int:
        taken = 0
        for queue, handler in self.queues:
            batch = queue.drain()
            taken += len(batch)
            self._pending.extend((handler, *sample) for sample in batch)
        return taken

    def _run(self, retire: threading.Event, lowered: bool) -> None:
        self._lowered = False
        warned_at = BACKLOG_WARN
        try:
            if lowered:
                self._lower()
            while not retire.is_set():
                if not self._pending:
                    taken = self._fill()
                    if taken >= warned_at:
                        log.warning("backlog: %d samples in one pass (recording behind the "
                                    "run)", taken)
                        warned_at *= 2
                    if not taken:
                        if self.done.is_set():
                            return
                        self.work.wait(0.2)
                        self.work.clear()
                    continue
                handler, key, payload, att = self._pending.popleft()
                handler(key, payload, att)
                if self.idle and not self._lowered and not self._hurried \
                        and self.behind_ticks <= self.near_ticks:
                    self._lower()
        except BaseException as exc:  # the run must fail loudly, not lose the rest silently
            log.exception("recorder worker died")
            self.failure.append(exc)
            self._on_failure()
