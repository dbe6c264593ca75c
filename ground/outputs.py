"""Output files: CSVs written as the run goes (in the order a sort at the end would give),
and whole files written atomically (temp file, fsync, rename).

Each file has a window: the number of ticks after tick t during which a row
of tick t may still come (0 for truth and plates in lockstep, where a tick's
rows all come as it closes; the recorder's truth history for estimates, which
are judged up to that many ticks back). A `CsvStream` holds the rows inside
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
from pathlib import Path
from typing import Any


def format_row(row: tuple) -> str:
    return ",".join(repr(v) for v in row)


class CsvStream:
    """One CSV file (or none, with ``path=None``: rows are counted and discarded)."""

    def __init__(self, path: Path | None, columns: tuple[str, ...], window: int = 0) -> None:
        self.window = window
        self.rows = 0
        self._held: list[tuple] = []
        self._file = None
        if path is not None:
            self._file = path.open("w")
            self._file.write(",".join(columns) + "\n")

    def add(self, row: tuple) -> None:
        self._held.append(row)
        self.rows += 1

    def closed_tick(self, tick: int) -> None:
        """Write the rows of ticks up to ``tick - window``: no row can come before them now."""
        final = tick - self.window
        if self._held and min(r[0] for r in self._held) <= final:
            ready = [r for r in self._held if r[0] <= final]
            self._held = [r for r in self._held if r[0] > final]
            self._write(ready)

    def _write(self, rows: list[tuple]) -> None:
        if self._file is not None and rows:
            rows.sort(key=lambda r: r[:4])
            self._file.write("\n".join(map(format_row, rows)) + "\n")
            self._file.flush()

    def close(self) -> None:
        """Write every held row and close the file (idempotent)."""
        held, self._held = self._held, []
        self._write(held)
        if self._file is not None:
            os.fsync(self._file.fileno())
            self._file.close()
            self._file = None


def write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json_atomic(path: Path, data: Any) -> None:
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


class JsonlStream:
    """``events.jsonl`` written as the run goes, in the order a stable sort by ``t_s`` at the
    end gives: an event is final once it is ``window_s`` older than the last closed tick
    (events come at most a tick behind it; a realtime straggler later than the window is
    written when it comes, out of order, never dropped). Thread-safe: the clock master
    reports losses while the recorder thread closes ticks."""

    def __init__(self, path: Path | None, window_s: float) -> None:
        self.window_s = window_s
        self._held: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._file = path.open("w") if path is not None else None

    def add(self, event: dict[str, Any]) -> None:
        with self._lock:
            self._held.append(event)

    def closed(self, t_s: float) -> None:
        final = t_s - self.window_s
        with self._lock:
            if not any(e["t_s"] <= final for e in self._held):
                return
            ready = [e for e in self._held if e["t_s"] <= final]
            self._held = [e for e in self._held if e["t_s"] > final]
            self._write(ready)

    def _write(self, events: list[dict[str, Any]]) -> None:
        if self._file is not None and events:
            events.sort(key=lambda e: e["t_s"])  # stable: same-time order kept
            self._file.write("".join(json.dumps(e, sort_keys=True) + "\n" for e in events))
            self._file.flush()

    def close(self) -> None:
        with self._lock:
            held, self._held = self._held, []
            self._write(held)
            if self._file is not None:
                os.fsync(self._file.fileno())
                self._file.close()
                self._file = None
