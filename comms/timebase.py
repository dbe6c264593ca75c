"""Where durations meet the step size: onboard windows, horizons and discounts are written
in seconds (or per second) and turned into ticks here, in one place.

At the built-ins' dt of 0.1 s every conversion gives the integer it replaced
(a 2 s window is 20 samples; a discount of 0.9 per 100 ms is 0.9 a step), so a
scenario at 0.1 s behaves as before, and at 0.5 or 1 s the same durations hold.
"""

from __future__ import annotations

import functools
import math


def ticks_in(duration_s: float, dt_s: float, minimum: int = 1) -> int:
    """``duration_s`` as a whole number of ticks of ``dt_s`` (at least ``minimum``)."""
    return max(minimum, int(round(duration_s / dt_s)))


def per_step(factor: float, per_s: float, dt_s: float) -> float:
    """A factor that applies per ``per_s`` seconds (a discount), as the factor of one step:
    ``factor ** (dt_s / per_s)`` (exactly ``factor`` when dt_s == per_s)."""
    return factor ** (dt_s / per_s)


def tick_at(t_s: float, dt_s: float) -> int:
    """The tick nearest the sim time ``t_s`` (a stamp, an event's time, a run's length)."""
    return int(round(t_s / dt_s))


def first_tick_from(t_s: float, dt_s: float) -> int:
    """The first tick at or after ``t_s`` (a script action at ``t_s`` acts before it; a time
    within 1e-9 ticks of a tick is that tick)."""
    return int(math.ceil(t_s / dt_s - 1e-9))


@functools.lru_cache(maxsize=64)
def interval_ticks(rate_hz: float, dt_s: float) -> int:
    """Ticks between samples of a stream at ``rate_hz`` (at least one); 0 when disabled."""
    if rate_hz <= 0.0:
        return 0
    return max(1, int(round(1.0 / (rate_hz * dt_s))))
