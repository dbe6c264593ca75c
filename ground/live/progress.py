"""A live progress line: sim time, wall time and real-time factor.

On a terminal it redraws one line; elsewhere (CI, logs) it prints a line at
each tenth of the run, so captured output stays short.
"""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, ticks: int, dt_s: float, enabled: bool = True, stream=None) -> None:
        self.ticks = ticks
        self.dt_s = dt_s
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and self.stream.isatty()
        self.t0 = time.monotonic()
        self._last_draw = 0.0
        self._last_decile = -1

    def start(self) -> None:
        self.t0 = time.monotonic()

    def line(self, done: int) -> str:
        wall = time.monotonic() - self.t0
        sim = done * self.dt_s
        rtf = sim / wall if wall > 0 else 0.0
        frac = done / self.ticks if self.ticks else 1.0
        bar = "#" * int(frac * 30)
        return (f"[{bar:<30}] sim {sim:7.1f}/{self.ticks * self.dt_s:.1f} s  "
                f"wall {wall:6.1f} s  RTF {rtf:6.1f}x")

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        if self.tty:
            now = time.monotonic()
            if now - self._last_draw >= 0.2 or done == self.ticks:
                self.stream.write("\r" + self.line(done))
                self.stream.flush()
                self._last_draw = now
            return
        decile = int(10 * done / self.ticks) if self.ticks else 10
        if decile != self._last_decile:
            self._last_decile = decile
            self.stream.write(self.line(done) + "\n")
            self.stream.flush()

    def waiting(self, what: str, waited_s: float, limit_s: float) -> None:
        """A line while the run waits to start (an agent to join), so a silent wait is never
        mistaken for a hang; printed even without a terminal, every call."""
        if self.enabled:
            self.stream.write(f"waiting for {what}: {waited_s:.0f} s of {limit_s:g} s\n")
            self.stream.flush()

    def finish(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
