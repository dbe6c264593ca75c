"""vehicles.failsafe: hold once a ground station that was there goes silent, and only then."""

from __future__ import annotations

from vehicles.failsafe import GcsFailsafe


def test_it_triggers_once_after_the_timeout_and_a_heartbeat_clears_it():
    f = GcsFailsafe(timeout_s=1.0, hold=True)
    assert not any(f.step(t / 10, False) for t in range(30))  # no ground station yet: never
    assert not f.step(3.0, True)
    fired = [t for t in range(31, 60) if f.step(t / 10, False)]
    assert fired == [41] and f.active  # 1.1 s after the last heartbeat, once
    assert not f.step(6.0, True) and not f.active  # it came back
    assert not GcsFailsafe(1.0, hold=False).step(0.0, True)


def test_without_hold_it_never_triggers():
    f = GcsFailsafe(timeout_s=0.5, hold=False)
    f.step(0.0, True)
    assert not any(f.step(t / 10, False) for t in range(1, 50))
