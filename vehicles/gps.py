"""GPS sensor of docs/models.md section 3.1: ``z = [x, y] + w``, ``w ~ N(0, sigma^2 I)``.

A denied GPS produces no fix (``None``; fix_type 0 on the wire), never a zero.
The vertical channel gets the same sigma. Noise is drawn only when a fix is
produced, from the vehicle's own GPS stream.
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


def is_denied(cfg: GpsConfig, t_s: float, sysid: int) -> bool:
    return any(w.covers(t_s, sysid) for w in cfg.denied)


def sample(cfg: GpsConfig, pose: Pose, t_s: float, sysid: int,
           rng: np.random.Generator) -> GpsFix | None:
    if cfg.denied and is_denied(cfg, t_s, sysid):
        return None
    if cfg.sigma_m <= 0:
        return GpsFix(t_s, pose.x_m, pose.y_m, pose.z_m)
    nx, ny, nz = rng.normal(0.0, cfg.sigma_m, size=3).tolist()
    return GpsFix(t_s, pose.x_m + nx, pose.y_m + ny, pose.z_m + nz)
