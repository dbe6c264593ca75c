"""The airspace engine: random-direction fleets on a torus under a sense-and-avoid protocol.

Vectorised over R independent replicas of an N-UAV fleet at once (arrays
``(R, N, 2)``), with the same protocol code the companions run
(`controllers.avoidance.decide`). Per step (length 1 s, so speeds are metres
per step as in docs/models.md section 7): every UAV whose travel time is up draws
a new heading ``~ U[0, 2 pi)``; the protocol decides from the current
positions; everybody moves and wraps; then the step is scored: a collision
step is one with at least one pair at distance <= d_c.

The collision probability is the fraction of collision steps; its 95 %
interval comes from batch means (steps are correlated: each replica's run is
cut into batches, and the batch means are treated as independent), with a
Student-t quantile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from comms.geometry import pair_deltas
from controllers.avoidance import STEER, STOP, decide, stop_actions


@dataclass(frozen=True)
class AirspaceParams:
    box_m: float = 20.0
    speed_mps: float = 1.0
    sense_m: float = 2.0
    collide_m: float = 1.0
    steps: int = 200_000  # scored fleet-steps in total, shared among the replicas
    travel_steps: int = 1
    steps_per_replica: int = 4000  # each replica: burn-in, then this many scored steps
    burn_in: int = 1000  # steps before scoring (the protocols change the stationary law)
    batches: int = 10  # per replica
    seed: int = 1

    @property
    def replicas(self) -> int:
        return max(1, self.steps // self.steps_per_replica)


@dataclass
class AirspaceResult:
    protocol: str
    vehicles: int
    collision_probability: float
    ci95: tuple[float, float]
    collision_steps: int
    steps: int
    distance_hist: np.ndarray  # pair distances, counts per bin
    distance_edges: np.ndarray
    node_hist: np.ndarray = field(repr=False, default=None)  # positions, counts per cell
    replica_means: np.ndarray = field(repr=False, default=None)  # one estimate per replica

    def density_ratio(self, inner: tuple[float, float], outer: tuple[float, float]) -> float:
        """Relative-position density (per unit area) in an annulus ``inner`` over ``outer``."""
        def density(lo, hi):
            e = self.distance_edges
            sel = (e[:-1] >= lo) & (e[1:] <= hi)
            area = math.pi * (e[1:][sel] ** 2 - e[:-1][sel] ** 2).sum()
            return self.distance_hist[sel].sum() / area

        return density(*inner) / density(*outer)


def batch_ci95(indicator: np.ndarray, batches: int) -> tuple[float, tuple[float, float]]:
    """Mean and batch-means 95 % interval of an (R, K) indicator array."""
    r, k = indicator.shape
    size = k // batches
    means = indicator[:, : size * batches].reshape(r, batches, size).mean(axis=2).ravel()
    mean = float(indicator.mean())
    if len(means) < 2:
        return mean, (mean, mean)
    half = stats.t.ppf(0.975, len(means) - 1) * means.std(ddof=1) / math.sqrt(len(means))
    return mean, (max(0.0, mean - half), min(1.0, mean + half))


def simulate(protocol: str, n: int, p: AirspaceParams, *, distance_bins: int = 200,
             node_bins: int = 10) -> AirspaceResult:
    key = (n, ("none", "stop", "turn", "reverse").index(protocol))
    rng = np.random.default_rng(np.random.SeedSequence(p.seed, spawn_key=key))
    r = p.replicas
    k = min(p.steps, p.steps_per_replica) if p.steps >= p.steps_per_replica else p.steps
    b = p.box_m
    # float32 state: positions resolve to ~10 um in a 100 m box, far below any distance
    # this engine scores, and every array pass costs half as much as in float64
    pos = rng.uniform(0.0, b, size=(r, n, 2)).astype(np.float32)
    heading = np.zeros((r, n), dtype=np.float32)
    left = np.zeros((r, n), dtype=int)
    hits = np.zeros((r, k), dtype=bool)
    width = (b / math.sqrt(2)) / distance_bins
    dist_hist = np.zeros(distance_bins + 1)
    node_hist = np.zeros((node_bins, node_bins))
    pairs = pair_deltas(pos, b)
    d2 = pairs[0] * pairs[0] + pairs[1] * pairs[1]
    for step in range(-p.burn_in, k):
        draw = rng.random((r, n), dtype=np.float32) * np.float32(2 * math.pi)
        if p.travel_steps == 1:  # a new heading every step
            heading = draw
        else:
            redraw = left <= 0
            heading = np.where(redraw, draw, heading)
            left = np.where(redraw, p.travel_steps, left) - 1
        if protocol == "none":
            fly, speed = heading, p.speed_mps
        elif protocol == "stop":  # the same rule on pairs only (see stop_actions)
            fly = heading
            stops = stop_actions(pairs, n, p.sense_m, rng, d2=d2)
            speed = np.where(stops, np.float32(0.0), np.float32(p.speed_mps))
        else:
            dec = decide(protocol, pos, p.sense_m, b, rng)
            fly = np.where(dec.action == STEER, dec.heading_rad, heading)
            speed = np.where(dec.action == STOP, 0.0, p.speed_mps).astype(np.float32)
        fly32 = fly.astype(np.float32, copy=False)  # float32 trig is ~5x faster here
        speed32 = np.float32(speed) if np.isscalar(speed) else speed
        pos[..., 0] += np.cos(fly32) * speed32
        pos[..., 1] += np.sin(fly32) * speed32
        pos -= np.float32(b) * np.floor(pos / np.float32(b))  # wrap into [0, B)
        pairs = pair_deltas(pos, b)
        d2 = pairs[0] * pairs[0] + pairs[1] * pairs[1]  # also the next step's decision input
        if step < 0:
            continue
        d = np.sqrt(d2)
        hits[:, step] = (d <= p.collide_m).any(axis=1)
        dist_hist += np.bincount(np.minimum((d / width).astype(int), distance_bins).ravel(),
                                 minlength=distance_bins + 1)
        if step % 10 == 0:
            node_hist += np.histogram2d(pos[..., 0].ravel(), pos[..., 1].ravel(),
                                        bins=node_bins, range=[[0, b], [0, b]])[0]
    edges = np.linspace(0.0, width * distance_bins, distance_bins + 1)
    mean, ci = batch_ci95(hits, min(p.batches, k))
    return AirspaceResult(protocol, n, mean, ci, int(hits.sum()), r * k, dist_hist[:-1], edges,
                          node_hist, hits.mean(axis=1))
