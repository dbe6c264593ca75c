"""The interacting multiple model (IMM) recursion, as arrays (Blom and Bar-Shalom 1988).

A bank of N mode-conditioned Gaussians (means (N, D), covariances (N, D, D)),
mode probabilities ``mu`` and a Markov transition matrix ``M`` (row: from,
column: to). One cycle is

1. ``mixing(mu, M)``: the predicted mode probabilities ``cbar = mu M`` and the
   mixing weights ``omega[i, j] = M[i, j] mu[i] / cbar[j]``;
2. ``mix(...)``: each mode's initial condition, the moment match of all modes'
   estimates under column j of ``omega``;
3. each mode's own filter predicts and updates from its initial condition (the
   caller's business: here nothing is assumed about the dynamics);
4. ``posterior(cbar, log_lik)``: ``mu_j`` proportional to ``cbar_j L_j``;
5. ``moment_match(means, covs, mu)``: the output.

These are the same steps, in the same order, as filterpy's ``IMMEstimator``
(tests compare the two to 1e-9 on a linear bank), written over arrays so that
a caller can batch the mode filters, and with log-likelihoods so that a very
unlikely mode underflows to a probability of 0 rather than to a division by 0.

``angle`` names a state index that is an angle: before any weighted average
the values are unwrapped to within pi of the first mode's, so the linear mean
and the spread of the means are the circular ones for angles that are close.
"""

from __future__ import annotations

import numpy as np

from comms.angles import wrap_angle


def _unwrapped(means: np.ndarray, angle: int | None) -> np.ndarray:
    if angle is None:
        return means
    out = means.copy()
    ref = out[..., :1, angle]
    out[..., angle] = ref + wrap_angle(out[..., angle] - ref)
    return out


def moment_match(means: np.ndarray, covs: np.ndarray, weights: np.ndarray,
                 angle: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of the Gaussian mixture sum_b weights[b] N(means[b], covs[b]).

    The covariance is the mean of the covariances plus the spread of the means.
    The angle of the result is left unwrapped (within pi of the first mean's).
    """
    means = _unwrapped(means, angle)
    x = weights @ means
    d = means - x
    cov = np.einsum("b,bij->ij", weights, covs) + np.einsum("b,bi,bj->ij", weights, d, d)
    return x, cov


def mixing(mu: np.ndarray, transition: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(cbar, omega)``: predicted mode probabilities and the mixing weights.

    A mode nothing can reach (``cbar_j == 0``) gets its own estimate back
    (column j of ``omega`` is the unit vector): it has no weight either way.
    """
    cbar = mu @ transition
    omega = np.zeros_like(transition, dtype=float)
    reach = cbar > 0.0
    omega[:, reach] = transition[:, reach] * mu[:, None] / cbar[reach]
    for j in np.flatnonzero(~reach):
        omega[j, j] = 1.0
    return cbar, omega


def mix(means: np.ndarray, covs: np.ndarray, omega: np.ndarray,
        angle: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each mode's initial condition: the moment match under column j of ``omega``."""
    means = _unwrapped(means, angle)
    x0 = omega.T @ means  # (N, D)
    d = means[None, :, :] - x0[:, None, :]  # (to j, from i, D)
    p0 = (np.einsum("ij,ikl->jkl", omega, covs)
          + np.einsum("ij,jik,jil->jkl", omega, d, d))
    return x0, p0


def posterior(cbar: np.ndarray, log_lik: np.ndarray) -> np.ndarray:
    """Mode probabilities after the update: ``cbar_j L_j`` normalised (in logs)."""
    with np.errstate(divide="ignore"):
        log_w = np.log(cbar) + log_lik
    log_w -= log_w.max()
    w = np.exp(log_w)
    return w / w.sum()

