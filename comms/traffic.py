"""Sensed traffic: which vehicles each vehicle senses within a range (for ADSB_VEHICLE).

One array computation over every ordered pair instead of a Python loop per
pair (BlueSky keeps N x N matrices the same way): differences wrapped in a
torus airspace (`comms.geometry.pairwise_deltas`), horizontal distance, a mask.
"""

from __future__ import annotations

import numpy as np

from comms.geometry import pairwise_deltas


def sensed_pairs(xy_m: np.ndarray, sense_m: float,
                 box_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Indices (receiver r, sensed s), r != s, with |xy[s] - xy[r]| <= sense_m, ordered by
    r then s (row-major), for positions ``xy_m`` of shape (n, 2)."""
    dx, dy = pairwise_deltas(np.asarray(xy_m, dtype=float).reshape(-1, 2), box_m)
    near = np.hypot(dx, dy) <= sense_m
    np.fill_diagonal(near, False)
    return np.nonzero(near)
