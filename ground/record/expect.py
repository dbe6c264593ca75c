"""Expectations (``[[expect]]``): checked against a run's metrics, events and time series.

Each check reports what it found, so a failing scenario test says why:
``links.2->1.delivered_ratio >= 0.9: found 0.42``.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass
from typing import Any

from comms.scenario import Expect
from comms.scenario.actions import EventExpect, MetricExpect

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
    found = {"mean": sum(samples) / len(samples), "min": min(samples),
             "max": max(samples)}[x.stat]
    return Outcome(label, _compare(x.op, found, x.value), found)


def check_all(expects, metrics, events, series) -> list[Outcome]:
    return [check(x, metrics, events, series) for x in expects]
