"""Timed script actions (``[[script]]``) and expectations (``[[expect]]``) of a scenario."""

from __future__ import annotations

import re
from dataclasses import dataclass

from comms.scenario.schema import bounded

SET_KEY = re.compile(r"vehicle\.(\d+)\.environment\.(shift_deg|gain_max_dbi|gain_min_dbi)"
                     r"|radio\.blockage\.(\d+)\.enabled")
SCRIPT_ACTIONS = ("gps_deny", "gps_restore", "command", "set", "kill", "freeze", "pause")
SCRIPT_COMMANDS = ("hold", "resume", "plate_yaw", "param")
OPS = ("<", "<=", "==", "!=", ">=", ">")
SERIES_STATS = ("mean", "min", "max")


@dataclass(frozen=True)
class ScriptAction:
    """A timed action (``[[script]]``), carried out through the paths a user would take."""

    at_s: float = bounded(minimum=0.0, maximum=1e7)
    action: str = ""
    sysids: tuple[int, ...] = ()
    node: str = ""  # kill / freeze: a node name instead of the vehicles of ``sysids``
    command: str = ""  # command: hold | resume | plate_yaw | param
    yaw_deg: float = bounded(0.0, -360.0, 360.0)  # plate_yaw: body-relative, clockwise
    plate: int = bounded(0, 0, 6)  # plate_yaw: plate id, 0 for all
    param: str = ""  # command = "param": the parameter name
    key: str = ""  # set: what to change (see the README)
    value: float = bounded(0.0, -1e6, 1e6)  # param / set (sent as a float32 PARAM_SET)
    duration_s: float = bounded(0.0, 0.0, 3600.0)  # pause: wall-clock seconds


@dataclass(frozen=True)
class Expect:
    """An expectation (``[[expect]]``) on a metric, on events, or on a time series."""

    metric: str = ""
    event: str = ""
    series: str = ""
    op: str = ""
    value: float | str | bool | None = None
    sysid: int | None = None
    between_s: tuple[float, float] | None = None
    count: int | None = None
    stat: str = "mean"
    name: str = ""

    def describe(self) -> str:
        if self.name:
            return self.name
        if self.metric:
            return f"{self.metric} {self.op} {self.value!r}"
        if self.series:
            w = self.between_s
            return f"{self.stat}({self.series}) over {w[0]:g}..{w[1]:g} s {self.op} {self.value!r}"
        who = f" sysid {self.sysid}" if self.sysid is not None else ""
        when = f" between {self.between_s[0]:g} and {self.between_s[1]:g} s" \
            if self.between_s else ""
        many = f" count {self.count}" if self.count is not None else ""
        return f"event {self.event}{who}{when}{many}"
