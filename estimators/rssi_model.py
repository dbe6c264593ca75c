"""What onboard software believes about a link's RSSI (docs/models.md section 3.2).

The receiving side of UAV i pointing its antenna at ``theta_r`` towards a
neighbour at distance d:

    z = P_t + 20 log10(lambda / (4 pi)) - 20 log10(d) + G_peer + G_r(gamma_r - theta_r)

with ``gamma_r`` the line of sight turned by the own side's environment shift.
The transmitter's term ``G_peer`` is taken as the peer's peak gain: the
decentralised assumption of docs/models.md 6.2 that the neighbour points at us
optimally. The own side's ``gain_max``, ``gain_min`` and ``shift`` start at the
datasheet values (shift 0) and are replaced by learned ones (the antenna
control issue) through `RssiModel.learned`: every consumer (the RSSI-only and
fusion estimators, the pointing controller) takes an `RssiModel`, so the
learned model plugs in where the datasheet one was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numba.extending import register_jitable

from comms.radio import Pattern, free_space_dbm, free_space_offset_db, free_space_one
from comms.scenario import Scenario


@dataclass(frozen=True)
class RssiModel:
    pattern: Pattern
    tx_power_dbm: float
    frequency_hz: float
    gain_max_dbi: float  # own receiving side
    gain_min_dbi: float
    shift_rad: float  # own environment angle, counter-clockwise
    peer_gain_dbi: float  # the transmitter's gain: it points at us (decentralised optimum)
    sigma_db: float  # measurement noise plus what the model does not explain
    source: str = "datasheet"

    @classmethod
    def datasheet(cls, scn: Scenario, model_error_db: float = 3.0) -> RssiModel:
        """The model from the datasheet alone: no environment shift, datasheet gains.

        ``model_error_db`` widens the noise for what a datasheet cannot know (a
        real environment's shift and gain loss): with 1 dB of receiver noise an
        unwidened model would trust a biased prediction.
        """
        a, r = scn.antenna, scn.radio
        return cls(Pattern(a.elements, a.spacing_wavelengths), r.tx_power_dbm, r.frequency_hz,
                   a.gain_max_dbi, a.gain_min_dbi, 0.0, a.gain_max_dbi,
                   math.hypot(r.noise_sigma_db, model_error_db))

    def learned(self, gain_max_dbi: float, gain_min_dbi: float, shift_rad: float,
                sigma_db: float, peer_gain_dbi: float | None = None) -> RssiModel:
        peer = self.peer_gain_dbi if peer_gain_dbi is None else peer_gain_dbi
        return replace(self, gain_max_dbi=gain_max_dbi, gain_min_dbi=gain_min_dbi,
                       shift_rad=shift_rad, sigma_db=sigma_db, peer_gain_dbi=peer,
                       source="learned")

    def free_space_db(self, distance_m) -> np.ndarray:
        return free_space_dbm(self.tx_power_dbm, self.frequency_hz, distance_m)

    def gain_dbi(self, pointing_error_rad) -> np.ndarray:
        """Own-side gain at a pointing error from the (shifted) optimum."""
        return self.pattern.gain_dbi(pointing_error_rad, self.gain_max_dbi, self.gain_min_dbi)

    def optimum_heading(self, own_xy, peer_xy) -> np.ndarray:
        """World heading of the best pointing: line of sight plus the shift."""
        own_xy, peer_xy = np.asarray(own_xy, dtype=float), np.asarray(peer_xy, dtype=float)
        return np.arctan2(peer_xy[..., 1] - own_xy[..., 1],
                          peer_xy[..., 0] - own_xy[..., 0]) + self.shift_rad

    def link_geometry(self, own_xy, peer_xy, dz_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """What a prediction needs that does not depend on the own antenna's heading: the
        optimum's world heading (line of sight plus the shift) and free space plus the
        peer's gain. A controller that tries many headings on one geometry computes it once."""
        own_xy, peer_xy = np.asarray(own_xy, dtype=float), np.asarray(peer_xy, dtype=float)
        dx = peer_xy[..., 0] - own_xy[..., 0]
        dy = peer_xy[..., 1] - own_xy[..., 1]
        d = np.sqrt(dx * dx + dy * dy + dz_m * dz_m)
        return np.arctan2(dy, dx) + self.shift_rad, self.free_space_db(d) + self.peer_gain_dbi

    def predict_at(self, geometry: tuple[np.ndarray, np.ndarray], own_heading_rad) -> np.ndarray:
        """Expected RSSI (dBm) on a `link_geometry`, for own antenna headings; broadcasts."""
        optimum, base = geometry
        return base + self.gain_dbi(optimum - own_heading_rad)

    def predict(self, own_xy, own_heading_rad, peer_xy, dz_m: float = 0.0) -> np.ndarray:
        """Expected RSSI (dBm) for peer positions ``peer_xy`` (..., 2); broadcasts."""
        return self.predict_at(self.link_geometry(own_xy, peer_xy, dz_m), own_heading_rad)

    def scalars(self) -> tuple[float, float, float, float, float, float]:
        """What the compiled kernels take of the model: shift, G_max, G_min, the peer's gain,
        `comms.radio.free_space_offset_db` and sigma (the pattern is the scenario's)."""
        return (self.shift_rad, self.gain_max_dbi, self.gain_min_dbi, self.peer_gain_dbi,
                free_space_offset_db(self.tx_power_dbm, self.frequency_hz), self.sigma_db)


@register_jitable
def link_geometry_one(dx: float, dy: float, dz: float, shift_rad: float, offset_db: float,
                      peer_gain_dbi: float) -> tuple[float, float]:
    """`RssiModel.link_geometry` of one peer offset (dx, dy, dz) from the own position, for
    compiled kernels: the optimum's world heading, free space plus the peer's gain."""
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    return math.atan2(dy, dx) + shift_rad, free_space_one(offset_db, d * d) + peer_gain_dbi
