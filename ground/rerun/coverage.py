"""Which ticks a recording holds: the Rerun recorder's own check before it confirms a run.

The recorder marks each tick whose truth (per vehicle) and link table it logged. At the
stop it knows the ticks run and the nodes lost; `Coverage.missing` then names every
gap of a vehicle still in the run and of the link table (while the channel runs), as
tick ranges. A recording with a gap is a failed run: the recorder logs the line and
exits 1, and the launcher fails the run with it (``node_crashed``, node ``recorder``).
"""

from __future__ import annotations

import numpy as np

from comms.keys import COMMS_NODE, vehicle_node


def ranges(ticks: np.ndarray) -> str:
    """Sorted tick numbers as ``3-7, 12, 40-41``."""
    if len(ticks) == 0:
        return ""
    breaks = np.flatnonzero(np.diff(ticks) > 1)
    starts = np.concatenate(([ticks[0]], ticks[breaks + 1]))
    ends = np.concatenate((ticks[breaks], [ticks[-1]]))
    return ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in zip(starts, ends, strict=True))


class Coverage:
    def __init__(self, sysids: tuple[int, ...], ticks: int, links: bool) -> None:
        self.truth = {s: np.zeros(ticks, dtype=bool) for s in sysids}
        self.links = np.zeros(ticks, dtype=bool) if links else None

    def mark_truth(self, sysid: int, tick: int) -> None:
        seen = self.truth.get(sysid)
        if seen is not None and 0 <= tick < len(seen):
            seen[tick] = True

    def mark_links(self, tick: int) -> None:
        if self.links is not None and 0 <= tick < len(self.links):
            self.links[tick] = True

    def has_tick(self, tick: int, lost: set[str]) -> bool:
        """Whether ``tick``'s truth of every vehicle still in the run and its link table
        (while the channel runs) are logged: what the recorder waits for after the stop.
        Each key's samples come in order, but the keys in no order among themselves."""
        links = self.links is None or COMMS_NODE in lost or self.links[tick]
        return bool(links) and all(seen[tick] for sysid, seen in self.truth.items()
                                   if vehicle_node(sysid) not in lost)

    def missing(self, ticks_run: int, lost: set[str]) -> list[str]:
        """One line per gap in ticks 0..ticks_run-1 (lost nodes' records are not judged)."""
        out = []
        for sysid, seen in sorted(self.truth.items()):
            if vehicle_node(sysid) in lost:
                continue
            gap = np.flatnonzero(~seen[:ticks_run])
            if len(gap):
                out.append(f"vehicle {sysid}'s truth at ticks {ranges(gap)}")
        if self.links is not None and COMMS_NODE not in lost:
            gap = np.flatnonzero(~self.links[:ticks_run])
            if len(gap):
                out.append(f"the link table at ticks {ranges(gap)}")
        return out
