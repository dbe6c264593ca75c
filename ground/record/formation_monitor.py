"""The ground's view of cooperative tracking: the live graph, its margins, and formation errors.

Per tick, from the true link table and the truth (both runners feed the same), for a
scenario with a ``[cooperative]`` section:

* the live graph (docs/models.md 8.3): edge j -> i of the designed graph counts while the
  delivered ratio of link j -> i over the last ``window_s`` is at least
  ``delivery_threshold`` (the follower's own test counts j's state reports instead:
  `controllers.formation`); its lambda_R and guaranteed margins (8.1);
* each follower's formation error |p_i - p_leader - c_i| from truth.

The margins are judged once a whole window has passed (before that every edge would read
as down). ``graph_margin_lost`` / ``graph_margin_restored`` are the changes of "a gain
margin is guaranteed", i.e. a spanning tree rooted at a pinned follower exists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comms.geometry import torus_delta
from comms.scenario import Scenario
from controllers.cooperative import Margins, margins
from controllers.formation import DeliveryWindow, designed_graph, live_graph, window_ticks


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
    """One tick of the live graph: its edges (j, i), margins (None before the first whole
    window), and each follower's formation error (followers with truth this tick)."""

    edges: tuple[tuple[int, int], ...]
    margins: Margins | None
    errors: dict[int, float] = field(default_factory=dict)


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
        self.errors = {f: _Errors() for f in self.offsets}
        self.judged = self.guaranteed = self.phase_ok = self.no_tree = 0
        self.lambda_sum, self.lambda_min, self.lambda_last = 0.0, math.inf, math.nan
        self.state: bool | None = None  # a gain margin guaranteed at the last judged tick

    def step(self, tick: int, table: np.ndarray | None,
             xy: dict[int, tuple[float, float]]) -> tuple[FormationTick, list[dict[str, Any]]]:
        """This tick's live graph and errors, and the margin events it causes."""
        if table is not None:
            got, lost = table["delivered"], table["dropped"]
            for w, k in zip(self.windows, self.link_k, strict=True):
                w.add(float(got[k]), float(got[k] + lost[k]))
        live = tuple(e for e, w in zip(self.edges, self.windows, strict=True)
                     if w.ratio >= self.coop.delivery_threshold)
        errors = self._errors(tick, xy)
        if tick + 1 < self.judge_from:
            return FormationTick(live, None, errors), []
        m = margins(live_graph(self.coop, set(live)))
        self.judged += 1
        ok = m.gain_margin_low is not None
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
                           "edges_down": down})
        self.state = ok
        return FormationTick(live, m, errors), events

    def _errors(self, tick: int, xy: dict[int, tuple[float, float]]) -> dict[int, float]:
        lead = xy.get(self.coop.leader)
        if lead is None:
            return {}
        late = tick >= self.scn.run.ticks // 2
        out = {}
        for f, (cx, cy) in self.offsets.items():
            if f not in xy:
                continue
            d = np.array([xy[f][0] - lead[0] - cx, xy[f][1] - lead[1] - cy])
            if self.box_m is not None:
                d = torus_delta(d, self.box_m)
            out[f] = float(math.hypot(d[0], d[1]))
            self.errors[f].add(out[f], late)
        return out

    def metrics(self) -> dict[str, Any]:
        n, dt = self.judged, self.scn.run.dt_s
        return {
            "design": self.coop.design, "leader": self.coop.leader,
            "designed": self.designed.to_json(),
            "followers": {str(f): e.to_json() for f, e in sorted(self.errors.items())},
            "lambda_r": {"mean": self.lambda_sum / n if n else None,
                         "min": self.lambda_min if n else None,
                         "final": self.lambda_last if n else None},
            "margin_guaranteed_ratio": self.guaranteed / n if n else None,
            "phase_margin_ratio": self.phase_ok / n if n else None,
            "no_spanning_tree_s": self.no_tree * dt,
            "judged_s": n * dt,
        }


def row(tick: int, dt_s: float, view: FormationTick, followers: list[int]) -> tuple:
    """A ``formation.csv`` row: tick, t_s, lambda_R, spanning tree, margins, live edges,
    and each follower's error (nan where unknown)."""
    m = view.margins
    nan = math.nan
    head = (tick, tick * dt_s) + ((nan, -1, nan, nan) if m is None else (
        m.lambda_r, int(m.spanning_tree),
        nan if m.phase_margin_deg is None else m.phase_margin_deg,
        nan if m.gain_margin_low is None else m.gain_margin_low))
    return head + (len(view.edges),) + tuple(view.errors.get(f, nan) for f in followers)


def columns(followers: list[int]) -> tuple[str, ...]:
    return ("tick", "t_s", "lambda_r", "spanning_tree", "phase_margin_deg", "gain_margin_low",
            "live_edges") + tuple(f"error_m_{f}" for f in followers)
