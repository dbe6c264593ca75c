"""GPS sensor of docs/models.md section 3.1: ``z = [x, y] + w``, ``w ~ N(0, sigma^2 I)``, and
the receiver's Doppler velocity ``v + w_v``, ``w_v ~ N(0, velocity_sigma^2 I)`` (per axis).

A denied GPS produces no fix (``None``; fix_type 0 on the wire), never a zero.
The vertical channel gets the same sigma. Noise is drawn only when a fix is
produced, from the vehicle's own GPS stream; the velocity's from a stream of its own
(`comms.random_streams.GPS_VELOCITY`), so that the positions drawn do not depend on it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from comms.scenario import GpsConfig
from vehicles.kinematics import Pose


class GpsFix(NamedTuple):
    t_s: float
    x_m: float
    y_m: float
    z_m: float
    vx_mps: float = 0.0  # east
    vy_mps: float = 0.0  # north


def is_denied(cfg: GpsConfig, t_s: float, sysid: int) -> bool:
    return any(w.covers(t_s, sysid) for w in cfg.denied)


def sample(cfg: GpsConfig, pose: Pose, t_s: float, sysid: int, rng: np.random.Generator,
           velocity: tuple[float, float] = (0.0, 0.0),
           velocity_rng: np.random.Generator | None = None) -> GpsFix | None:
    """A fix of ``pose`` flying ``velocity`` (east, north); without ``velocity_rng`` the
    velocity is reported exactly."""
    if cfg.denied and is_denied(cfg, t_s, sysid):
        return None
    vx, vy = velocity
    if velocity_rng is not None and cfg.velocity_sigma_mps > 0:
        wx, wy = velocity_rng.normal(0.0, cfg.velocity_sigma_mps, size=2).tolist()
        vx, vy = vx + wx, vy + wy
    if cfg.sigma_m <= 0:
        return GpsFix(t_s, pose.x_m, pose.y_m, pose.z_m, vx, vy)
    nx, ny, nz = rng.normal(0.0, cfg.sigma_m, size=3).tolist()
    return GpsFix(t_s, pose.x_m + nx, pose.y_m + ny, pose.z_m + nz, vx, vy)
