"""The MPCM policy iteration of `controllers.pointing` for all of a companion's antennas in
one compiled call (issue 17).

`PointingController.step` is the reference: one antenna, its candidate
policies in one vectorised numpy evaluation, up to 8 evaluations a step. Its
cost is numpy's per-call overhead on arrays of a few thousand numbers (about
400 calls a step), not arithmetic. `step_all` packs each antenna's inputs (its
neighbour belief and MPCM points, its learned model, its warm start) into a few
arrays and runs everything between the reference's first and last lines in
`_iterate`, one function compiled by numba: the neighbour's paths, the link
geometry, the best heading, the slew start, the evaluations and the
improvement sweeps. The nominal heading and the command stay the controller's
own methods.

The compiled code is the reference's loops on scalars; the formulas are written
once, as plain functions in their homes (`comms.angles.wrap_angle_one`,
`comms.radio.gain_one`, `estimators.rssi_model.link_geometry_one`,
`controllers.pointing.fly_into`; numba's ``register_jitable``: plain Python when
called from Python), each tested against its array form. So the policies, values
and headings are the reference's to rounding: the replay test
(`tests/scenarios/test_batched_companion.py`) compares them to 1e-9.
One saving beyond the calls: a candidate differs from the current policy in one
step l, so its expected RSSI before l is the current policy's (kept, not
recomputed).

numba compiles the kernel once and caches it beside this file
(``__pycache__``; numba does not see a change in a function it inlined from another
file: ``make clean`` drops the caches); the fork server calls `warm_up` before it forks, so every
companion of a run starts with the compiled code (``benchmarks/bench_companion.py``
prints the compile and cache-load times).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numba
import numpy as np

from comms.angles import wrap_angle_one
from comms.radio import gain_one
from controllers.pointing import (
    NeighbourBelief,
    OwnPath,
    PointingController,
    fly_into,
    improvement,
)
from estimators.neighbour import maneuver_grid, stacked_grids
from estimators.rssi_model import RssiModel, link_geometry_one


def step_all(ctrls: Sequence[PointingController], actual: Sequence[float], own: OwnPath,
             beliefs: Sequence[NeighbourBelief], models: Sequence[RssiModel],
             dithers: Sequence[float], dz_m: Sequence[float]) -> list[float]:
    """``[c.step(a, own, b, m, d, z) for ...]`` in one compiled call; the headings."""
    if not _stackable(ctrls, models):
        return [c.step(a, own, b, m, d, z) for c, a, b, m, d, z
                in zip(ctrls, actual, beliefs, models, dithers, dz_m, strict=True)]
    c0, m0 = ctrls[0], models[0]
    n, dt, turn = c0.horizon, c0.dt, own.turn_rate_rps
    p_switch = [b.prior.switch_probability(dt) for b in beliefs]
    # switched paths only where the neighbour can switch (as `PointingController.scenarios`)
    grid, n_grid = stacked_grids([None if p == 0.0 or b.prior.static else maneuver_grid(b.prior)
                                  for b, p in zip(beliefs, p_switch, strict=True)])
    theta0 = np.array([c.nominal_heading(a) for c, a in zip(ctrls, actual, strict=True)])
    for c, d in zip(ctrls, dithers, strict=True):
        c.dither = d
    params = np.array([m.scalars()[:5] + (z, p)
                       for m, z, p in zip(models, dz_m, p_switch, strict=True)])
    u, value, sweeps = _iterate(
        np.array([own.xy[0], own.xy[1], own.heading_rad, own.speed_mps, turn]),
        np.array([b.state for b in beliefs], dtype=float),
        np.array([b.lag_steps for b in beliefs], dtype=np.int64), grid, n_grid, params,
        theta0, np.array([np.concatenate([c.policy[1:], c.policy[-1:]]) for c in ctrls]),
        m0.pattern.elements, math.pi * m0.pattern.spacing_wavelengths,
        m0.pattern.boresight_factor, c0.discount ** np.arange(n), dt, c0.rate_max,
        c0.max_sweeps)
    out = []
    for i, c in enumerate(ctrls):
        c.sweeps = int(sweeps[i])
        out.append(c.command(u[i].copy(), float(value[i]), actual[i], float(theta0[i]), turn,
                             dithers[i]))
    return out


def _stackable(ctrls: Sequence[PointingController], models: Sequence[RssiModel]) -> bool:
    """Whether the antennas share the horizon, rates and pattern that one call needs."""
    c0, m0 = ctrls[0], models[0]
    return all((c.horizon, c.dt, c.rate_max, c.discount, c.max_sweeps)
               == (c0.horizon, c0.dt, c0.rate_max, c0.discount, c0.max_sweeps)
               for c in ctrls) and all(m.pattern == m0.pattern for m in models)


# ----------------------------------------------------------------------------- compiled


@numba.njit(cache=True)
def _scenarios(own_xy, nb, lag: int, p_switch: float, n_grid: int, grid, params, dt: float,
               paths, optimum, base, weights, best) -> int:
    """`PointingController.scenarios` (the neighbour's part), the link geometry
    (`RssiModel.link_geometry`) and the best heading of one antenna, into the scratch
    arrays; the number of branches."""
    n = own_xy.shape[0]
    shift, peer_gain, offset, dz = params[0], params[3], params[4], params[5]
    x, y, phi, v, w = nb[0], nb[1], nb[2], nb[3], nb[4]
    fly_into(paths[0], x, y, phi, v, w, lag, dt)
    for g in range(n_grid):
        fly_into(paths[1 + g], x, y, phi, grid[0, g], grid[0, g] * grid[1, g], lag, dt)
    for step in range(n):
        still = (1.0 - p_switch) ** float(step + 1 + lag)
        if n_grid == 0:
            weights[0, step] = still / still
        else:
            weights[0, step] = still
            for g in range(n_grid):
                weights[1 + g, step] = (1.0 - still) * grid[2, g]
    n_b = 1 + n_grid
    for step in range(n):
        mx = my = 0.0
        for b in range(n_b):
            optimum[b, step], base[b, step] = link_geometry_one(
                paths[b, step, 0] - own_xy[step, 0], paths[b, step, 1] - own_xy[step, 1], dz,
                shift, offset, peer_gain)
            mx += paths[b, step, 0] * weights[b, step]
            my += paths[b, step, 1] * weights[b, step]
        best[step] = math.atan2(my - own_xy[step, 1], mx - own_xy[step, 0]) + shift
    return n_b


@numba.njit(cache=True)
def _expected(policy, start: int, theta0: float, cum_start: float, n_b: int, optimum, base,
              weights, g_max: float, g_min: float, elements: int, pi_spacing: float,
              boresight: float, turn: float, dt: float, out) -> None:
    """Expected RSSI ``out[n]`` of ``policy`` for the steps n >= start (`PointingController.
    _values` before the discount), the plan's turn before ``start`` being ``cum_start``."""
    cum = cum_start
    for step in range(start, len(policy)):
        cum += (policy[step] + turn) * dt
        theta = theta0 + cum
        e = 0.0
        for b in range(n_b):
            e += (base[b, step] + gain_one(optimum[b, step] - theta, g_max, g_min, elements,
                                        pi_spacing, boresight)) * weights[b, step]
        out[step] = e


@numba.njit(cache=True)
def _discounted(e, disc) -> float:
    v = 0.0
    for step in range(len(disc)):
        v += e[step] * disc[step]
    return v


@numba.njit(cache=True)
def _iterate(own, nbs, lags, grids, n_grids, params, theta0, u0, elements, pi_spacing,
             boresight, disc, dt, rate, max_sweeps):
    """`PointingController.step` between its first and last lines for every antenna: the
    policies kept, their values and the sweeps run."""
    n_a, n = u0.shape
    n_c, turn = 7, own[4]
    n_bmax = 1 + grids.shape[2]
    own_xy = np.empty((n, 2))
    fly_into(own_xy, own[0], own[1], own[2], own[3], own[4], 0, dt)
    paths = np.empty((n_bmax, n, 2))
    optimum, base = np.empty((n_bmax, n)), np.empty((n_bmax, n))
    weights, best = np.empty((n_bmax, n)), np.empty(n)
    u_out, v_out = np.empty((n_a, n)), np.empty(n_a)
    sweeps_out = np.zeros(n_a, dtype=np.int64)
    e_u, e_c, cum_u = np.empty(n), np.empty(n), np.empty(n + 1)
    cands, tried = np.empty((n, n_c)), np.empty((n, n_c))
    slew = np.empty(n)
    for a in range(n_a):
        n_b = _scenarios(own_xy, nbs[a], lags[a], params[a, 6], n_grids[a], grids[a],
                         params[a], dt, paths, optimum, base, weights, best)
        g_max, g_min, t0 = params[a, 1], params[a, 2], theta0[a]
        # the warm start, and the slew onto each step's best heading (`_slew`)
        u = u0[a].copy()
        _expected(u, 0, t0, 0.0, n_b, optimum, base, weights, g_max, g_min, elements,
                  pi_spacing, boresight, turn, dt, e_u)
        value = _discounted(e_u, disc)
        theta = t0
        for step in range(n):
            slew[step] = min(rate, max(-rate, wrap_angle_one(best[step] - theta) / dt - turn))
            theta += (slew[step] + turn) * dt
        _expected(slew, 0, t0, 0.0, n_b, optimum, base, weights, g_max, g_min, elements,
                  pi_spacing, boresight, turn, dt, e_c)
        v_slew = _discounted(e_c, disc)
        if v_slew > value:
            u[:] = slew
            value = v_slew
        sweeps = 0
        while sweeps < max_sweeps:
            sweeps += 1
            _expected(u, 0, t0, 0.0, n_b, optimum, base, weights, g_max, g_min, elements,
                      pi_spacing, boresight, turn, dt, e_u)
            cum_u[0] = 0.0
            for step in range(n):
                cum_u[step + 1] = cum_u[step] + (u[step] + turn) * dt
            for step in range(n):  # the candidates of `PointingController.step`
                track = wrap_angle_one(best[step] - (t0 + cum_u[step])) / dt - turn
                row = (u[step], -rate, rate, 0.0, u[step] + 0.25 * rate,
                       u[step] - 0.25 * rate, track)
                for k in range(n_c):
                    cands[step, k] = min(max(row[k], -rate), rate)
            # each single-step change: before its step its expected RSSI is u's. A candidate
            # equal to u's own step is u (its value, to the bit: the same sums), and one equal
            # to an earlier candidate has its value: neither is evaluated again
            v_u = _discounted(e_u, disc)
            for step in range(n):
                e_c[:step] = e_u[:step]
                held = u[step]
                for k in range(n_c):
                    c = cands[step, k]
                    same = -1
                    for j in range(k):
                        if cands[step, j] == c:
                            same = j
                            break
                    if same >= 0:
                        tried[step, k] = tried[step, same]
                    elif c == held:
                        tried[step, k] = v_u
                    else:
                        u[step] = c
                        _expected(u, step, t0, cum_u[step], n_b, optimum, base, weights,
                                  g_max, g_min, elements, pi_spacing, boresight, turn, dt, e_c)
                        tried[step, k] = _discounted(e_c, disc)
                        u[step] = held
            combined = np.empty(n)
            for step in range(n):
                combined[step] = cands[step, np.argmax(tried[step])]
            _expected(combined, 0, t0, 0.0, n_b, optimum, base, weights, g_max, g_min,
                      elements, pi_spacing, boresight, turn, dt, e_c)
            candidate, v_new = improvement(u, cands, tried, combined,
                                           _discounted(e_c, disc))
            if v_new <= value + 1e-9:
                break
            u, value = candidate, v_new
        u_out[a] = u
        v_out[a] = value
        sweeps_out[a] = sweeps
    return u_out, v_out, sweeps_out


def warm_up() -> float:
    """Compile (or load from the cache) the kernel on a small problem; the seconds taken."""
    t0 = time.perf_counter()
    n = 3
    _iterate(np.array([0.0, 0.0, 0.0, 10.0, 0.0]), np.array([[100.0, 0.0, 0.0, 10.0, 0.0]]),
             np.ones(1, dtype=np.int64), np.full((1, 3, 1), 0.5), np.ones(1, dtype=np.int64),
             np.array([[0.0, 10.0, -10.0, 10.0, -40.0, 0.0, 0.1]]), np.zeros(1),
             np.zeros((1, n)), 4, math.pi * 0.25, 1.0, np.ones(n), 0.1, 1.0, 3)
    return time.perf_counter() - t0
