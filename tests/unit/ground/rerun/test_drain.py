import os
import queue
import threading

import pytest

from comms.bus import MemoryQueue
from ground.rerun.drain import Drain, can_idle

WAIT_S = 30.0  # an event's timeout: only a broken drain ever waits this long


class Seen:
    """A handler that records each sample with the scheduling policy it ran under."""

    def __init__(self) -> None:
        self.items: queue.Queue = queue.Queue()

    def __call__(self, key: str, payload: bytes, _att: bytes | None) -> None:
        self.items.put((key, payload, os.sched_getscheduler(0) if can_idle() else None))

    def next(self):
        return self.items.get(timeout=WAIT_S)


def test_every_sample_is_handled_in_its_queue_s_order_before_finish_returns():
    truth, links, seen = MemoryQueue(), MemoryQueue(), Seen()
    drain = Drain(0.1, idle=False, on_failure=lambda: None)
    drain.add(truth, seen)
    drain.add(links, seen)
    drain.start()
    for i in range(50):
        truth.items.append(("truth", b"%d" % i, None))
        links.items.append(("links", b"%d" % i, None))
    drain.work.set()
    drain.finish()
    got = [seen.items.get_nowait() for _ in range(100)]
    assert seen.items.empty()
    for key in ("truth", "links"):
        assert [p for k, p, _ in got if k == key] == [b"%d" % i for i in range(50)]
    assert drain.takeovers == 0 and not drain.failure


@pytest.mark.skipif(not can_idle(), reason="SCHED_IDLE is Linux's")
def test_an_idle_worker_that_falls_behind_hands_over_to_one_at_normal_priority():
    q, seen = MemoryQueue(), Seen()
    drain = Drain(0.1, idle=True, on_failure=lambda: None)  # 5 s: 50 ticks; 1 s: 10

    def logged(key, payload, att):  # as the node's truth handler: the tick it logged
        drain.logged_tick = int(payload)
        seen(key, payload, att)

    drain.add(q, logged)
    drain.start()

    def policy_at(tick: int) -> int:
        """The scheduling policy the sample of ``tick`` was handled under."""
        q.items.append(("k", b"%d" % tick, None))
        drain.work.set()
        _key, payload, policy = seen.next()
        assert payload == b"%d" % tick
        return policy

    assert policy_at(0) == os.SCHED_IDLE
    drain.clock_tick = 50  # 50 ticks behind, at the bound: nothing changes
    drain.supervise()
    assert policy_at(0) == os.SCHED_IDLE and drain.takeovers == 0
    drain.clock_tick = 51  # past it: a worker at normal priority takes over
    drain.supervise()
    assert drain.takeovers == 1
    assert policy_at(0) == os.SCHED_OTHER
    assert policy_at(30) == os.SCHED_OTHER  # 21 behind: it stays up
    assert policy_at(41) == os.SCHED_OTHER  # within a second: it lowers itself after this
    assert policy_at(41) == os.SCHED_IDLE
    drain.hurry()  # the run stopped: the rest at normal priority, and no lowering
    assert drain.takeovers == 2
    assert policy_at(51) == os.SCHED_OTHER
    assert policy_at(51) == os.SCHED_OTHER
    drain.finish()
    assert not drain.failure


def test_a_handler_that_raises_fails_the_drain_and_says_so():
    q, failed = MemoryQueue(), threading.Event()

    def broken(_key, _payload, _att):
        raise ValueError("bad payload")

    drain = Drain(0.1, idle=False, on_failure=failed.set)
    drain.add(q, broken)
    drain.start()
    q.items.append(("k", b"x", None))
    drain.work.set()
    assert failed.wait(WAIT_S)
    drain.finish()
    assert isinstance(drain.failure[0], ValueError)
