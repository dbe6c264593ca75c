"""The RSSI learners' excitation schedule (docs/models.md 6.1, slots): when each UAV's
antennas dither, and for how long. A neighbour that dithers at the same time corrupts the
fit, so the UAVs of a link take turns: `dither_slots` colours the link graph, and each
slot lasts one `dither_period`."""

from __future__ import annotations


def dither_period(dt_s: float) -> float:
    """The dither's period, which is also a slot's length: 2 s, so that a network's slots
    all take a turn early (acda_network5's three within 6 s: at 4 s its third slot came
    at 8-12 s and its antennas pointed 15 deg off until then); at least 8 ticks, so the
    sine has points to sweep (at 4 ticks a tick of 0.5 s samples it at 0, +A, 0, -A; at
    dt 1 s a 2 s period would sample it at its zeros only); at most 4 s, what the step-
    size issue measured at dt 0.5 and 1 s."""
    return min(4.0, max(2.0, 8.0 * dt_s))


def dither_slots(sysids, links) -> tuple[dict[int, int], int]:
    """Each UAV's dither slot and the number of slots: a greedy colouring of the link
    graph in sysid order, so that no two UAVs with a link between them dither at once
    (UAVs without one may: neither sees the other's antenna)."""
    near: dict[int, set[int]] = {s: set() for s in sysids}
    for a, b in links:
        near[a].add(b)
        near[b].add(a)
    slot: dict[int, int] = {}
    for s in sorted(sysids):
        taken = {slot[p] for p in near[s] if p in slot}
        slot[s] = next(k for k in range(len(sysids)) if k not in taken)
    return slot, max(slot.values(), default=0) + 1
