"""The ground's view of cooperative tracking: the live graph, its margins, and formation errors.

Per tick, from the true link table and the truth (both runners feed the same), for a
scenario with a ``[cooperative]`` section:

* the live graph (docs/models.md 8.3): edge j -> i of the designed graph counts while the
  delivered ratio of link j -> i over the last ``window_s`` is at least
  ``delivery_threshold`` (the follower's own test counts j's state reports instead:
  `controllers.formation`); its lambda_R and the continuous guarantee (8.1), and the
  exact margins of the loop as the companions run it on that graph: the designed gains,
  sampled every ``run.dt_s``, neighbours one tick late (8.4, `controllers.formation.
  loop_margins`, computed once per distinct live graph);
* each follower's formation error |p_i - p_leader - c_i| from truth (``frame = "leader"``:
  c_i rotated by the leader's true heading).

The margins are judged once a whole window has passed (before that every edge would read
as down). ``graph_margin_lost`` / ``graph_margin_restored`` are the changes of "the loop as
it runs has margins", i.e. its sampled closed loop is stable on the live graph (without a
spanning tree rooted at a pinned follower some agent hears no one and it is not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comms.geometry import torus_delta
from comms.scenario import Scenario
from controllers.cooperative import Margins, margins
from controllers.formation import (
    DeliveryWindow,
    designed_graph,
    live_graph,
    loop_margins,
    window_ticks,
)
from controllers.sampled import SampledMargins


@dataclass
class _Errors:
    total: float = 0.0
    count: int = 0
    worst: float = 0.0
    last: float = math.nan
    late_total: float = 0.0  # over the second half of the run
    late_count: int = 0

    def add(self, e: float, late: bool) -> None:
        self.total += e
        self.count += 1
        self.worst = max(self.worst, e)
        self.last = e
        if late:
            self.late_total += e
            self.late_count += 1

    def to_json(self) -> dict[str, Any]:
        return {"mean_error_m": self.total / self.count if self.count else None,
                "max_error_m": self.worst if self.count else None,
                "final_error_m": self.last if self.count else None,
                "second_half_mean_error_m": self.late_total / self.late_count
                if self.late_count else None,
                "samples": self.count}


@dataclass(frozen=True)
class FormationTick:
    """One tick of the live graph: its edges (j, i), margins (continuous guarantee and the
    sampled loop's; None before the first whole window), and each follower's formation
    error (followers with truth this tick)."""

    edges: tuple[tuple[int, int], ...]
    margins: Margins | None
    errors: dict[int, float] = field(default_factory=dict)
    sampled: SampledMargins | None = None


class FormationMonitor:
    """Accumulates a run's live graph and formation errors; `step` once per tick, in order."""

    def __init__(self, scn: Scenario) -> None:
        self.scn = scn
        coop = self.coop = scn.cooperative
        self.edges = sorted({(j, f.sysid) for f in coop.followers for j in f.hears})
        index = {link: k for k, link in enumerate(scn.links())}
        self.link_k = [index[e] for e in self.edges]
        self.windows = [DeliveryWindow(window_ticks(scn)) for _ in self.edges]
        self.judge_from = window_ticks(scn)
        self.offsets = {f.sysid: (f.offset.x_m, f.offset.y_m) for f in coop.followers}
        airspace = scn.world.airspace
        self.box_m = airspace.torus_m
        self.designed = margins(designed_graph(coop))
        self.designed_sampled = loop_margins(coop, designed_graph(coop), scn.run.dt_s)
        self._sampled: dict[tuple[tuple[int, int], ...], tuple[Margins, SampledMargins]] = {}
        self.errors = {f: _Errors() for f in self.offsets}
        self.judged = self.guaranteed = self.phase_ok = self.no_tree = 0
        self.lambda_sum, self.lambda_min, self.lambda_last = 0.0, math.inf, math.nan
        self.phase_sum, self.phase_min = 0.0, math.inf  # sampled, over ticks with a margin
        self.state: bool | None = None  # the sampled loop stable at the last judged tick

    def step(self, tick: int, table: np.ndarray | None, xy: dict[int, tuple[float, float]],
             leader_heading_rad: float | None = None
             ) -> tuple[FormationTick, list[dict[str, Any]]]:
        """This tick's live graph and errors, and the margin events it causes
        (``leader_heading_rad``: the leader's true heading, for ``frame = "leader"``)."""
        if table is not None:
            got, lost = table["delivered"], table["dropped"]
            for w, k in zip(self.windows, self.link_k, strict=True):
                w.add(float(got[k]), float(got[k] + lost[k]))
        live = tuple(e for e, w in zip(self.edges, self.windows, strict=True)
                     if w.ratio >= self.coop.delivery_threshold)
        errors = self._errors(tick, xy, leader_heading_rad)
        if tick + 1 < self.judge_from:
            return FormationTick(live, None, errors), []
        m, sampled = self._margins(live)
        self.judged += 1
        ok = sampled.phase_margin_deg is not None
        if ok:
            self.phase_sum += sampled.phase_margin_deg
            self.phase_min = min(self.phase_min, sampled.phase_margin_deg)
        self.guaranteed += ok
        self.phase_ok += m.phase_margin_deg is not None
        self.no_tree += not m.spanning_tree
        self.lambda_sum += m.lambda_r
        self.lambda_min = min(self.lambda_min, m.lambda_r)
        self.lambda_last = m.lambda_r
        events = []
        if self.state is not None and ok != self.state:
            down = [f"{j}->{i}" for j, i in self.edges if (j, i) not in live]
            events.append({"t_s": round(tick * self.scn.run.dt_s, 9),
                           "kind": "graph_margin_restored" if ok else "graph_margin_lost",
                           "lambda_r": round(m.lambda_r, 9), "spanning_tree": m.spanning_tree,
                           "sampled_radius": round(sampled.radius, 9),
                           "sampled_phase_margin_deg": None if not ok
                           else round(sampled.phase_margin_deg, 6),
                           "edges_down": down})
        self.state = ok
        return FormationTick(live, m, errors, sampled), events

    def _margins(self, live: tuple[tuple[int, int], ...]) -> tuple[Margins, SampledMargins]:
        """The live graph's continuous and sampled margins, once per distinct graph."""
        if live not in self._sampled:
            graph = live_graph(self.coop, set(live))
            self._sampled[live] = (margins(graph),
                                   loop_margins(self.coop, graph, self.scn.run.dt_s))
        return self._sampled[live]

    def _errors(self, tick: int, xy: dict[int, tuple[float, float]],
                leader_heading_rad: float | None) -> dict[int, float]:
        lead = xy.get(self.coop.leader)
        if lead is None or (self.coop.frame == "leader" and leader_heading_rad is None):
            return {}
        late = tick >= self.scn.run.ticks // 2
        out = {}
        for f, (cx, cy) in self.offsets.items():
            if f not in xy:
                continue
            if self.coop.frame == "leader":
                c, s = math.cos(leader_heading_rad), math.sin(leader_heading_rad)
                cx, cy = c * cx - s * cy, s * cx + c * cy
            d = np.array([xy[f][0] - lead[0] - cx, xy[f][1] - lead[1] - cy])
            if self.box_m is not None:
                d = torus_delta(d, self.box_m)
            out[f] = float(math.hypot(d[0], d[1]))
            self.errors[f].add(out[f], late)
        return out

    def metrics(self) -> dict[str, Any]:
        n, dt = self.judged, self.scn.run.dt_s
        return {
            "design": self.coop.design, "plant": self.coop.plant, "frame": self.coop.frame,
            "leader": self.coop.leader,
            "designed": {**self.designed.to_json(),
                         "sampled": self.designed_sampled.to_json()},
            "followers": {str(f): e.to_json() for f, e in sorted(self.errors.items())},
            "lambda_r": {"mean": self.lambda_sum / n if n else None,
                         "min": self.lambda_min if n else None,
                         "final": self.lambda_last if n else None},
            "margin_guaranteed_ratio": self.guaranteed / n if n else None,
            "sampled_phase_margin_deg": {
                "mean": self.phase_sum / self.guaranteed if self.guaranteed else None,
                "min": self.phase_min if self.guaranteed else None},
            "phase_margin_ratio": self.phase_ok / n if n else None,
            "no_spanning_tree_s": self.no_tree * dt,
            "judged_s": n * dt,
        }


def row(tick: int, dt_s: float, view: FormationTick, followers: list[int]) -> tuple:
    """A ``formation.csv`` row: tick, t_s, lambda_R, spanning tree, the continuous margins,
    the sampled loop's (radius, phase, lower and upper gain), live edges, and each
    follower's error (nan where unknown or none)."""
    m, sm = view.margins, view.sampled
    nan = math.nan

    def num(v):
        return nan if v is None else v

    head = (tick, tick * dt_s) + ((nan, -1, nan, nan) if m is None else (
        m.lambda_r, int(m.spanning_tree), num(m.phase_margin_deg), num(m.gain_margin_low)))
    head += (nan,) * 4 if sm is None else (sm.radius, num(sm.phase_margin_deg),
                                           num(sm.gain_margin_low), num(sm.gain_margin_high))
    return head + (len(view.edges),) + tuple(view.errors.get(f, nan) for f in followers)


def columns(followers: list[int]) -> tuple[str, ...]:
    return ("tick", "t_s", "lambda_r", "spanning_tree", "phase_margin_deg", "gain_margin_low",
            "sampled_radius", "sampled_phase_margin_deg", "sampled_gain_margin_low",
            "sampled_gain_margin_high", "live_edges") + tuple(f"error_m_{f}" for f in followers)
