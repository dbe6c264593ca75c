"""Output files: CSVs and events.jsonl written as the run goes (in the order a sort at the
end would give), and whole files written atomically (temp file, fsync, rename).

Each file has a window: the number of ticks after tick t during which a row
of tick t may still come (0 for truth and plates in lockstep, where a tick's
rows all come as it closes; the recorder's truth history for estimates, which
are judged up to that many ticks back). An `OrderedStream` holds the rows inside
the window and, as each tick closes, writes the rows that are final, sorted by
their first four columns. The file is therefore byte-identical to sorting
every row at the end, memory stays bounded by the window, and a launcher
killed mid-run leaves every final row on disk (each flush reaches the OS; the
close fsyncs). A row that comes after its window (a realtime straggler) is
written when it comes, out of order, never dropped.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any


def format_row(row: tuple) -> str:
    return ",".join(map(repr, row))


class OrderedStream:
    """Items written as they become final, in the order a stable sort at the end gives.

    ``when(item)`` is an item's time (a tick, or seconds); an item is final once it is
    ``window`` older than the last `closed` time. ``key`` orders items, and must order
    them by ``when`` first (both streams' keys start with the time); ``line`` renders
    one. With ``path=None`` items are held to the window and discarded. Thread-safe: the clock
    master reports losses while the recorder thread closes ticks.
    """

    def __init__(self, path: Path | None, header: str, window: float,
                 when: Callable[[Any], float], key: Callable[[Any], Any],
                 line: Callable[[Any], str]) -> None:
        self.window, self.when, self.key, self.line = window, when, key, line
        # the held items by time, each time's in arrival order: a close looks at the times,
        # not at every item held (5,760 estimates at 240 UAVs, three passes a tick)
        self._held: dict[float, list] = {}
        self._lock = threading.Lock()
        self._file = None
        if path is not None:
            self._file = path.open("w")
            self._file.write(header)

    def add(self, item) -> None:
        with self._lock:
            at = self.when(item)
            held = self._held.get(at)
            if held is None:
                self._held[at] = [item]
            else:
                held.append(item)

    def closed(self, now: float) -> None:
        """Write the items of times up to ``now - window``: none can come before them now.
        (Every sort key starts with the time, so the order of the times' lists among
        themselves does not matter: the stable sort gives what one list in arrival order
        would.)"""
        final = now - self.window
        with self._lock:
            times = [t for t in self._held if t <= final]
            if times:
                self._write([i for t in times for i in self._held.pop(t)])

    def _write(self, items: list) -> None:
        if self._file is not None and items:
            items.sort(key=self.key)  # stable: equal keys keep their arrival order
            self._file.write("".join(self.line(i) + "\n" for i in items))
            self._file.flush()

    def close(self) -> None:
        """Write every held item and close the file (idempotent)."""
        with self._lock:
            held, self._held = self._held, {}
            self._write([i for items in held.values() for i in items])
            if self._file is not None:
                os.fsync(self._file.fileno())
                self._file.close()
                self._file = None


def csv_stream(path: Path | None, columns: tuple[str, ...], window: int = 0) -> OrderedStream:
    """A CSV of rows (tick, t_s, ...), sorted by their first four columns."""
    return OrderedStream(path, ",".join(columns) + "\n", window, when=lambda r: r[0],
                         key=lambda r: r[:4], line=format_row)


def events_stream(path: Path | None, window_s: float) -> OrderedStream:
    """``events.jsonl``: events sorted by ``t_s``, same-time events in their order."""
    return OrderedStream(path, "", window_s, when=lambda e: e["t_s"], key=lambda e: e["t_s"],
                         line=lambda e: json.dumps(e, sort_keys=True))


def write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json_atomic(path: Path, data: Any) -> None:
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")
