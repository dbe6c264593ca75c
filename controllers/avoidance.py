"""Sense-and-avoid protocols of docs/models.md section 7, vectorised over fleets.

While every other UAV is beyond the sensing distance d_o a UAV follows its
mobility model. When some j is within d_o and i is to the *left* of j (the
wrapped x difference ``x_j - x_i`` is positive), i reacts to the nearest such
intruder; the right-hand vehicle keeps its course (right of way):

* ``stop``: i hovers this step;
* ``turn``: i flies 90 degrees to the left of the bearing to the intruder;
* ``reverse``: i flies straight away from it (bearing + 180 degrees).

Exact ties in x are broken by a tiny jitter drawn from the generator passed
in, so at least one UAV of a tied pair moves (no deadlock).

`decide` works on a batch of fleets at once: positions shaped ``(R, N, 2)``;
onboard, a companion calls it with a fleet of one (itself) plus the traffic
it sensed and takes its own row. Only positions go in: no truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comms.angles import wrap_angle
from comms.geometry import pairs_of, pairwise_deltas

PROTOCOLS = ("none", "stop", "turn", "reverse")
FOLLOW, STOP, STEER = 0, 1, 2
TIE_JITTER_M = 1e-9


@dataclass(frozen=True)
class Decision:
    action: np.ndarray  # (R, N): FOLLOW, STOP or STEER
    heading_rad: np.ndarray  # (R, N): heading to fly when STEER (ENU, CCW from East)
    intruder: np.ndarray  # (R, N): index of the intruder reacted to, -1 if none


def stop_actions(pairs: tuple[np.ndarray, np.ndarray], n: int, sense_m: float,
                 rng: np.random.Generator, active: np.ndarray | None = None,
                 d2: np.ndarray | None = None) -> np.ndarray:
    """Which UAVs stop, from pair deltas only: O(pairs) where `decide` is O(N^2).

    The same rule, the same tie jitter (drawn from ``rng`` exactly when `decide`
    draws it), so both give the same actions; without the intruder's index.
    ``d2``: the squared pair distances, when the caller has them.
    """
    px, py = pairs
    r = px.shape[0]
    i, j = pairs_of(n)
    if np.any(px == 0.0):
        ties = px == 0.0
        jitter = rng.uniform(-TIE_JITTER_M, TIE_JITTER_M, size=(r, n))
        px = px + (jitter[:, j] - jitter[:, i]) * ties
    near = (px * px + py * py if d2 is None else d2) <= sense_m * sense_m
    if active is not None:
        near &= active[:, i] & active[:, j]
    left_yields = (near & (px > 0.0)).astype(np.float32)  # i is left of j: i stops
    right_yields = (near & (px < 0.0)).astype(np.float32)  # j is left of i: j stops
    incidence = np.eye(n, dtype=np.float32)
    return (left_yields @ incidence[i] + right_yields @ incidence[j]) > 0


def decide(protocol: str, pos_m: np.ndarray, sense_m: float, box_m: float | None,
           rng: np.random.Generator, active: np.ndarray | None = None,
           deltas: tuple[np.ndarray, np.ndarray] | None = None) -> Decision:
    """The protocol's action for every UAV of every fleet. ``pos_m``: (R, N, 2).

    ``active`` (R, N) masks UAVs that take part (absent ones neither act nor count);
    ``deltas`` are `pairwise` of ``pos_m`` when the caller has them already.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol: expected one of {', '.join(PROTOCOLS)}, found {protocol!r}")
    r, n, _ = pos_m.shape
    none = Decision(np.zeros((r, n), dtype=int), np.zeros((r, n)), np.full((r, n), -1))
    if protocol == "none" or n < 2:
        return none
    dx, dy = deltas if deltas is not None else pairwise_deltas(pos_m, box_m)  # [r, i, j]: j - i
    diag = np.arange(n)
    if np.count_nonzero(dx == 0.0) > r * n:  # exact ties besides the diagonal: jitter them
        ties = dx == 0.0
        ties[:, diag, diag] = False
        jitter = rng.uniform(-TIE_JITTER_M, TIE_JITTER_M, size=(r, n))
        dx = dx + (jitter[:, None, :] - jitter[:, :, None]) * ties
    d2 = dx * dx + dy * dy
    to_right = (d2 <= sense_m * sense_m) & (dx > 0.0)  # j is near and to the right: i yields
    to_right[:, diag, diag] = False
    if active is not None:
        to_right &= active[:, :, None] & active[:, None, :]
    acts = to_right.any(axis=2)
    j = np.argmin(np.where(to_right, d2, np.inf), axis=2)
    if protocol == "stop":
        return Decision(np.where(acts, STOP, FOLLOW), np.zeros((r, n)), np.where(acts, j, -1))
    jj = j[..., None]
    bearing = np.arctan2(np.take_along_axis(dy, jj, axis=2)[..., 0],
                         np.take_along_axis(dx, jj, axis=2)[..., 0])
    offset = math.pi / 2.0 if protocol == "turn" else math.pi
    heading = wrap_angle(bearing + offset)
    return Decision(np.where(acts, STEER, FOLLOW), np.where(acts, heading, 0.0),
                    np.where(acts, j, -1))
