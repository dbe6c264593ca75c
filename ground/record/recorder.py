"""The run recorder: stamped truth and telemetry in, metrics, events and truth files out.

Both runners feed it the same stamped payloads (``add``) and close each tick
(``close_tick``); it processes a tick's payloads sorted by key, so what it
writes depends only on the payloads, never on their arrival order.
"""

from __future__ import annotations

import math
import threading
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from comms.channel import table_from_bytes
from comms.codec import decode, scan, values
from comms.dialect import swarmlink as mav
from comms.geometry import pair_deltas, pairs_of, torus_delta
from comms.keys import uav_of
from comms.scenario import Scenario
from comms.scenario.actions import SeriesExpect
from comms.truth import decode_truth
from ground.record import formation_monitor
from ground.record.estimates import TRUTH_HISTORY_TICKS, EstimateJudge
from ground.record.expect import VEHICLE_SERIES, Outcome, check_all, series_source
from ground.record.game_monitor import GameMonitor
from ground.record.linkstats import LinkStats
from ground.record.outputs import csv_stream, events_stream, write_json_atomic
from ground.record.tracks import VehicleTrack

#: what the recorder reads of a companion's onboard report
_ONBOARD_IDS = frozenset((mav.MAVLINK_MSG_ID_SWARM_ESTIMATE, mav.MAVLINK_MSG_ID_SWARM_LEARNED_MODEL,
                          mav.MAVLINK_MSG_ID_SWARM_INTENTION, mav.MAVLINK_MSG_ID_NAMED_VALUE_INT,
                          mav.MAVLINK_MSG_ID_SWARM_GAME))
_READ = ("fc/tx", "truth", "onboard")


def _route(key: str) -> tuple[int, str] | None:
    """(sysid, leaf) of a vehicle key the recorder reads, (0, "links") for the channel's
    table, None for anything else."""
    if key.endswith("/links"):
        return 0, "links"
    route = uav_of(key)
    return route if route is not None and route[1] in _READ else None


TRUTH_COLUMNS = ("tick", "t_s", "sysid", *VEHICLE_SERIES)
#: dynamics.csv (only when some [[vehicle]] has dynamics): the drag K and the acceleration
#: flown over the step that ended at the tick
DYNAMICS_COLUMNS = ("tick", "t_s", "sysid", "drag_per_s", "accel_east_mps2", "accel_north_mps2")
PLATE_COLUMNS = ("tick", "t_s", "sysid", "plate_id", "peer_sysid", "heading_rad",
                 "plate_rate_rps")


