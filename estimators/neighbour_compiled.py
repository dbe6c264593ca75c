"""All of one companion's neighbour filters in one compiled step: the IMM of
`estimators.neighbour`, for every neighbour at once (issue 17).

`NeighbourUkf.step` is the reference: one neighbour, its modes and MPCM points
in one numpy batch. Most of its cost is numpy's per-call overhead on 5 x 5
matrices (about 150 calls a step), not arithmetic. `step_all` packs each
filter's bank (mode probabilities, means, covariances), its transition matrix,
MPCM points, process noise and this step's measurements into a few arrays and
runs `_steps`, compiled by numba, which does for every filter what the
reference does, in the same order:

1. the IMM mixing and each mode's initial condition (`estimators.imm`);
2. the sigma points of each mode (filterpy's Julier points, as
   `estimators.ukf.batch_sigma_points`: x, x + row k of the Cholesky factor,
   x - row k), flown through the unicycle (`comms.geometry.unicycle_step_one`)
   for K, S and every MPCM point of J, the headings unwrapped around each
   branch's first point;
3. the unscented transform of every branch (filterpy's linear fast path, as
   `estimators.ukf.batch_unscented_transform`), then, with a measurement, the
   update of every branch (`NeighbourUkf._update`) on GPS and/or RSSI
   (`estimators.rssi_model.link_geometry_one`, `comms.radio.gain_one`: the
   filter's own, possibly learned, model);
4. mode J's reduction under the posterior weights, the mode posterior and the
   output moment match (the end of `NeighbourUkf.step`).

The same operations on the same numbers, so the estimates and covariances are
the reference's to rounding (the reference's Cholesky, inverse and determinant
are LAPACK's; the kernel's are `comms.smallmat`'s, in a fixed order, so its
results do not depend on the BLAS kernel the machine picks): the replay test
(`tests/scenarios/test_batched_companion.py`) compares every estimate,
covariance and mode probability to 1e-9. numba caches the compiled kernel beside
this file; the fork server calls `warm_up`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numba
import numpy as np

from comms import smallmat
from comms.angles import wrap_angle_one
from comms.geometry import unicycle_step_one
from comms.radio import gain_one
from estimators.neighbour import (
    DIM,
    OMEGA,
    PHI,
    J,
    K,
    ManeuverPrior,
    NeighbourUkf,
    RssiMeasurement,
    StepResult,
    V,
    maneuver_grid,
    stacked_grids,
    transition_matrix,
)
from estimators.rssi_model import link_geometry_one


def step_all(filters: Sequence[NeighbourUkf], gps: Sequence[tuple[float, float] | None],
             rssi: Sequence[RssiMeasurement | None],
             priors: Sequence[ManeuverPrior | None]) -> list[StepResult]:
    """``[f.step(g, r, p) for f, g, r, p in zip(filters, gps, rssi, priors)]``, compiled."""
    n_f = len(filters)
    if n_f == 0:
        return []
    f0 = filters[0]
    # one call needs one step size and one antenna pattern (each filter's model may differ)
    patterns = {f.rssi_model.pattern for f in filters if f.rssi_model is not None}
    if len(patterns) > 1 or any(f.dt_s != f0.dt_s for f in filters):
        return [f.step(g, r, p) for f, g, r, p in zip(filters, gps, rssi, priors, strict=True)]
    plans = []
    for f, g, r, prior in zip(filters, gps, rssi, priors, strict=True):
        prior = f.prior if prior is None else prior
        p_switch = 0.0 if prior.static else prior.switch_probability(f.dt_s)
        plans.append((g is not None and f.mode in ("gps", "fusion"),
                      r is not None and f.mode in ("rssi", "fusion"), p_switch,
                      maneuver_grid(prior) if p_switch > 0.0 else None))
    grid, n_grid = stacked_grids([mg for *_, mg in plans])
    flags = np.zeros((n_f, 2), dtype=np.int64)  # GPS used, RSSI used
    # GPS x, y and its variance; RSSI z, own x, y, antenna heading, dz; the filter's RSSI
    # model (`RssiModel.scalars`): shift, G_max, G_min, peer gain, free-space offset, sigma
    meas = np.zeros((n_f, 14))
    for i, (f, g, r, (use_gps, use_rssi, _p, _grid)) in enumerate(
            zip(filters, gps, rssi, plans, strict=True)):
        flags[i] = use_gps, use_rssi
        if use_gps:
            meas[i, 0:3] = g[0], g[1], f.r_gps
        if use_rssi:
            meas[i, 3:8] = r.rssi_dbm, r.own_xy[0], r.own_xy[1], r.own_antenna_rad, r.dz_m
            meas[i, 8:14] = f.rssi_model.scalars()
            meas[i, 13] = f.rssi_sigma_db
    pattern = next(iter(patterns), None)
    # np.array of equal-shaped arrays is np.stack's array, at a third of its cost
    mu, means, covs = _steps(
        np.array([f.mu for f in filters]), np.array([f.means for f in filters]),
        np.array([f.covs for f in filters]),
        np.array([transition_matrix(p, f.r_settle) for f, (_, _, p, _) in
                  zip(filters, plans, strict=True)]),
        grid, n_grid, np.array([(f.q_keep, f.q_jump) for f in filters]), flags, meas,
        f0.points.Wm, f0.points.Wc, float(f0.points.kappa), f0.dt_s,
        0 if pattern is None else pattern.elements,
        0.0 if pattern is None else math.pi * pattern.spacing_wavelengths,
        1.0 if pattern is None else pattern.boresight_factor)
    out = []
    for i, (f, (use_gps, use_rssi, _p, _g)) in enumerate(zip(filters, plans, strict=True)):
        f.mu, f.means, f.covs = mu[i].copy(), means[i, :3].copy(), covs[i, :3].copy()
        f.x, f.P = means[i, 3].copy(), covs[i, 3].copy()
        f.last = StepResult(f.x.copy(), f.P.copy(), float(f.mu[J]), f.means[K].copy(),
                            use_gps, use_rssi)
        out.append(f.last)
    return out


# ----------------------------------------------------------------------------- compiled
@numba.njit(cache=True)
def sigma_points_into(x, p, kappa: float, out) -> None:
    """The Julier points of N(x, p) into ``out`` (2L+1, L), as `estimators.ukf.batch_sigma_points`
    (compiled; the own-state filter uses it too)."""
    n = len(x)
    lower = smallmat.cholesky((n + kappa) * p)
    for i in range(n):
        out[0, i] = x[i]
    for k in range(n):
        for i in range(n):
            out[1 + k, i] = x[i] + lower[i, k]
            out[1 + n + k, i] = x[i] - lower[i, k]


@numba.njit(cache=True)
def _transform(sig, wm, wc, noise, x, p) -> None:
    """The unscented transform's linear fast path: x = Wm . sig, p = y^T diag(Wc) y + noise."""
    n_k, n = sig.shape
    for i in range(n):
        acc = 0.0
        for k in range(n_k):
            acc += wm[k] * sig[k, i]
        x[i] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n_k):
                acc += (sig[k, i] - x[i]) * (wc[k] * (sig[k, j] - x[j]))
            p[i, j] = acc + noise[i, j]


