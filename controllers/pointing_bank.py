"""The MPCM policy iteration of `controllers.pointing` for all of a companion's antennas at
once (issue 17).

`PointingController.step` is the reference: one antenna, all its candidate
policies in one vectorised evaluation, up to 8 evaluations a step. With A
antennas that is A times the same dozen numpy calls on arrays of a few
thousand numbers, and the calls, not the arithmetic, are most of the cost.
`step_all` stacks the antennas on a leading axis:

* every antenna's scenarios (its neighbour's kept and switched paths; the own
  path is one for all) are padded to the same number of branches, the padding
  with weight 0, which adds exactly 0 to every expectation;
* the evaluation of a set of policies is one call for all antennas: the pattern
  (`comms.radio.Pattern`) takes each antenna's learned G_max and G_min as
  arrays, and each antenna's shift is in its geometry (`RssiModel.link_geometry`);
* the improvement sweeps run in lockstep; an antenna whose policy stopped
  improving keeps it while the others go on (the reference's ``break``).

The candidates, the slew start and the command are the controller's own
methods, so the per-antenna arithmetic is the reference's; the replay test
(`tests/unit/controllers/test_batched_companion.py`) compares the headings,
policies and values to 1e-9.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from comms.angles import wrap_angle
from controllers.pointing import NeighbourBelief, OwnPath, PointingController
from estimators.rssi_model import RssiModel


def step_all(ctrls: Sequence[PointingController], actual: Sequence[float], own: OwnPath,
             beliefs: Sequence[NeighbourBelief], models: Sequence[RssiModel],
             dithers: Sequence[float], dz_m: Sequence[float]) -> list[float]:
    """``[c.step(a, own, b, m, d, z) for ...]``, batched; the headings to reach."""
    if len(ctrls) < 2 or not _stackable(ctrls, models):
        return [c.step(a, own, b, m, d, z) for c, a, b, m, d, z
                in zip(ctrls, actual, beliefs, models, dithers, dz_m, strict=True)]
    c0 = ctrls[0]
    n_a, n, dt, turn = len(ctrls), c0.horizon, c0.dt, own.turn_rate_rps
    theta0 = np.array([wrap_angle(a - c.dither) for a, c in zip(actual, ctrls, strict=True)])
    for c, d in zip(ctrls, dithers, strict=True):
        c.dither = d
    own_xy = c0.own_positions(own)
    scen = [c.neighbour_scenarios(b) for c, b in zip(ctrls, beliefs, strict=True)]
    n_b = max(len(w) for _, w in scen)
    paths = np.empty((n_a, n_b, n, 2))
    weights = np.zeros((n_a, n_b, n))
    optimum = np.empty((n_a, 1, n_b, n))
    base = np.empty((n_a, 1, n_b, n))
    best_heading = np.empty((n_a, n))
    for i, ((xy, w), m, z) in enumerate(zip(scen, models, dz_m, strict=True)):
        paths[i, :len(w)], paths[i, len(w):] = xy, xy[:1]  # padding: weight 0
        weights[i, :len(w)] = w
        best_heading[i] = m.optimum_heading(own_xy, np.einsum("bnk,bn->nk", xy, w))
        geometry = m.link_geometry(own_xy[None, None], paths[i][None], z)
        optimum[i], base[i] = geometry
    gain_max = np.array([m.gain_max_dbi for m in models])[:, None, None, None]
    gain_min = np.array([m.gain_min_dbi for m in models])[:, None, None, None]
    pattern = models[0].pattern
    disc = c0.discount ** np.arange(n)

    def values(policies: np.ndarray) -> np.ndarray:
        """V of policies (A, C, N): `PointingController._values` for every antenna."""
        theta = theta0[:, None, None] + np.cumsum((policies + turn) * dt, axis=2)
        z = base + pattern.gain_dbi(optimum - theta[:, :, None, :], gain_max, gain_min)
        return np.einsum("acbn,abn->acn", z, weights) @ disc

    u = np.concatenate([np.stack([c.policy[1:] for c in ctrls]),
                        np.stack([c.policy[-1:] for c in ctrls])], axis=1)  # warm starts
    value = values(u[:, None])[:, 0]
    slew = np.stack([c._slew(t, b, turn) for c, t, b in zip(ctrls, theta0, best_heading,
                                                          strict=True)])
    v_slew = values(slew[:, None])[:, 0]
    better = v_slew > value
    u, value = np.where(better[:, None], slew, u), np.where(better, v_slew, value)
    rows, ants = np.arange(n), np.arange(n_a)
    active = np.ones(n_a, dtype=bool)
    sweeps = np.zeros(n_a, dtype=int)
    while active.any() and sweeps.max() < c0.max_sweeps:
        sweeps[active] += 1
        cands = c0.candidates(u, theta0, best_heading, turn)  # (A, N, 7)
        k_c = cands.shape[2]
        policies = np.repeat(u[:, None], n * k_c, axis=1)
        policies[:, np.arange(n * k_c), np.repeat(rows, k_c)] = cands.reshape(n_a, -1)
        tried = values(policies).reshape(n_a, n, k_c)
        combined = cands[ants[:, None], rows[None, :], np.argmax(tried, axis=2)]
        v_combined = values(combined[:, None])[:, 0]
        flat = np.argmax(tried.reshape(n_a, -1), axis=1)
        j, k = np.divmod(flat, k_c)
        v_single = tried[ants, j, k]
        single = u.copy()
        single[ants, j] = cands[ants, j, k]
        use_combined = v_combined >= v_single
        candidate = np.where(use_combined[:, None], combined, single)
        v_new = np.where(use_combined, v_combined, v_single)
        active &= v_new > value + 1e-9
        u = np.where(active[:, None], candidate, u)
        value = np.where(active, v_new, value)
    out = []
    for i, c in enumerate(ctrls):
        c.sweeps = int(sweeps[i])
        out.append(c.command(u[i].copy(), float(value[i]), actual[i], float(theta0[i]), turn,
                             dithers[i]))
    return out


def _stackable(ctrls: Sequence[PointingController], models: Sequence[RssiModel]) -> bool:
    """Whether the antennas share the horizon, rates and pattern that one stack needs."""
    c0, m0 = ctrls[0], models[0]
    return all((c.horizon, c.dt, c.rate_max, c.discount, c.max_sweeps)
               == (c0.horizon, c0.dt, c0.rate_max, c0.discount, c0.max_sweeps)
               for c in ctrls) and all(m.pattern == m0.pattern for m in models)
