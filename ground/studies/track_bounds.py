"""The Cramer-Rao bound beside a run's neighbour estimates (docs/models.md 5.4): what the
measurements of that run allowed, along its true trajectories.

From a run's outputs (``truth.csv``: both UAVs' true states and whether the neighbour's
GPS had a fix; ``plates.csv``: the observer's antenna heading serving the neighbour) this
builds the observer's view of one neighbour and runs `estimators.rssi_information.
track_bound` along it: the neighbour filter's prior and kept-maneuver process noise, the
readings a tick (both directions': 2), the fixes where the neighbour had one (the gps and
fusion filters' other measurement), for an `RssiModel` and the model errors the caller
says the estimator does not know. Two models are the usual pair:

* the **filter's**: the model it flies (the datasheet's widened noise; the learned one's),
  with the shift and level errors its particles carry;
* the **truth's**: the observer's true environment and the receiver's noise alone, shift
  and level known: what the readings allow an estimator that knew the environment, a
  lower bound for every estimator.

`peak_rssi_dbm` is the pointing's counterpart: the RSSI with both antennas on their true
optima, which no controller can beat.

The bound knows the neighbour's maneuver switches (it has none): it bounds what any
estimator can do, not what one that must also detect the switches can.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from comms.radio import free_space_dbm
from comms.scenario import Scenario
from estimators.neighbour import ManeuverPrior
from estimators.rssi_information import track_bound
from estimators.rssi_model import RssiModel

#: the neighbour filter's kept-maneuver process noise densities (`NeighbourUkf`'s defaults:
#: position, position, heading, speed, turn rate), per sqrt(s)
Q_DENSITIES = (0.05, 0.05, 0.003, 0.05, 0.005)


def filter_noise_and_prior(prior: ManeuverPrior, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The neighbour filters' kept-maneuver process noise per step and their launch
    covariance (3 m, 0.2 rad, the maneuver pdfs' variances): what a bound of them takes."""
    q = np.diag(Q_DENSITIES) ** 2 * dt_s
    p0 = np.diag([9.0, 9.0, 0.04, max(prior.speed_var, 1e-6), max(prior.turn_rate_var, 1e-8)])
    return q, p0


@dataclass(frozen=True)
class ObservedTrack:
    """One observer's view of one neighbour, a row per tick."""

    ticks: np.ndarray  # (K,)
    times_s: np.ndarray  # (K,)
    target: np.ndarray  # (K, 5): the neighbour's true x, y, heading, speed, turn rate
    own_xy: np.ndarray  # (K, 2)
    antenna_rad: np.ndarray  # (K,): the observer's antenna serving the neighbour
    fixes: np.ndarray  # (K,) bools: the neighbour's GPS had a fix
    dz_m: float
    observer: int
    neighbour: int


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


def observed_track(out: Path, observer: int, target: int) -> ObservedTrack:
    truth = _rows(out / "truth.csv")
    by = {s: {int(r["tick"]): r for r in truth if int(r["sysid"]) == s}
          for s in (observer, target)}
    plates = {int(r["tick"]): float(r["heading_rad"]) for r in _rows(out / "plates.csv")
              if int(r["sysid"]) == observer and int(r["peer_sysid"]) == target}
    ticks = np.array(sorted(set(by[observer]) & set(by[target]) & set(plates)))
    tgt = [by[target][k] for k in ticks]
    own = [by[observer][k] for k in ticks]
    return ObservedTrack(
        ticks, np.array([float(r["t_s"]) for r in tgt]),
        np.array([[float(r[c]) for c in ("x_m", "y_m", "heading_rad", "speed_mps",
                                          "turn_rate_rps")] for r in tgt]),
        np.array([[float(r["x_m"]), float(r["y_m"])] for r in own]),
        np.array([plates[k] for k in ticks]),
        np.array([r["gps_fix"] == "1" for r in tgt]),
        float(tgt[0]["z_m"]) - float(own[0]["z_m"]), observer, target)


def _gains(scn: Scenario, sysid: int) -> tuple[float, float]:
    env, a = scn.vehicle(sysid).environment, scn.antenna
    return (a.gain_max_dbi if env.gain_max_dbi is None else env.gain_max_dbi,
            a.gain_min_dbi if env.gain_min_dbi is None else env.gain_min_dbi)


def true_model(scn: Scenario, observer: int, neighbour: int) -> RssiModel:
    """The observer's true environment with the receiver's noise alone, the neighbour at
    its true peak gain."""
    gmax, gmin = _gains(scn, observer)
    shift = -math.radians(scn.vehicle(observer).environment.shift_deg)
    return replace(RssiModel.datasheet(scn).learned(gmax, gmin, shift, scn.radio.noise_sigma_db),
                   peer_gain_dbi=_gains(scn, neighbour)[0])


def position_bound(scn: Scenario, track: ObservedTrack, model: RssiModel, *,
                   readings_per_tick: int = 2, use_fixes: bool = True,
                   shift_sd_rad: float = 0.0, level_sd_db: float = 0.0,
                   level_tau_s: float = math.inf) -> np.ndarray:
    """The RMS position bound per tick (K,) of `track` under ``model``: the readings of
    every tick, the fixes where the neighbour had one (unless ``use_fixes`` is False), the
    model's shift and level unknown to the sds given (`track_bound`)."""
    dt = scn.run.dt_s
    prior = ManeuverPrior.from_mobility(scn.vehicle(track.neighbour).mobility)
    q, p0 = filter_noise_and_prior(prior, dt)
    readings = np.full(len(track.ticks), readings_per_tick)
    return track_bound(track.target, track.own_xy, track.antenna_rad, readings, model, dt, q,
                       p0, dz_m=track.dz_m, shift_sd_rad=shift_sd_rad,
                       level_sd_db=level_sd_db, level_tau_s=level_tau_s,
                       fixes=track.fixes if use_fixes else None,
                       gps_sigma_m=scn.gps.sigma_m).position_rms_m


def peak_rssi_dbm(scn: Scenario, track: ObservedTrack) -> np.ndarray:
    """The mean RSSI per tick (K,) with both antennas on their true optima: free space plus
    both sides' true peak gains, the most any pointing can give."""
    d = np.hypot(*(track.target[:, :2] - track.own_xy).T)
    r = scn.radio
    return free_space_dbm(r.tx_power_dbm, r.frequency_hz, np.hypot(d, track.dz_m)) \
        + _gains(scn, track.observer)[0] + _gains(scn, track.neighbour)[0]