@numba.njit(cache=True)
def _moment_match(means, covs, weights, count: int, x, p) -> None:
    """`imm.moment_match` of the first ``count`` Gaussians, the heading unwrapped around the
    first mean's (left unwrapped, as there)."""
    n = means.shape[1]
    ref = means[0, PHI]
    m = means[:count].copy()
    for b in range(count):
        m[b, PHI] = ref + wrap_angle_one(m[b, PHI] - ref)
    for i in range(n):
        acc = 0.0
        for b in range(count):
            acc += weights[b] * m[b, i]
        x[i] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for b in range(count):
                acc += weights[b] * covs[b, i, j]
            spread = 0.0
            for b in range(count):
                spread += weights[b] * (m[b, i] - x[i]) * (m[b, j] - x[j])
            p[i, j] = acc + spread


@numba.njit(cache=True)
def _update(sig, x, p, flags, meas, wm, wc, elements, pi_spacing, boresight):
    """`NeighbourUkf._update` of one branch from its sigma points; x and p in place; log L."""
    n_k, n = sig.shape
    use_gps, use_rssi = flags[0], flags[1]
    m = 2 * use_gps + use_rssi
    zs = np.empty((n_k, m))
    z = np.empty(m)
    r = np.zeros((m, m))
    if use_gps:
        z[0], z[1] = meas[0], meas[1]
        r[0, 0] = r[1, 1] = meas[2]
        for k in range(n_k):
            zs[k, 0], zs[k, 1] = sig[k, 0], sig[k, 1]
    if use_rssi:
        z[m - 1] = meas[3]
        r[m - 1, m - 1] = meas[13] ** 2
        for k in range(n_k):
            optimum, base = link_geometry_one(sig[k, 0] - meas[4], sig[k, 1] - meas[5],
                                              meas[7], meas[8], meas[12], meas[11])
            zs[k, m - 1] = base + gain_one(optimum - meas[6], meas[9], meas[10], elements,
                                           pi_spacing, boresight)
    zp = np.zeros(m)
    for k in range(n_k):
        for a in range(m):
            zp[a] += wm[k] * zs[k, a]
    s = np.zeros((m, m))
    pxz = np.zeros((n, m))
    for k in range(n_k):
        for a in range(m):
            da = zs[k, a] - zp[a]
            for b in range(m):
                s[a, b] += wc[k] * da * (zs[k, b] - zp[b])
            for i in range(n):
                pxz[i, a] += wc[k] * (sig[k, i] - x[i]) * da
    s += r
    low = smallmat.cholesky(s)
    s_inv = smallmat.cho_inverse(low)
    gain = smallmat.matmul(pxz, s_inv)
    y = z - zp
    x += smallmat.matvec(gain, y)
    p -= smallmat.matmul_bt(smallmat.matmul(gain, s), gain)
    return -0.5 * (smallmat.dot(y, smallmat.matvec(s_inv, y))
                   + smallmat.logdet_from_cholesky(low) + m * math.log(2.0 * math.pi))