class Recorder:
    """Accumulates one run. Thread-safe ``add``; everything else from one thread."""

    def __init__(self, scn: Scenario, out_dir: Path | None = None) -> None:
        self.scn = scn
        self.out_dir = out_dir
        self._lock = threading.Lock()
        self._pending: dict[int, list[tuple[str, bytes]]] = defaultdict(list)
        self.tracks = {s: VehicleTrack() for s in scn.sysids}
        self.events: list[dict[str, Any]] = []
        self.ticks_closed = 0
        if out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
        csv = (lambda name: out_dir / name) if out_dir is not None else (lambda name: None)
        self.truth_csv = csv_stream(csv("truth.csv"), TRUTH_COLUMNS)
        self.plate_csv = csv_stream(csv("plates.csv"), PLATE_COLUMNS)
        self.estimates = EstimateJudge(scn, csv("estimates.csv"))
        self.events_file = events_stream(csv("events.jsonl"),
                                         (TRUTH_HISTORY_TICKS + 2) * scn.run.dt_s)
        self.late: dict[str, int] = {}  # realtime: late acks per node
        self.late_ticks = 0  # realtime: ticks in which some node acked late
        self.link_stats = LinkStats(scn)
        self.formation = formation_monitor.FormationMonitor(scn) \
            if scn.cooperative.enabled else None
        self._followers = [f.sysid for f in scn.cooperative.followers]
        self.formation_csv = csv_stream(
            csv("formation.csv") if self.formation else None,
            formation_monitor.columns(self._followers))
        # dynamics vehicles: the drag's truth and the flown acceleration (docs/models.md 9)
        self._dynamics = {v.sysid for v in scn.vehicles if v.dynamics.enabled}
        self.dynamics_csv = csv_stream(csv("dynamics.csv") if self._dynamics else None,
                                       DYNAMICS_COLUMNS)
        self.game = GameMonitor(scn) if scn.game.enabled else None
        self._game_bodies: dict[int, dict[int, Any]] = {}  # tick -> the players' truth
        self._tick_xy: dict[int, dict[int, tuple[float, float]]] = {}
        self._colliding: set[tuple[int, int]] = set()
        self._avoiding: dict[int, bool] = {}
        self.avoidance_ticks: dict[int, int] = {}
        self.collision_ticks = 0
        self.intention: dict[tuple[int, int], dict[str, Any]] = {}
        self.learning: dict[tuple[int, int], dict[str, Any]] = {}
        # time series that expectations ask for: path -> [(t_s, value)]
        self.series: dict[str, list[tuple[float, float]]] = {
            x.series: [] for x in scn.expect if isinstance(x, SeriesExpect)}
        self._link_series = []  # (path, link index, field)
        self._vehicle_series = []  # (path, sysid, column index)
        # cooperative.lambda_r, .phase_margin_deg, .worst_error_m, .error_m.<sysid>
        self._formation_series = []
        followers = tuple(f.sysid for f in scn.cooperative.followers) \
            if scn.cooperative.enabled else ()
        for path in self.series:
            source = series_source(path, self.link_stats.links, scn.sysids, followers)
            if source is None:
                continue
            kind, where = source
            if kind == "links":
                self._link_series.append((path, *where))
            elif kind == "vehicles":
                self._vehicle_series.append((path, where[0], TRUTH_COLUMNS.index(where[1])))
            else:
                self._formation_series.append(path)

    # ---------------------------------------------------------------- feeding
    def add(self, key: str, tick: int, payload: bytes) -> None:
        if _route(key) is None:
            return
        with self._lock:
            self._pending[tick].append((key, payload))

    def event(self, t_s: float, kind: str, **fields: Any) -> None:
        self._record({"t_s": round(t_s, 9), "kind": kind, **fields})

    def _record(self, event: dict[str, Any]) -> None:
        self.events.append(event)
        self.events_file.add(event)

    def close_tick(self, tick: int) -> None:
        """Process every payload stamped up to ``tick``."""
        with self._lock:
            ready = sorted(t for t in self._pending if t <= tick)
            batches = [(t, self._pending.pop(t)) for t in ready]
        for t, batch in batches:
            table = None
            for key, payload in sorted(batch, key=lambda kp: kp[0]):
                sysid, leaf = _route(key)
                if leaf == "links":
                    table = table_from_bytes(payload)
                    for e in self.link_stats.add(t, table):
                        self._record(e)
                    for path, k, name in self._link_series:
                        if table["active"][k]:
                            self.series[path].append((t * self.scn.run.dt_s,
                                                      float(table[name][k])))
                    continue
                if sysid not in self.tracks:
                    continue
                if leaf == "truth":
                    self._truth(t, sysid, payload)
                elif leaf == "onboard":
                    self._onboard(t, sysid, payload)
                else:
                    self._telemetry(sysid, payload)
            if self.formation is not None:
                lead = self.estimates.truth_at(t, self.scn.cooperative.leader)
                view, events = self.formation.step(t, table, self._tick_xy.get(t, {}),
                                                   None if lead is None else lead[2])
                self.formation_csv.add(formation_monitor.row(t, self.scn.run.dt_s, view,
                                                     self._followers))
                for e in events:
                    self._record(e)
                self._formation_samples(t, view)
            if self.game is not None:
                for e in self.game.step(t, self._game_bodies.pop(t, {})):
                    self._record(e)
            self._collisions(t)
            self.estimates.judge(t)
        for stream in (self.truth_csv, self.plate_csv, self.estimates.csv, self.formation_csv,
                       self.dynamics_csv):
            stream.closed(tick)
        self.events_file.closed(tick * self.scn.run.dt_s)
        self.ticks_closed = max(self.ticks_closed, tick + 1)

    def _formation_samples(self, tick: int, view: formation_monitor.FormationTick) -> None:
        t_s = tick * self.scn.run.dt_s
        for path in self._formation_series:
            leaf = path.rsplit(".", 1)[1]
            if leaf == "lambda_r":
                value = None if view.margins is None else view.margins.lambda_r
            elif leaf == "phase_margin_deg":  # the sampled loop's (None: no margin)
                value = None if view.sampled is None else view.sampled.phase_margin_deg
            elif leaf == "worst_error_m":
                value = max(view.errors.values()) if view.errors else None
            else:
                value = view.errors.get(int(leaf))
            if value is not None:
                self.series[path].append((t_s, value))

    def _onboard(self, tick: int, sysid: int, payload: bytes) -> None:
        for msgid, msg in values(payload, self.tracks[sysid].decode, _ONBOARD_IDS):
            if msgid == mav.MAVLINK_MSG_ID_SWARM_ESTIMATE:
                self.estimates.estimate(sysid, msg)
            elif msgid == mav.MAVLINK_MSG_ID_SWARM_LEARNED_MODEL:  # the antenna's, per peer
                self.learning[(sysid, msg.peer_sysid)] = {
                    "gain_max_dbi": msg.gain_max_dbi, "gain_min_dbi": msg.gain_min_dbi,
                    "shift_deg": msg.shift_deg,  # the sd null while not finite (no fit yet)
                    "shift_sd_deg": msg.shift_sd_deg if math.isfinite(msg.shift_sd_deg) else None,
                    "at_bound": bool(msg.at_bound), "converged": bool(msg.converged)}
            elif msgid == mav.MAVLINK_MSG_ID_SWARM_GAME:
                if self.game is not None:
                    self.game.report(sysid, msg)
            elif msgid == mav.MAVLINK_MSG_ID_SWARM_INTENTION:
                self.intention[(sysid, msg.target_sysid)] = {
                    "speed_mean_mps": msg.speed_mean_mps, "speed_var": msg.speed_var,
                    "curvature_mean_per_m": msg.curvature_mean_per_m,
                    "curvature_var": msg.curvature_var, "mean_hold_s": msg.mean_hold_s,
                    "segments": msg.segments}
            elif msg.name == b"avoid":  # NAMED_VALUE_INT (char arrays unpack as bytes)
                active = msg.value != 0
                if active != self._avoiding.get(sysid, False):
                    kind = "avoidance_start" if active else "avoidance_end"
                    self.event(tick * self.scn.run.dt_s, kind, sysid=sysid,
                               protocol=self.scn.onboard.avoidance)
                self._avoiding[sysid] = active
                self.avoidance_ticks[sysid] = self.avoidance_ticks.get(sysid, 0) + active

    def _collisions(self, tick: int) -> None:
        """Pairs at distance <= collide_m this tick (judged from truth, cyclic on a torus)."""
        xy = self._tick_xy.pop(tick, {})
        ids = sorted(xy)
        colliding = set()
        if len(ids) >= 2:
            pos = np.array([xy[i] for i in ids])
            iu = pairs_of(len(ids))
            dx, dy = pair_deltas(pos, self.scn.world.airspace.torus_m)
            dist = np.hypot(dx, dy)
            for k in np.flatnonzero(dist <= self.scn.onboard.collide_m):
                pair = (ids[iu[0][k]], ids[iu[1][k]])
                colliding.add(pair)
                if pair not in self._colliding:
                    self.event(tick * self.scn.run.dt_s, "collision", sysids=list(pair),
                               distance_m=round(float(dist[k]), 6))
        self.collision_ticks += bool(colliding)
        self._colliding = colliding

    def _telemetry(self, sysid: int, payload: bytes) -> None:
        """Count the valid telemetry frames by type (checksums checked, not fully decoded)."""
        track = self.tracks[sysid]
        for msgid, raw in scan(payload, track.decode):
            track.telemetry[mav.mavlink_map[msgid].msgname] += 1
            if msgid == mav.MAVLINK_MSG_ID_NAMED_VALUE_INT:
                for msg in decode(raw):
                    if msg.name.rstrip("\x00") == "sig_rej":
                        track.signing_rejected = msg.value

    def _truth(self, tick: int, sysid: int, payload: bytes) -> None:
        track = self.tracks[sysid]
        t_s = tick * self.scn.run.dt_s
        truth = decode_truth(payload, track.decode)
        if truth is None:
            return
        msg = truth.body
        row = (tick, t_s, sysid, msg.x_m, msg.y_m, msg.z_m, msg.heading_rad,
               msg.speed_mps, msg.turn_rate_rps, msg.control_mode, msg.gps_fix)
        self.truth_csv.add(row)
        if sysid in self._dynamics:
            self.dynamics_csv.add((tick, t_s, sysid, msg.drag_per_s, msg.accel_east_mps2,
                                   msg.accel_north_mps2))
        for path, who, col in self._vehicle_series:
            if who == sysid:
                self.series[path].append((t_s, float(row[col])))
        self._tick_xy.setdefault(tick, {})[sysid] = (msg.x_m, msg.y_m)
        if self.game is not None and sysid in (self.scn.game.pursuer, self.scn.game.evader):
            self._game_bodies.setdefault(tick, {})[sysid] = msg
        self.estimates.truth(tick, sysid, msg.x_m, msg.y_m, msg.heading_rad)
        self._track(track, tick, t_s, sysid, msg)
        for p in truth.plates:
            self.plate_csv.add((tick, t_s, sysid, p.plate_id, p.peer_sysid, p.heading_rad,
                                p.plate_rate_rps))

    def _track(self, track: VehicleTrack, tick: int, t_s: float, sysid: int, msg) -> None:
        xy = (msg.x_m, msg.y_m)
        if track.last_xy is not None:
            box = self.scn.world.airspace.torus_m
            dx = torus_delta(xy[0] - track.last_xy[0], box)
            dy = torus_delta(xy[1] - track.last_xy[1], box)
            track.distance_m += math.hypot(dx, dy)
        track.last_xy = xy
        track.samples += 1
        track.speed_sum_mps += msg.speed_mps
        fix = bool(msg.gps_fix)
        track.gps_fix_ticks += fix
        if track.gps_fix is not None and fix != track.gps_fix:
            self.event(t_s, "gps_denied" if not fix else "gps_restored", sysid=sysid)
        elif track.gps_fix is None and not fix:
            self.event(t_s, "gps_denied", sysid=sysid)
        track.gps_fix = fix

    def vehicle_lost(self, sysid: int, t_s: float, reason: str) -> None:
        track = self.tracks.get(sysid)
        if track is not None and track.lost_at_s is None:
            track.lost_at_s = t_s
        self.event(t_s, "vehicle_lost", sysid=sysid, reason=reason)

    def node_lost(self, node: str, t_s: float, reason: str) -> None:
        self.event(t_s, "node_lost", node=node, reason=reason)

    # ---------------------------------------------------------------- results
    def metrics(self, *, mode: str, wall_s: float, interrupted: bool = False) -> dict[str, Any]:
        run = self.scn.run
        ticks = self.ticks_closed
        sim_s = ticks * run.dt_s
        tracks = sorted(self.tracks.items())
        vehicles = {str(sysid): tr.metrics() for sysid, tr in tracks}
        telemetry = {str(sysid): tr.telemetry_metrics(run.dt_s) for sysid, tr in tracks}
        out: dict[str, Any] = {
            "scenario": run.name, "seed": run.seed, "mode": mode, "dt_s": run.dt_s,
            "duration_s": run.duration_s, "ticks": ticks, "sim_s": sim_s,
            "wall_s": wall_s, "real_time_factor": sim_s / wall_s if wall_s > 0 else 0.0,
            "interrupted": interrupted,
            "vehicles": vehicles, "telemetry": telemetry,
        }
        out["airspace"] = {
            "collision_probability": self.collision_ticks / ticks if ticks else 0.0,
            "collision_steps": self.collision_ticks,
            "avoidance_ratio": {str(s): n / ticks for s, n in sorted(self.avoidance_ticks.items())}
            if ticks else {},
        }
        if self.estimates.tracks:
            out["estimation"] = {f"{i}/{j}": tr.metrics()
                                 for (i, j), tr in sorted(self.estimates.tracks.items())}
        if self.intention:
            out["intention"] = {f"{i}/{j}": v for (i, j), v in sorted(self.intention.items())}
        if self.learning:
            out["learning"] = {f"{i}/{j}": v for (i, j), v in sorted(self.learning.items())}
        if self.formation is not None:
            out["cooperative"] = self.formation.metrics()
        if self.game is not None:
            out["game"] = self.game.metrics()
        links = self.link_stats.metrics()
        if links:
            out["links"] = links
        if self.late:
            out["late_acks"] = dict(sorted(self.late.items()))
            out["late_ticks"] = self.late_ticks
        return out

    def evaluate(self, metrics: dict[str, Any]) -> list[Outcome]:
        """Check the scenario's expectations; their outcomes go into ``metrics``."""
        outcomes = check_all(self.scn.expect, metrics, sorted(self.events,
                                                              key=lambda e: e["t_s"]),
                             self.series)
        if outcomes:
            metrics["expectations"] = [o.to_json() for o in outcomes]
        return outcomes

    def write(self, metrics: dict[str, Any]) -> None:
        if self.out_dir is None:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.out_dir / "metrics.json", metrics)
        for stream in (self.truth_csv, self.plate_csv, self.estimates.csv, self.formation_csv,
                       self.dynamics_csv, self.events_file):
            stream.close()


#: the fields of metrics.json that depend on the wall clock, the recorder's and the
#: launcher's (left out wherever runs are compared: digests, batch statistics, parity tests)
WALL_CLOCK_FIELDS = ("wall_s", "real_time_factor", "startup_s", "barrier", "late_acks",
                     "late_ticks")
