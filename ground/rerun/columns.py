"""Per-tick Rerun rows, buffered per entity and sent as columns.

Rerun charges a fixed cost per ``log`` call (0.1-0.3 ms measured here, most of
it in the bindings' ``log_arrow_msg``), and a tick of a four-UAV swarm made
about 70 of them: the recorder fell behind the run. `ColumnBatcher` keeps each
entity's rows with their ``tick`` and ``sim_time`` and sends them with
``send_columns`` once every ``flush_s`` of sim time, the entities taking turns
tick by tick: one call per entity per batch, and bigger chunks in the file.
What the file holds is the same rows at the same times; a live viewer sees them
up to ``flush_s`` late.

Why 20 s: rerun-sdk 0.41 keeps about 840 bytes per ``send_columns`` call for the
life of the recording (measured here: Python's heap stays flat while the
process grows, in proportion to the calls, not to the rows). Flushing every 2 s
grew a four-UAV recorder by 2.5 MB per 1,000 ticks, every 10 s by 0.67 MB; at
20 s an hour of swarm_small costs about 12 MB, and the file is a third smaller
than with 2 s batches. With a live viewer (``--viewer``) batches are 1 s.

A row is one tick's batch of instances of one archetype (``Points3D``,
``Scalars``, ...). Components given with one value for several instances (a
colour for every strip) are repeated per instance, since a column partition
applies to every component alike.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from comms.timebase import ticks_in

FLUSH_S = 20.0  # sim seconds per batch when writing a file
FLUSH_LIVE_S = 1.0  # ... when a viewer watches live


def sim_time(ticks: list[int], dt_s: float) -> np.ndarray:
    """The ticks' sim times as nanoseconds, rounded as rerun rounds a float duration in
    seconds (``set_time(duration=)``, or a list given to ``TimeColumn``): one array for the
    bindings instead of a conversion per row."""
    return np.rint(np.asarray(ticks) * dt_s * 1e9).astype("timedelta64[ns]")


def packed(instances: list) -> Any:
    """Instances that are numpy arrays of one 2-D shape (line strips of a fixed number of
    points: beams, ellipses, circles) as one (n, M, 3) array, which rerun converts in one
    call; it converts a list of them one strip at a time: with the rest of a batch's
    conversion, 45 % of the recorder's CPU at 32 UAVs (profiled). Anything else as it is."""
    first = instances[0] if instances else None
    if isinstance(first, np.ndarray) and first.ndim == 2 and all(
            isinstance(v, np.ndarray) and v.shape == first.shape for v in instances):
        return np.stack(instances)
    return instances


class _Columns:
    """One (entity, archetype)'s rows since its last batch, kept as columns: the ticks, the
    instances per row, and each component's instances end to end. Growing lists of numbers,
    tuples and arrays, not a dict and lists per row: at 32 UAVs the rows held for a 20 s
    batch were some 200,000 objects for Python's cyclic collector to walk, and its full
    collections in the recorder came just before late ticks in realtime."""

    __slots__ = ("primary", "ticks", "lengths", "values")

    def __init__(self, primary: str, names) -> None:
        self.primary = primary
        self.ticks: list[int] = []
        self.lengths: list[int] = []
        self.values: dict[str, list] = {n: [] for n in names}


class ColumnBatcher:
    """Rows per (entity, archetype), each sent as one ``send_columns`` every ``flush_ticks``.

    The entities take turns: each is given a slot (tick modulo ``flush_ticks``) when it
    first has a row, and `tick_done` sends the entities of that tick's slot. Sending all
    at once (about 580 entities at 32 UAVs) took the recorder a burst of CPU every 20 s
    of sim, and in realtime the nodes' acks came late for the 2-3 s after it.
    """

    def __init__(self, rr, rec, dt_s: float, flush_s: float = FLUSH_S) -> None:
        self.rr, self.rec, self.dt_s = rr, rec, dt_s
        self.flush_ticks = ticks_in(flush_s, dt_s)
        self._rows: dict[tuple[str, type], _Columns] = {}
        self._slots: dict[int, list[tuple[str, type]]] = defaultdict(list)

    def add(self, entity: str, archetype: type, tick: int, primary: str, **components) -> None:
        """One row: ``components[primary]`` has the row's instances, the others as many or
        one (one value for every instance). The first row names the components."""
        key = (entity, archetype)
        cols = self._rows.get(key)
        if cols is None:
            self._rows[key] = cols = _Columns(primary, components)
            self._slots[len(self._rows) % self.flush_ticks].append(key)
        n = len(components[primary])
        cols.ticks.append(tick)
        cols.lengths.append(n)
        for name, column in cols.values.items():
            value = components[name]
            if name != primary and len(value) == 1 and n != 1:
                column.extend(list(value) * n)  # one value for every instance
            else:
                column.extend(value)

    def tick_done(self, tick: int) -> None:
        """Send the entities whose turn it is (each one every ``flush_ticks`` ticks)."""
        for key in self._slots.get(tick % self.flush_ticks, ()):
            self._send(key)

    def flush(self) -> None:
        """Send every row still held (at the end of a run)."""
        for key in self._rows:
            self._send(key)

    def _send(self, key: tuple[str, type]) -> None:
        cols = self._rows[key]
        if not cols.ticks:
            return
        entity, archetype = key
        rr = self.rr
        indexes = [rr.TimeColumn("tick", sequence=cols.ticks),
                   rr.TimeColumn("sim_time", duration=sim_time(cols.ticks, self.dt_s))]
        self.rec.send_columns(entity, indexes, archetype.columns(
            **{n: packed(v) for n, v in cols.values.items()}).partition(cols.lengths))
        self._rows[key] = _Columns(cols.primary, cols.values)
