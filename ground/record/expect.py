"""Expectations (``[[expect]]``): checked against a run's metrics, events and time series.

Each check reports what it found, so a failing scenario test says why:
``links.2->1.delivered_ratio >= 0.9: found 0.42``.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Any

from comms.channel import LINK_DTYPE
from comms.scenario import Expect, Scenario
from comms.scenario.actions import EventExpect, MetricExpect, SeriesExpect

#: the truth.csv columns a ``vehicles.<sysid>.<column>`` series may name (after tick, t_s,
#: sysid), in the order the recorder's truth rows have them
VEHICLE_SERIES = ("x_m", "y_m", "z_m", "heading_rad", "speed_mps", "turn_rate_rps",
                  "control_mode", "gps_fix")
SERIES_FORMS = ("links.<tx>-><rx>.<field of the link table>, vehicles.<sysid>.<truth column>, "
                "cooperative.lambda_r, cooperative.phase_margin_deg (the sampled loop's), "
                "cooperative.worst_error_m or "
                "cooperative.error_m.<follower sysid>")
OPS = {"<": operator.lt, "<=": operator.le, "==": operator.eq, "!=": operator.ne,
       ">=": operator.ge, ">": operator.gt}


@dataclass(frozen=True)
class Outcome:
    expect: str
    passed: bool
    found: Any

    def to_json(self) -> dict[str, Any]:
        return {"expect": self.expect, "passed": self.passed, "found": self.found}


def metric_value(metrics: dict[str, Any], path: str) -> Any:
    """``a.b.c`` into nested dicts; raises KeyError naming the missing part."""
    node: Any = metrics
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(part)
        node = node[part]
    return node


def _compare(op: str, found: Any, value: Any) -> bool:
    try:
        return bool(OPS[op](found, value))
    except TypeError:
        return False


def _event_matches(e: dict[str, Any], x: EventExpect) -> bool:
    if e.get("kind") != x.event:
        return False
    if x.sysid is not None:
        who = {e.get("sysid"), e.get("tx"), e.get("rx"), *e.get("sysids", [])}
        if x.sysid not in who:
            return False
    if x.between_s is not None and not x.between_s[0] <= e["t_s"] <= x.between_s[1]:
        return False
    return True


def series_stat(stat: str, samples: list[float]) -> float:
    """One of `comms.scenario.SERIES_STATS` of a non-empty series."""
    if stat == "mean":
        return sum(samples) / len(samples)
    if stat == "min":
        return min(samples)
    if stat == "max":
        return max(samples)
    size = sorted(abs(v) for v in samples)
    if stat == "abs_mean":
        return sum(size) / len(size)
    return size[math.ceil(0.95 * len(size)) - 1]  # abs_p95


def check(x: Expect, metrics: dict[str, Any], events: list[dict[str, Any]],
          series: dict[str, list[tuple[float, float]]]) -> Outcome:
    label = x.describe()
    if isinstance(x, MetricExpect):
        try:
            found = metric_value(metrics, x.metric)
        except KeyError as exc:
            return Outcome(label, False, f"no metric {x.metric} (missing {exc.args[0]!r})")
        return Outcome(label, _compare(x.op, found, x.value), found)
    if isinstance(x, EventExpect):
        hits = [e for e in events if _event_matches(e, x)]
        if x.count is not None:
            return Outcome(label, len(hits) == x.count, len(hits))
        return Outcome(label, bool(hits), [e["t_s"] for e in hits] or "no such event")
    samples = [v for t, v in series.get(x.series, []) if x.between_s[0] <= t <= x.between_s[1]]
    if not samples:
        return Outcome(label, False, f"no samples of {x.series} in the window")
    found = series_stat(x.stat, samples)
    return Outcome(label, _compare(x.op, found, x.value), found)


def check_all(expects, metrics, events, series) -> list[Outcome]:
    return [check(x, metrics, events, series) for x in expects]


def series_source(path: str, links: tuple[tuple[int, int], ...], sysids: tuple[int, ...],
                  followers: tuple[int, ...]) -> tuple[str, Any] | None:
    """Where the recorder takes series ``path`` from: ("links", (link index, field)),
    ("vehicles", (sysid, column)) or ("cooperative", path); None if no part of the run
    records it (the one place that decides, for the recorder and for ``check``)."""
    kind, _, rest = path.partition(".")
    who, _, name = rest.rpartition(".")
    link_index = {f"{a}->{b}": k for k, (a, b) in enumerate(links)}
    if kind == "links" and who in link_index and name in LINK_DTYPE.names:
        return "links", (link_index[who], name)
    if kind == "vehicles" and who.isdigit() and int(who) in sysids and name in VEHICLE_SERIES:
        return "vehicles", (int(who), name)
    if kind == "cooperative" and (rest in ("lambda_r", "phase_margin_deg", "worst_error_m")
                                  or (who == "error_m" and name.isdigit()
                                      and int(name) in followers)):
        return "cooperative", path
    return None


def _named(scn: Scenario, path: str) -> str | None:
    """What a metric path names that the scenario does not have (a vehicle or a link)."""
    kind, _, rest = path.partition(".")
    who = rest.split(".", 1)[0]
    if kind in ("vehicles", "telemetry") and who and \
            not (who.isdigit() and int(who) in scn.sysids):
        return f"vehicle {who}"
    if kind == "links" and who and who not in {f"{a}->{b}" for a, b in scn.links()}:
        return f"link {who}"
    if kind in ("estimation", "intention", "learning") and who:
        pair = who.split("/")
        if len(pair) != 2 or not all(p.isdigit() and int(p) in scn.sysids for p in pair):
            return f"observer/target pair {who}"
    return None


def expectation_problems(scn: Scenario) -> list[str]:
    """Each ``[[expect]]`` that names a vehicle, link or series the scenario does not have,
    as ``expect[i].key: expected ..., found ...`` (before the run, not "no samples" after;
    an event's sysid is checked with the scenario itself)."""
    followers = tuple(f.sysid for f in scn.cooperative.followers) \
        if scn.cooperative.enabled else ()
    out = []
    for i, x in enumerate(scn.expect):
        where = f"expect[{i}]"
        if isinstance(x, SeriesExpect):
            if series_source(x.series, scn.links(), scn.sysids, followers) is None:
                out.append(f"{where}.series: expected {SERIES_FORMS} of this scenario, found "
                           f"{x.series!r}")
        elif isinstance(x, MetricExpect):
            missing = _named(scn, x.metric)
            if missing:
                out.append(f"{where}.metric: expected a metric of this scenario's vehicles "
                           f"and links, found {x.metric!r} (no {missing})")
    return out
