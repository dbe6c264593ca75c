"""What the recorder accumulates per vehicle and per estimate track, to judge a run."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

from comms import smallmat
from comms.codec import DecodeStats


@dataclass
class EstimationTrack:
    """UAV i's estimates of UAV j, judged against truth at the estimate's own time."""

    estimator: str = ""
    samples: int = 0
    position_error_sum: float = 0.0
    heading_error_sum: float = 0.0
    nees_sum: float = 0.0
    gps_samples: int = 0
    gps_error_sum: float = 0.0

    def metrics(self) -> dict[str, Any]:
        out = {"estimator": self.estimator, "samples": self.samples,
               "mean_position_error_m": self.position_error_sum / self.samples,
               "mean_abs_heading_error_rad": self.heading_error_sum / self.samples,
               "mean_nees": self.nees_sum / self.samples, "gps_samples": self.gps_samples}
        if self.gps_samples:
            out["raw_gps_mean_error_m"] = self.gps_error_sum / self.gps_samples
        return out


@dataclass
class VehicleTrack:
    samples: int = 0
    distance_m: float = 0.0
    speed_sum_mps: float = 0.0
    gps_fix_ticks: int = 0
    last_xy: tuple[float, float] | None = None
    gps_fix: bool | None = None
    lost_at_s: float | None = None
    signing_rejected: int | None = None  # frames the vehicle refused (signing on)
    telemetry: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    decode: DecodeStats = field(default_factory=DecodeStats)

    def metrics(self) -> dict[str, Any]:
        """metrics.json's ``vehicles.<sysid>``."""
        n = self.samples
        return {"lost": self.lost_at_s is not None,
                **({"lost_at_s": self.lost_at_s} if self.lost_at_s is not None else {}),
                "samples": n, "distance_m": self.distance_m,
                "mean_speed_mps": self.speed_sum_mps / n if n else 0.0,
                "gps_fix_ratio": self.gps_fix_ticks / n if n else 0.0}

    def telemetry_metrics(self, dt_s: float) -> dict[str, Any]:
        """metrics.json's ``telemetry.<sysid>``: each message's count and rate over the
        ticks the vehicle was there, and its frames."""
        active_s = self.samples * dt_s
        return {"messages": {name: {"count": k, "rate_hz": k / active_s if active_s else 0.0}
                             for name, k in sorted(self.telemetry.items())},
                "frames": self.decode.frames, "bad_frames": self.decode.bad_frames,
                **({"signing_rejected": self.signing_rejected}
                   if self.signing_rejected is not None else {})}


def nees_of(errors: list[tuple[float, float, float]], covariances: list) -> list[float]:
    """e^T C^-1 e of each (x, y, heading) error against its covariance (SWARM_ESTIMATE's
    upper triangle), all of a tick's at once in closed form (`comms.smallmat`: the same bits
    on every machine, where a LAPACK solve is not); inf for a singular covariance."""
    if not errors:
        return []
    return smallmat.sym3_inverse_quadratic(covariances, errors).tolist()
