"""Onboard estimates judged against truth at the time each refers to: estimates.csv's rows
and the tracks behind metrics.json's ``estimation`` (`ground.record.recorder` feeds it)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from comms.angles import wrap_angle
from comms.geometry import torus_delta
from comms.scenario import Scenario
from comms.timebase import tick_at
from comms.units import seconds
from ground.record.outputs import csv_stream
from ground.record.tracks import EstimationTrack, nees_of

ESTIMATE_COLUMNS = ("tick", "t_s", "observer", "target", "estimator", "x_m", "y_m",
                    "heading_rad", "true_x_m", "true_y_m", "true_heading_rad",
                    "position_error_m", "gps_error_m", "nees", "switch_probability")
ESTIMATOR_NAMES = {0: "own", 1: "gps", 2: "rssi", 3: "fusion"}
TRUTH_HISTORY_TICKS = 8  # estimates may refer to a few ticks back (relayed measurements)


class EstimateJudge:
    """The last `TRUTH_HISTORY_TICKS` ticks of truth, the estimates received in a tick, and
    per (observer, target) its `EstimationTrack`."""

    def __init__(self, scn: Scenario, path: Path | None) -> None:
        self.scn = scn
        self.csv = csv_stream(path, ESTIMATE_COLUMNS, window=TRUTH_HISTORY_TICKS)
        self._truth_hist: dict[int, dict[int, tuple[float, float, float]]] = {}
        self._estimates: list[tuple[int, Any]] = []  # (observer, SWARM_ESTIMATE values)
        self.tracks: dict[tuple[int, int], EstimationTrack] = {}

    def truth(self, tick: int, sysid: int, x: float, y: float, heading: float) -> None:
        self._truth_hist.setdefault(tick, {})[sysid] = (x, y, heading)

    def truth_at(self, tick: int, sysid: int) -> tuple[float, float, float] | None:
        return self._truth_hist.get(tick, {}).get(sysid)

    def estimate(self, observer: int, msg) -> None:
        self._estimates.append((observer, msg))

    def judge(self, tick: int) -> None:
        """Compare this tick's onboard estimates with truth at the time each refers to."""
        dt = self.scn.run.dt_s
        box = self.scn.world.airspace.torus_m
        judged = []  # (observer, msg, at, truth, error, gps error)
        for observer, msg in self._estimates:
            at = tick_at(seconds(msg.time_usec), dt)
            truth = self._truth_hist.get(at, {}).get(msg.target_sysid)
            if truth is None:
                continue  # before the first truth sample, or a vehicle already lost
            tx, ty, th = truth
            ex, ey = msg.x_m - tx, msg.y_m - ty
            gx, gy = msg.gps_x_m - tx, msg.gps_y_m - ty
            if box is not None:  # the cyclic difference
                ex, ey = torus_delta(ex, box), torus_delta(ey, box)
                if math.isfinite(gx):
                    gx, gy = torus_delta(gx, box), torus_delta(gy, box)
            eh = wrap_angle(msg.heading_rad - th)
            judged.append((observer, msg, at, truth, (ex, ey, eh),
                           math.hypot(gx, gy) if math.isfinite(gx) else math.nan))
        for (observer, msg, at, (tx, ty, th), (ex, ey, eh), gps_err), nees in zip(
                judged, nees_of([e for *_, e, _ in judged], [m.covariance for _, m, *_ in judged]),
                strict=True):
            track = self.tracks.setdefault((observer, msg.target_sysid), EstimationTrack())
            track.estimator = ESTIMATOR_NAMES.get(msg.estimator, str(msg.estimator))
            track.samples += 1
            pos_err = math.hypot(ex, ey)
            track.position_error_sum += pos_err
            track.heading_error_sum += abs(eh)
            track.nees_sum += nees
            if math.isfinite(gps_err):
                track.gps_samples += 1
                track.gps_error_sum += gps_err
            self.csv.add((at, at * dt, observer, msg.target_sysid,
                                   track.estimator, msg.x_m, msg.y_m, msg.heading_rad,
                                   tx, ty, th, pos_err, gps_err, nees,
                                   msg.switch_probability))
        self._estimates.clear()
        for old in [k for k in self._truth_hist if k < tick - TRUTH_HISTORY_TICKS]:
            del self._truth_hist[old]
