"""The Rerun recorder's scene: what each payload draws, and on which entity (`RerunRecorder`).

Pure of any bus and process: ``ground.rerun.node`` feeds it the truth, the link
table, the onboard reports and the events as they arrive; the entity paths are
listed in that module's docstring and in the README.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections import defaultdict, deque

import numpy as np

from comms.angles import wrap_angle
from comms.channel import table_from_bytes
from comms.codec import values
from comms.dialect import swarmlink as mav
from comms.scenario import Scenario
from comms.timebase import tick_at, ticks_in
from comms.truth import decode_truth
from comms.units import seconds
from ground.record.formation_monitor import FormationMonitor
from ground.rerun.columns import FLUSH_LIVE_S, FLUSH_S, ColumnBatcher
from ground.rerun.coverage import Coverage
from ground.rerun.style import (
    ESTIMATE_MARKER_UI,
    FORMATION_EDGE_UI,
    GPS_DENIED,
    LINK_DOWN,
    UAV_MARKER_UI,
    beam_fan,
    break_at_wraps,
    event_line,
    legend,
    link_groups,
    rssi_colours,
    sigma_ellipse,
    uav_colour,
)

log = logging.getLogger(__name__)
_ESTIMATE = (mav.MAVLINK_MSG_ID_SWARM_ESTIMATE,)

FAN_RANGE_M = 40.0  # drawn length of an antenna's beam fan
TRAIL_TICKS = 300  # trail length (30 s at 10 Hz), re-logged every TRAIL_EVERY ticks
TRAIL_EVERY = 10
# a link table waits this long (sim time) for its tick's positions, which only a lost
# vehicle's never send: a wait of 5 ticks was not enough once under the full test suite
# (a tick was drawn without its strip), as the recorder's callbacks for different keys
# come in no fixed order and a loaded machine spreads them out
LINK_LAG_S = 10.0

class RerunRecorder:
    """Turns stamped payloads into Rerun log calls (thread-safe, one lock)."""

    def __init__(self, rr, rec, scn: Scenario, live: bool = False) -> None:
        self.rr, self.rec, self.scn = rr, rec, scn
        self.columns = ColumnBatcher(rr, rec, scn.run.dt_s, FLUSH_LIVE_S if live else FLUSH_S)
        self.lock = threading.Lock()
        self.dt = scn.run.dt_s
        self.links = scn.links()
        self.trails: dict[int, deque] = defaultdict(lambda: deque(maxlen=TRAIL_TICKS))
        self.t0 = time.monotonic()
        self.logged_ticks = 0
        self.positions: dict[int, dict[int, tuple]] = defaultdict(dict)  # tick -> sysid -> xyz
        self.leader = scn.cooperative.leader if scn.cooperative.enabled else None
        self.leader_heading: dict[int, float] = {}  # tick -> the leader's true heading
        self.dynamics = {v.sysid for v in scn.vehicles if v.dynamics.enabled}
        self.players = (scn.game.pursuer, scn.game.evader) if scn.game.enabled else ()
        self.pending_links: dict[int, np.ndarray] = {}  # tick -> link table awaiting positions
        self.expected = set(scn.sysids)  # vehicles whose positions a tick's strips wait for
        self.link_lag_ticks = ticks_in(LINK_LAG_S, scn.run.dt_s, minimum=5)
        self.latest: dict[int, tuple] = {}
        airspace = scn.world.airspace
        self.box_m = airspace.torus_m
        self.truth_samples = 0
        self.last_estimate: dict[int, int] = {}  # observer -> last tick of its own estimate
        self.coverage = Coverage(scn.sysids, scn.run.ticks, scn.onboard.companions)
        # the main lobe out to the first null of the datasheet pattern (68 deg for 8 x 0.1)
        n, d = scn.antenna.elements, scn.antenna.spacing_wavelengths
        cos_null = 1.0 - 1.0 / (2.0 * n * d)
        self.half_beam_rad = math.acos(cos_null) if -1.0 <= cos_null <= 1.0 else math.pi / 2
        self.fan_offsets = np.linspace(-self.half_beam_rad, self.half_beam_rad, 9)
        ellipse = np.linspace(0.0, 2.0 * math.pi, 33)
        self.unit_circle = np.stack([np.cos(ellipse), np.sin(ellipse)])  # (2, 33)
        ring = np.linspace(0, 2 * math.pi, 49)
        self.circle = np.stack([np.cos(ring), np.sin(ring), np.zeros_like(ring)], 1) \
            * scn.onboard.sense_m if scn.onboard.avoidance != "none" else None
        names = [f"{a}->{b}" for a, b in self.links]
        # a link is steerable when its receiver has an antenna for that peer: the others'
        # "pointing error" is noise over +-180 deg, so they are left out of that plot
        mounted = {(v.sysid, m.peer) for v in scn.vehicles for m in v.antennas}
        self.steerable = np.array([(b, a) in mounted for a, b in self.links], dtype=bool)
        # more than a few links: one plot per receiving UAV (`ground.rerun.style.link_groups`)
        self.groups = [(suffix, np.array(idx, dtype=int),
                        np.array([k for k in idx if self.steerable[k]], dtype=int))
                       for suffix, idx in link_groups(self.links).items()]
        for suffix, idx, steer in self.groups:
            rec.log(f"plots/links/rssi_dbm{suffix}",
                    rr.SeriesLines(names=[*(names[k] for k in idx), "sensitivity"]),
                    static=True)
            rec.log(f"plots/links/delivered_ratio{suffix}",
                    rr.SeriesLines(names=[names[k] for k in idx]), static=True)
            rec.log(f"plots/links/pointing_error_deg{suffix}",
                    rr.SeriesLines(names=[names[k] for k in steer]), static=True)
        window = ticks_in(1.0, scn.run.dt_s)  # ticks in the sliding second
        self.delivery = deque(maxlen=window)  # (delivered, dropped) arrays of the last second
        airspace = scn.world.airspace
        if airspace.kind == "torus":  # the box the UAVs wrap around in
            b, z = airspace.size_m, float(np.mean([v.start.alt_m for v in scn.vehicles]))
            rec.log("world/airspace", rr.LineStrips3D(
                [[(0, 0, z), (b, 0, z), (b, b, z), (0, b, z), (0, 0, z)]],
                colors=[(200, 200, 200)]), static=True)
        rec.log("legend", rr.TextDocument(legend(scn), media_type="text/markdown"), static=True)
        self.formation = FormationMonitor(scn) if scn.cooperative.enabled else None
        self.followers = [f.sysid for f in scn.cooperative.followers]
        if self.formation is not None:
            rec.log("plots/formation/error_m",
                    rr.SeriesLines(names=[f"follower {f}" for f in self.followers],
                                   colors=[uav_colour(f) for f in self.followers]), static=True)
        for i, zone in enumerate(scn.radio.blockage):
            ring = [(x, y, 0.0) for x, y in zone.polygon] + [(*zone.polygon[0], 0.0)]
            rec.log(f"world/blockage/{i}", rr.LineStrips3D([ring], colors=[(120, 120, 120)]),
                    static=True)

    def _time(self, tick: int) -> None:
        self.rec.set_time("tick", sequence=tick)
        self.rec.set_time("sim_time", duration=tick * self.dt)

    def truth(self, sysid: int, tick: int, payload: bytes) -> None:
        rr = self.rr
        truth = decode_truth(payload)
        if truth is None:
            return
        body, plates = truth
        p = (body.x_m, body.y_m, body.z_m)
        add = self.columns.add
        with self.lock:
            self.truth_samples += 1
            self.coverage.mark_truth(sysid, tick)
            self.positions[tick][sysid] = p
            if sysid == self.leader:
                self.leader_heading[tick] = body.heading_rad
            self.latest[sysid] = p
            if tick in self.pending_links:
                self._draw_links(tick)
            own = uav_colour(sysid)
            colour = own if body.gps_fix else GPS_DENIED  # red while GPS is denied
            add(f"world/uav/{sysid}", rr.Points3D, tick, "positions", positions=[p],
                radii=[UAV_MARKER_UI], colors=[colour], labels=[f"UAV {sysid}"])
            if plates:
                vec = [(30 * math.cos(m.heading_rad), 30 * math.sin(m.heading_rad), 0.0)
                       for m in plates]
                add(f"world/uav/{sysid}/antenna", rr.Arrows3D, tick, "vectors", vectors=vec,
                    origins=[p], labels=[f"to {m.peer_sysid}" for m in plates])
                add(f"world/uav/{sysid}/beam", rr.LineStrips3D, tick, "strips",
                    strips=[beam_fan(p, m.heading_rad, self.fan_offsets, FAN_RANGE_M)
                            for m in plates],
                    colors=[(*own, 140)])
            if sysid in self.dynamics:  # the drag's truth: never onboard, here and plotted
                add(f"plots/dynamics/{sysid}/drag_per_s", rr.Scalars, tick, "scalars",
                    scalars=[body.drag_per_s])
            if self.players and sysid in self.players:  # [game]: the true distance
                at = self.positions[tick]
                if all(s in at for s in self.players):
                    a, b = (at[s] for s in self.players)
                    add("plots/game/distance_m", rr.Scalars, tick, "scalars",
                        scalars=[math.hypot(a[0] - b[0], a[1] - b[1])])
            if self.circle is not None:
                add(f"world/uav/{sysid}/sensing", rr.LineStrips3D, tick, "strips",
                    strips=[self.circle + np.array(p)], colors=[(160, 160, 160)])
            trail = self.trails[sysid]
            trail.append(p)
            if tick % TRAIL_EVERY == 0 and len(trail) > 1:
                add(f"world/uav/{sysid}/trail", rr.LineStrips3D, tick, "strips",
                    strips=break_at_wraps(np.array(trail), self.box_m), colors=[own])

    def link_table(self, tick: int, payload: bytes) -> None:
        """The link plots at once; the link strips once that tick's positions are all in.

        Truth and link tables arrive on different keys in no fixed order, so a tick's
        strips wait (keyed by the stamp) for every vehicle still in the run to report
        that tick; a table LINK_LAG_S behind the newest, or left at the end, is drawn
        with the positions that came (a lost vehicle's never do).
        """
        rr = self.rr
        table = table_from_bytes(payload)
        active = table["active"].astype(bool)
        add = self.columns.add
        with self.lock:
            rssi = np.where(active, table["rssi_dbm"], np.nan)
            self.delivery.append((table["delivered"].astype(float),
                                  table["dropped"].astype(float)))
            got = sum(d for d, _ in self.delivery)
            sent = got + sum(x for _, x in self.delivery)
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.where(sent > 0, got / sent, np.nan)
            error = np.where(active, np.degrees(wrap_angle(table["pointing_error_rad"])), np.nan)
            sensitivity = self.scn.radio.sensitivity_dbm
            for suffix, idx, steer in self.groups:
                add(f"plots/links/rssi_dbm{suffix}", rr.Scalars, tick, "scalars",
                    scalars=np.append(rssi[idx], sensitivity))
                add(f"plots/links/delivered_ratio{suffix}", rr.Scalars, tick, "scalars",
                    scalars=ratio[idx])
                add(f"plots/links/pointing_error_deg{suffix}", rr.Scalars, tick, "scalars",
                    scalars=error[steer])
            wall = time.monotonic() - self.t0
            if wall > 0:
                add("plots/run/real_time_factor", rr.Scalars, tick, "scalars",
                    scalars=[tick * self.dt / wall])
            self.pending_links[tick] = table
            self.coverage.mark_links(tick)
            self._draw_links(tick)
            for old in [t for t in self.pending_links if t < tick - self.link_lag_ticks]:
                self._draw_links(old, force=True)
            self.logged_ticks = max(self.logged_ticks, tick + 1)
            self.columns.tick_done(tick)

    def _draw_links(self, tick: int, force: bool = False) -> None:
        """``world/links`` of ``tick``: one strip per pair with an active link, coloured by
        the better direction's margin over the sensitivity, grey when both are below it.
        Under the lock; waits (returns) unless every expected position is in or ``force``."""
        table = self.pending_links.get(tick)
        xyz = self.positions.get(tick, {})
        if table is None or not (force or self.expected <= xyz.keys()):
            return
        del self.pending_links[tick]
        self.positions.pop(tick, None)
        for old in [t for t in self.positions if t < tick - self.link_lag_ticks
                    and t not in self.pending_links]:
            del self.positions[old]
            self.leader_heading.pop(old, None)
        sensitivity = self.scn.radio.sensitivity_dbm
        best: dict[tuple[int, int], float] = {}
        for k in np.flatnonzero(table["active"]):
            a, b = int(table["tx"][k]), int(table["rx"][k])
            pair = (min(a, b), max(a, b))
            best[pair] = max(best.get(pair, -np.inf), float(table["rssi_dbm"][k]))
        strips, colours = [], []
        for (a, b), rssi in sorted(best.items()):
            if a in xyz and b in xyz:
                strips.append([xyz[a], xyz[b]])
                colours.append(rssi_colours(np.array([rssi]), sensitivity)[0]
                               if rssi >= sensitivity else LINK_DOWN)
        self.columns.add("world/links", self.rr.LineStrips3D, tick, "strips",
                         strips=np.array(strips, dtype=float).reshape(-1, 2, 3),  # packable
                         colors=np.array(colours, dtype=np.uint8).reshape(-1, 4))
        if self.formation is not None:
            self._draw_formation(tick, table, xyz)

    def _draw_formation(self, tick: int, table: np.ndarray, xyz: dict[int, tuple]) -> None:
        """The live graph's edges over the swarm, the formation errors and lambda_R."""
        view, _events = self.formation.step(tick, table, {s: p[:2] for s, p in xyz.items()},
                                            self.leader_heading.pop(tick, None))
        add, rr = self.columns.add, self.rr
        edges = [(j, i) for j, i in view.edges if j in xyz and i in xyz]
        add("world/formation", rr.Arrows3D, tick, "vectors",
            origins=np.array([xyz[j] for j, _ in edges], dtype=float).reshape(-1, 3),
            vectors=np.array([np.subtract(xyz[i], xyz[j]) for j, i in edges],
                             dtype=float).reshape(-1, 3),
            colors=np.array([uav_colour(j) for j, _ in edges], dtype=np.uint8).reshape(-1, 3),
            radii=[FORMATION_EDGE_UI])
        add("plots/formation/error_m", rr.Scalars, tick, "scalars",
            scalars=[view.errors.get(f, np.nan) for f in self.followers])
        if view.margins is not None:
            add("plots/formation/lambda_r", rr.Scalars, tick, "scalars",
                scalars=[view.margins.lambda_r])

    def finish(self) -> None:
        """Draw the link tables still waiting (the run's last ticks), then flush."""
        with self.lock:
            for tick in sorted(self.pending_links):
                self._draw_links(tick, force=True)
            self.columns.flush()

    def onboard(self, observer: int, payload: bytes) -> None:
        """Estimates, at the tick each refers to: a point and its 2-sigma ellipse. Only the
        SWARM_ESTIMATE frames are unpacked (as values: no message objects)."""
        rr = self.rr
        add = self.columns.add
        for _, m in values(payload, ids=_ESTIMATE):
            tick = tick_at(seconds(m.time_usec), self.dt)
            c = m.covariance
            z = self.latest.get(m.target_sysid, (0.0, 0.0, 0.0))[2]
            ring = sigma_ellipse(m.x_m, m.y_m, z, c[0], c[1], c[3], self.unit_circle)
            path = f"world/uav/{observer}/estimate/{m.target_sysid}"
            with self.lock:
                if m.target_sysid == observer:
                    self.last_estimate[observer] = max(tick,
                                                       self.last_estimate.get(observer, -1))
                colour = uav_colour(observer)  # the estimates UAV i makes are in its colour
                add(path, rr.Points3D, tick, "positions", positions=[(m.x_m, m.y_m, z)],
                    radii=[ESTIMATE_MARKER_UI], colors=[colour])
                add(f"{path}/ellipse", rr.LineStrips3D, tick, "strips", strips=[ring],
                    colors=[colour])
                add(f"plots/estimation/{observer}/{m.target_sysid}/position_sd_m", rr.Scalars,
                    tick, "scalars", scalars=[math.sqrt(max(c[0] + c[3], 0.0))])

    def step_time(self, node: str, tick: int, step_us: int) -> None:
        with self.lock:
            self.columns.add(f"plots/nodes/{node}/step_ms", self.rr.Scalars, tick, "scalars",
                             scalars=[step_us / 1000.0])

    def event(self, event: dict) -> None:
        rr = self.rr
        tick = tick_at(event["t_s"], self.dt)
        level = "WARN" if event["kind"] in ("vehicle_lost", "node_lost", "collision",
                                            "link_down") else "INFO"
        with self.lock:
            self._time(tick)
            self.rec.log("events", rr.TextLog(event_line(event), level=level),
                         rr.AnyValues(**{k: json.dumps(v) for k, v in event.items()}))
            if event["kind"] == "vehicle_lost":  # its positions stop: strips stop waiting
                self.expected.discard(event.get("sysid"))
            if event["kind"] == "collision":
                where = [self.latest[s] for s in event.get("sysids", []) if s in self.latest]
                self.rec.log("world/collisions", rr.Points3D(where, radii=[6.0],
                                                             colors=[(255, 0, 0)]))
