"""Antenna pointing: MPCM policy iteration and the GPS-alignment baseline (docs/models.md 6.2-6.3).

The pointing controller of one antenna chooses the plate rates
``u_0 .. u_{N-1}`` (relative to the body, ``|u| <= rate_max``) that maximise the
expected discounted RSSI over the next N steps,

    V(u) = sum_{l=1..N} alpha^(l-1) E[ z(l) ],
    theta_l = theta_{l-1} + (u_{l-1} + omega_own) dt,

with the own path predicted from its known maneuver and the neighbour's from
its estimate: with probability (1 - P)^l it still flies its current maneuver,
otherwise it switched, and the expectation over the new maneuver is the MPCM
mean over the (speed, curvature) collocation points of its pdfs
(`estimators.mpcm`, via the neighbour filter's grid). The transmitter is
assumed to point at us optimally (decentralised; the optimum of each side does
not depend on the other's heading).

Policy iteration: evaluate V for the current policy (the previous step's,
shifted by one: the warm start), then improve it: for every step l, a few
candidate rates (the rate limits, holding, its current value nudged, and the
rate that turns onto the best heading for that step) with the other steps
fixed, all evaluated in one vectorised call; the policy takes each step's best
candidate together, or the single best change if that is better; repeat
until V stops improving (or ``max_sweeps``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba.extending import register_jitable

from comms.angles import wrap_angle
from comms.timebase import per_step, ticks_in
from estimators.neighbour import ManeuverPrior, maneuver_grid
from estimators.rssi_model import RssiModel


@dataclass(frozen=True)
class OwnPath:
    xy: tuple[float, float]
    heading_rad: float
    speed_mps: float
    turn_rate_rps: float


@dataclass(frozen=True)
class NeighbourBelief:
    """The neighbour's estimated state (x, y, phi, v, omega) and maneuver pdfs, at ``lag`` steps
    before now (a relayed fix arrives one tick late)."""

    state: tuple[float, float, float, float, float]
    prior: ManeuverPrior
    lag_steps: int = 1


def _fly(x, y, phi, v, w, steps: int, dt: float) -> np.ndarray:
    """Positions after 1..steps steps of the unicycle, (..., steps, 2).

    The Euler steps of docs/models.md 1.1 (`comms.geometry.unicycle_step`) in closed form:
    the heading before step m is phi + m w dt, so x_k = x + v dt sum_{m<k} cos(phi + m w dt),
    one cumulative sum instead of a Python loop over the steps (the same positions to
    rounding; checked against the stepped path in the tests).
    """
    x, y, phi, v, w = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, phi, v, w)))
    headings = phi[..., None] + (w * dt)[..., None] * np.arange(steps)
    step = (v * dt)[..., None]
    out = np.empty(x.shape + (steps, 2))
    out[..., 0] = x[..., None] + np.cumsum(step * np.cos(headings), axis=-1)
    out[..., 1] = y[..., None] + np.cumsum(step * np.sin(headings), axis=-1)
    return out


@register_jitable
def fly_into(out, x: float, y: float, phi: float, v: float, w: float, skip: int,
             dt: float) -> None:
    """`_fly`'s positions after steps skip+1 .. skip+len(out), into ``out`` (len, 2): the same
    sums in the same order on scalars, the form compiled kernels use
    (`controllers.pointing_compiled`)."""
    cx = cy = 0.0
    step = v * dt
    for m in range(skip + len(out)):
        heading = phi + (w * dt) * m
        cx += step * math.cos(heading)
        cy += step * math.sin(heading)
        if m >= skip:
            out[m - skip, 0] = x + cx
            out[m - skip, 1] = y + cy


@register_jitable
def improvement(u, cands, tried, combined, v_combined):
    """Policy improvement from the values ``tried`` (N, C) of every single-step change
    ``cands`` of ``u``: each step's best change at once (``combined``, of value
    ``v_combined``) if the changes add up, else the single best change (which cannot be
    worse); the policy and its value. Shared with the compiled kernel."""
    flat = np.argmax(tried)
    j, k = flat // tried.shape[1], flat % tried.shape[1]
    if v_combined >= tried[j, k]:
        return combined, v_combined
    candidate = u.copy()
    candidate[j] = cands[j, k]
    return candidate, tried[j, k]


class PointingController:
    def __init__(self, dt_s: float, rate_max_rps: float, *, horizon_s: float = 1.0,
                 discount_per_100ms: float = 0.9, max_sweeps: int = 3) -> None:
        self.dt = dt_s
        self.rate_max = rate_max_rps
        self.horizon = ticks_in(horizon_s, dt_s)  # steps of the pointing plan
        self.discount = per_step(discount_per_100ms, 0.1, dt_s)  # per step
        self.max_sweeps = max_sweeps
        self.policy = np.zeros(self.horizon)
        self.sweeps = 0  # of the last step
        self.value = math.nan
        self.dither = 0.0  # the dither offset applied at the last step

    # ---------------------------------------------------------------- model
    def scenarios(self, own: OwnPath, nb: NeighbourBelief):
        """Own positions (N, 2), neighbour positions (B, N, 2) and weights (B, N)."""
        n, dt = self.horizon, self.dt
        own_xy = _fly(own.xy[0], own.xy[1], own.heading_rad, own.speed_mps, own.turn_rate_rps,
                      n, dt)
        x, y, phi, v, w = nb.state
        lag = nb.lag_steps
        keep = _fly(x, y, phi, v, w, n + lag, dt)[None, lag:]
        p = nb.prior.switch_probability(dt)
        steps = np.arange(1, n + 1) + lag
        still = (1.0 - p) ** steps  # P(no switch yet) at each look-ahead step
        if p == 0.0 or nb.prior.static:
            return own_xy, keep, still[None, :] / still[None, :]
        grid = maneuver_grid(nb.prior)
        sv = grid.points[:, 0]
        sw = sv * grid.points[:, 1]
        switched = _fly(np.full_like(sv, x), np.full_like(sv, y), np.full_like(sv, phi), sv, sw,
                        n + lag, dt)[:, lag:]
        weights = np.vstack([still[None, :], (1.0 - still)[None, :] * grid.weights[:, None]])
        return own_xy, np.concatenate([keep, switched]), weights

    def evaluate(self, policies: np.ndarray, theta0: float, own: OwnPath, model: RssiModel,
                 scen, dz_m: float = 0.0) -> np.ndarray:
        """V for each policy (C, N) from antenna heading ``theta0`` (policy evaluation)."""
        own_xy, nb_xy, weights = scen
        geometry = model.link_geometry(own_xy[None, None], nb_xy[None], dz_m)  # (1, B, N)
        return self._values(policies, theta0, own, model, geometry, weights)

    def _values(self, policies, theta0: float, own: OwnPath, model: RssiModel, geometry,
                weights) -> np.ndarray:
        """`evaluate` on a geometry computed once for all the policies of a step."""
        theta = theta0 + np.cumsum((policies + own.turn_rate_rps) * self.dt, axis=1)  # (C, N)
        # expected RSSI at each step: MPCM mean over the switch points, mixed with no-switch
        z = model.predict_at(geometry, theta[:, None, :])  # (C, B, N)
        expected = np.einsum("cbn,bn->cn", z, weights)
        disc = self.discount ** np.arange(self.horizon)
        return expected @ disc

    # ---------------------------------------------------------------- control
    def step(self, theta0: float, own: OwnPath, nb: NeighbourBelief, model: RssiModel,
             dither_rad: float = 0.0, dz_m: float = 0.0) -> float:
        """Improve the warm-started policy; the world heading to reach by the next step.

        The plan runs on the nominal heading (the actual one minus the dither
        applied last step), and this step's dither is added to its next heading:
        a dither offsets the pointing, it does not accumulate.
        """
        actual = theta0
        theta0 = self.nominal_heading(actual)
        self.dither = dither_rad
        scen = self.scenarios(own, nb)
        u = np.concatenate([self.policy[1:], self.policy[-1:]])  # warm start
        r, dt = self.rate_max, self.dt
        best_heading = model.optimum_heading(scen[0], np.einsum("bnk,bn->nk", scen[1],
                                                                scen[2]))  # (N,)
        self.sweeps = 0
        geometry = model.link_geometry(scen[0][None, None], scen[1][None], dz_m)

        def values(policies: np.ndarray) -> np.ndarray:
            return self._values(policies, theta0, own, model, geometry, scen[2])

        value = values(u[None])[0]
        # a second start: slew onto each step's best heading at the rate limit. Coordinate
        # changes of the warm start cannot cross a null of the pattern (each single change
        # loses on the way), so an antenna far off would settle on a sidelobe
        slew = self._slew(theta0, best_heading, own.turn_rate_rps)
        v_slew = values(slew[None])[0]
        if v_slew > value:
            u, value = slew, v_slew
        n = self.horizon
        rows = np.arange(n)
        while self.sweeps < self.max_sweeps:
            self.sweeps += 1
            # every single-step change of the policy, evaluated in one call
            theta = theta0 + np.concatenate([[0.0], np.cumsum((u + own.turn_rate_rps) * dt)])
            track = wrap_angle(best_heading - theta[:-1]) / dt - own.turn_rate_rps
            cands = np.clip(np.stack([u, np.full(n, -r), np.full(n, r), np.zeros(n),
                                      u + 0.25 * r, u - 0.25 * r, track], axis=1), -r, r)
            c = cands.shape[1]
            policies = np.repeat(u[None], n * c, axis=0)
            policies[np.arange(n * c), np.repeat(rows, c)] = cands.ravel()
            tried = values(policies).reshape(n, c)
            # improvement: each step's best change at once; if the changes do not add up,
            # the single best change (which cannot be worse)
            combined = cands[rows, np.argmax(tried, axis=1)]
            candidate, v_new = improvement(u, cands, tried, combined,
                                           values(combined[None])[0])
            if v_new <= value + 1e-9:
                break
            u, value = candidate, v_new
        return self.command(u, float(value), actual, theta0, own.turn_rate_rps, dither_rad)

    def nominal_heading(self, actual: float) -> float:
        """The heading the plan runs on: the actual one minus the dither applied last step."""
        return wrap_angle(actual - self.dither)

    def command(self, u: np.ndarray, value: float, actual: float, theta0: float,
                own_turn_rps: float, dither_rad: float) -> float:
        """Keep the plan ``u`` (of value V); the heading to reach by the next step: the plan's
        first step plus the dither, within the rate limit from the actual heading."""
        r, dt = self.rate_max, self.dt
        self.policy = u
        self.value = value  # V of the plan kept (evaluated when it was accepted)
        target = theta0 + (u[0] + own_turn_rps) * dt + dither_rad
        step = max(-r * dt, min(r * dt, wrap_angle(target - actual - own_turn_rps * dt)))
        return wrap_angle(actual + own_turn_rps * dt + step)

    def _slew(self, theta0: float, best_heading: np.ndarray, own_turn_rps: float) -> np.ndarray:
        """The policy that turns onto ``best_heading[l]`` at each step as fast as allowed."""
        r, dt = self.rate_max, self.dt
        u, theta = np.empty(self.horizon), theta0
        for step, best in enumerate(best_heading):
            u[step] = min(r, max(-r, wrap_angle(float(best) - theta) / dt - own_turn_rps))
            theta += (u[step] + own_turn_rps) * dt
        return u


def gps_align_heading(own_xy: tuple[float, float], peer_gps_xy: tuple[float, float]) -> float:
    """The classic antenna tracker: point at the neighbour's last GPS report."""
    return math.atan2(peer_gps_xy[1] - own_xy[1], peer_gps_xy[0] - own_xy[0])
