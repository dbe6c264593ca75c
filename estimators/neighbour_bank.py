"""All of one companion's neighbour filters in one step: the IMM of `estimators.neighbour`,
batched over the neighbours (issue 17).

`NeighbourUkf.step` is the reference: one neighbour, its modes and MPCM
points already in one batch. A companion with F neighbours called it F
times, and most of its cost is numpy's per-call overhead on small arrays, not
arithmetic. `step_all` runs the same recursion for F filters at once:

* filters are grouped by the shape of their step (which measurements arrive,
  whether the maneuver can switch, the number of MPCM points); a group's
  modes, branches and sigma points are stacked on a leading axis;
* the sigma points, the dynamics, the unscented transform and the update of
  the whole group are one call each (`estimators.ukf`'s batched functions,
  the update's algebra is `estimators.neighbour.kalman_update` with a
  measurement per branch);
* the measurement function stays each filter's own (`NeighbourUkf._measure`:
  every antenna has its own learned RSSI model), and so do the 3 x 3 mode
  mixing, the reduction of mode J (`jump_mode`) and the step's end
  (`NeighbourUkf.conclude`), which are cheaper per filter than stacked.

The same operations on the same numbers, in the same order per element, so
the results equal the reference's to rounding: the replay test
(`tests/unit/controllers/test_batched_companion.py`) compares every estimate
and covariance to 1e-9 on recorded companion inputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimators import imm
from estimators.neighbour import (
    DIM,
    OMEGA,
    PHI,
    J,
    ManeuverPrior,
    NeighbourUkf,
    RssiMeasurement,
    StepResult,
    V,
    jump_mode,
    kalman_update,
    maneuver_grid,
    transition_matrix,
    unwrap_headings,
)
from estimators.ukf import batch_sigma_points, batch_unscented_transform, unicycle


def step_all(filters: Sequence[NeighbourUkf], gps: Sequence[tuple[float, float] | None],
             rssi: Sequence[RssiMeasurement | None],
             priors: Sequence[ManeuverPrior | None]) -> list[StepResult]:
    """``[f.step(g, r, p) for f, g, r, p in zip(filters, gps, rssi, priors)]``, batched."""
    groups: dict[tuple, list[int]] = {}
    plans = []
    for i, f in enumerate(filters):
        prior = f.prior if priors[i] is None else priors[i]
        use_gps = gps[i] is not None and f.mode in ("gps", "fusion")
        use_rssi = rssi[i] is not None and f.mode in ("rssi", "fusion")
        p_switch = 0.0 if prior.static else prior.switch_probability(f.dt_s)
        n_points = len(maneuver_grid(prior).weights) if p_switch > 0.0 else 0
        plans.append((prior, use_gps, use_rssi, p_switch))
        key = (use_gps, use_rssi, n_points, f.dt_s, len(f.points.Wm))
        groups.setdefault(key, []).append(i)
    results: list[StepResult | None] = [None] * len(filters)
    for (use_gps, use_rssi, n_points, _dt, _k), members in groups.items():
        out = _step_group([filters[i] for i in members], [gps[i] for i in members],
                          [rssi[i] for i in members], [plans[i] for i in members],
                          use_gps, use_rssi, n_points)
        for i, res in zip(members, out, strict=True):
            results[i] = res
    return results  # type: ignore[return-value]


def _step_group(fs: list[NeighbourUkf], gps, rssi, plans, use_gps: bool, use_rssi: bool,
                n_points: int) -> list[StepResult]:
    """`NeighbourUkf.step` for filters whose steps have the same shape, stacked."""
    n_f, f0 = len(fs), fs[0]
    pts, dt = f0.points, f0.dt_s
    n_sig = len(pts.Wm)
    mixed = [imm.mixing(f.mu, transition_matrix(plan[3], f.r_settle))
             for f, plan in zip(fs, plans, strict=True)]
    x0 = np.empty((n_f, 3, DIM))
    p0 = np.empty((n_f, 3, DIM, DIM))
    for i, (f, (_cbar, omega)) in enumerate(zip(fs, mixed, strict=True)):
        x0[i], p0[i] = imm.mix(f.means, f.covs, omega, PHI)
    jumps = n_points > 0
    sig = batch_sigma_points(pts, x0.reshape(-1, DIM), p0.reshape(-1, DIM, DIM)) \
        .reshape(n_f, 3, n_sig, DIM)
    if jumps:
        grids = [maneuver_grid(plan[0]) for plan in plans]
        v = np.stack([g.points[:, 0] for g in grids])  # (F, G)
        w = v * np.stack([g.points[:, 1] for g in grids])
        grid_weights = np.stack([g.weights for g in grids])
        branches = np.concatenate([sig[:, :2], np.repeat(sig[:, 2:], n_points, axis=1)], axis=1)
        branches[:, 2:, :, V] = v[:, :, None]
        branches[:, 2:, :, OMEGA] = w[:, :, None]
    else:
        branches = sig[:, :2]
    moved = unicycle(branches, branches[..., V], branches[..., OMEGA], dt)
    unwrap_headings(moved, moved[..., :1, PHI])
    n_b = moved.shape[1]
    noise = np.empty((n_f, n_b, DIM, DIM))
    for i, f in enumerate(fs):
        noise[i, :2] = f.q_keep
        noise[i, 2:] = f.q_jump
    means, covs = batch_unscented_transform(moved.reshape(-1, n_sig, DIM), pts.Wm, pts.Wc,
                                            noise.reshape(-1, DIM, DIM))
    log_lik = np.zeros((n_f, n_b))
    if use_gps or use_rssi:
        sig = batch_sigma_points(pts, means, covs).reshape(n_f, n_b * n_sig, DIM)
        zs = np.stack([f._measure(s, use_gps, r if use_rssi else None)
                       for f, s, r in zip(fs, sig, rssi, strict=True)])
        z = np.array([([g[0], g[1]] if use_gps else []) + ([r.rssi_dbm] if use_rssi else [])
                      for g, r in zip(gps, rssi, strict=True)])
        r_noise = np.stack([np.diag([f.r_gps] * (2 * use_gps)
                                    + ([f.rssi_model.sigma_db**2] if use_rssi else []))
                            for f in fs])
        per_branch = np.repeat(np.arange(n_f), n_b)
        means, covs, log_lik = kalman_update(
            pts, sig.reshape(-1, n_sig, DIM), means, covs,
            zs.reshape(n_f * n_b, n_sig, -1), z[per_branch], r_noise[per_branch])
        log_lik = log_lik.reshape(n_f, n_b)
    means = means.reshape(n_f, n_b, DIM)
    covs = covs.reshape(n_f, n_b, DIM, DIM)
    out = []
    for i, f in enumerate(fs):
        mode_means, mode_covs = np.empty((3, DIM)), np.empty((3, DIM, DIM))
        mode_means[:2], mode_covs[:2] = means[i, :2], covs[i, :2]
        mode_lik = np.zeros(3)
        mode_lik[:2] = log_lik[i, :2]
        if jumps:
            mode_means[J], mode_covs[J], mode_lik[J] = jump_mode(
                means[i, 2:], covs[i, 2:], log_lik[i, 2:], grid_weights[i])
        else:  # nothing jumps: J is unreachable and keeps the mixed estimate
            mode_means[J], mode_covs[J] = x0[i, J], p0[i, J]
        out.append(f.conclude(mixed[i][0], mode_means, mode_covs, mode_lik, use_gps, use_rssi))
    return out