@numba.njit(cache=True)
def _steps(mu_in, means_in, covs_in, trans, grids, n_grids, noise, flags, meas, wm, wc, kappa,
           dt, elements, pi_spacing, boresight):
    """`NeighbourUkf.step` for every filter. Returns the mode probabilities (F, 3) and the
    modes' means and covariances (F, 4, ...), the fourth being the output."""
    n_f, n = means_in.shape[0], means_in.shape[2]
    n_k = len(wm)
    mu_out = np.empty((n_f, 3))
    m_out, p_out = np.empty((n_f, 4, n)), np.empty((n_f, 4, n, n))
    x0, p0 = np.empty((3, n)), np.empty((3, n, n))
    n_bmax = 2 + grids.shape[2]
    sig = np.empty((3, n_k, n))
    moved = np.empty((n_bmax, n_k, n))
    bx, bp = np.empty((n_bmax, n)), np.empty((n_bmax, n, n))
    log_lik = np.zeros(n_bmax)
    sig2 = np.empty((n_k, n))
    for f in range(n_f):
        mu, t = mu_in[f], trans[f]
        # 1. mixing (imm.mixing, imm.mix)
        cbar = np.zeros(3)
        for j in range(3):
            for i in range(3):
                cbar[j] += mu[i] * t[i, j]
        omega = np.zeros((3, 3))
        for j in range(3):
            if cbar[j] > 0.0:
                for i in range(3):
                    omega[i, j] = t[i, j] * mu[i] / cbar[j]
            else:
                omega[j, j] = 1.0
        for j in range(3):
            _moment_match(means_in[f], covs_in[f], omega[:, j].copy(), 3, x0[j], p0[j])
        # 2. sigma points, flown: K, S, then J at every MPCM point
        for j in range(3):
            sigma_points_into(x0[j], p0[j], kappa, sig[j])
        jumps = n_grids[f] > 0
        n_b = 2 + n_grids[f] if jumps else 2
        for b in range(n_b):
            src = sig[min(b, 2)]
            for k in range(n_k):
                for i in range(n):
                    moved[b, k, i] = src[k, i]
                if b >= 2:
                    moved[b, k, V] = grids[f, 0, b - 2]
                    moved[b, k, OMEGA] = grids[f, 0, b - 2] * grids[f, 1, b - 2]
                moved[b, k, 0], moved[b, k, 1], moved[b, k, PHI] = unicycle_step_one(
                    moved[b, k, 0], moved[b, k, 1], moved[b, k, PHI], moved[b, k, V],
                    moved[b, k, OMEGA], dt)
            ref = moved[b, 0, PHI]
            for k in range(n_k):
                moved[b, k, PHI] = ref + wrap_angle_one(moved[b, k, PHI] - ref)
        # 3. unscented transform and update of every branch
        for b in range(n_b):
            _transform(moved[b], wm, wc, noise[f, 0 if b < 2 else 1], bx[b], bp[b])
            log_lik[b] = 0.0
            if flags[f, 0] or flags[f, 1]:
                sigma_points_into(bx[b], bp[b], kappa, sig2)
                log_lik[b] = _update(sig2, bx[b], bp[b], flags[f], meas[f], wm, wc, elements,
                                     pi_spacing, boresight)
        # 4. the modes, the posterior and the output
        mode_m, mode_p, mode_lik = np.empty((3, n)), np.empty((3, n, n)), np.zeros(3)
        for b in range(2):
            mode_m[b] = bx[b]
            mode_p[b] = bp[b]
            mode_lik[b] = log_lik[b]
        if jumps:
            n_g = n_grids[f]
            top = log_lik[2:n_b].max()
            lik = np.empty(n_g)
            for g in range(n_g):
                lik[g] = grids[f, 2, g] * math.exp(log_lik[2 + g] - top)
            total = lik.sum()
            _moment_match(bx[2:n_b], bp[2:n_b], lik / total, n_g, mode_m[J], mode_p[J])
            mode_lik[J] = top + math.log(total)
        else:
            mode_m[J] = x0[J]
            mode_p[J] = p0[J]
        log_w = np.empty(3)
        for j in range(3):
            log_w[j] = (math.log(cbar[j]) if cbar[j] > 0.0 else -math.inf) + mode_lik[j]
        log_w -= log_w.max()
        w = np.exp(log_w)
        mu_out[f] = w / w.sum()
        for j in range(3):
            mode_m[j, PHI] = wrap_angle_one(mode_m[j, PHI])
            m_out[f, j] = mode_m[j]
            p_out[f, j] = 0.5 * (mode_p[j] + mode_p[j].T)
        _moment_match(m_out[f, :3], p_out[f, :3], mu_out[f], 3, m_out[f, 3], p_out[f, 3])
        m_out[f, 3, PHI] = wrap_angle_one(m_out[f, 3, PHI])
        p_out[f, 3] = 0.5 * (p_out[f, 3] + p_out[f, 3].T)
    return mu_out, m_out, p_out


def warm_up() -> float:
    """Compile (or load from the cache) the kernel on a small problem; the seconds taken."""
    t0 = time.perf_counter()
    x = np.tile(np.array([0.0, 0.0, 0.0, 10.0, 0.0]), (1, 3, 1))
    p = np.tile(np.eye(DIM), (1, 3, 1, 1))
    julier_wm = np.full(2 * DIM + 1, 1.0 / 6.0)
    julier_wm[0] = -2.0 / 3.0
    for flags in ((1, 1), (0, 0)):
        _steps(np.array([[1.0, 0.0, 0.0]]), x, p, np.eye(3)[None], np.full((1, 3, 1), 0.5),
               np.ones(1, dtype=np.int64), np.tile(np.eye(DIM) * 1e-3, (1, 2, 1, 1)),
               np.array([flags], dtype=np.int64),
               np.array([[1.0, 1.0, 1.0, -60.0, 50.0, 0.0, 0.0, 0.0, 0.0, 9.0, -11.0, 9.0,
                          -40.0, 3.0]]), julier_wm, julier_wm, -2.0, 0.1, 4, math.pi * 0.25,
               1.0)
    return time.perf_counter() - t0
