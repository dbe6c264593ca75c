"""Where durations meet the step size: onboard windows, horizons and discounts are written
in seconds (or per second) and turned into ticks here, in one place.

At the built-ins' dt of 0.1 s every conversion gives the integer it replaced
(a 2 s window is 20 samples; a discount of 0.9 per 100 ms is 0.9 a step), so a
scenario at 0.1 s behaves as before, and at 0.5 or 1 s the same durations hold.
"""

from __future__ import annotations


def ticks_in(duration_s: float, dt_s: float, minimum: int = 1) -> int:
    """``duration_s`` as a whole number of ticks of ``dt_s`` (at least ``minimum``)."""
    return max(minimum, int(round(duration_s / dt_s)))


def per_step(factor: float, per_s: float, dt_s: float) -> float:
    """A factor that applies per ``per_s`` seconds (a discount), as the factor of one step:
    ``factor ** (dt_s / per_s)`` (exactly ``factor`` when dt_s == per_s)."""
    return factor ** (dt_s / per_s)
