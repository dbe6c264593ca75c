"""Timed script actions (``[[script]]``) and expectations (``[[expect]]``): tagged unions.

Each kind of action and of expectation is its own frozen record with only the
fields it uses, so nothing is "unset" by an empty string: a script is a tuple
of `ScriptAction` (one of the classes below, told apart by ``kind``), an
expectation is a `MetricExpect`, `EventExpect` or `SeriesExpect`. ``to_toml``
gives back the table a scenario file holds (``action`` and, for a vehicle
command, ``command``), so a dumped scenario parses to the same records.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields
from typing import Any, ClassVar

from comms.scenario.schema import bounded

SET_KEY = re.compile(r"vehicle\.(\d+)\.environment\.(shift_deg|gain_max_dbi|gain_min_dbi)"
                     r"|radio\.blockage\.(\d+)\.enabled")
SCRIPT_ACTIONS = ("gps_deny", "gps_restore", "command", "set", "kill", "freeze", "pause")
SCRIPT_COMMANDS = ("hold", "resume", "plate_yaw", "param")
OPS = ("<", "<=", "==", "!=", ">=", ">")
SERIES_STATS = ("mean", "min", "max")

def _table(obj: Any, **tags: str) -> dict[str, Any]:
    out: dict[str, Any] = dict(tags)
    for f in fields(obj):  # the record's own fields, not its ClassVar tag
        value = getattr(obj, f.name)
        if value is not None:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


# --------------------------------------------------------------------------- script


@dataclass(frozen=True)
class GpsDeny:
    """PARAM_SET SIM_GPS_DISABLE=1 on each vehicle's fc/rx."""

    kind: ClassVar[str] = "gps_deny"
    at_s: float
    sysids: tuple[int, ...]

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action=self.kind)


@dataclass(frozen=True)
class GpsRestore:
    """PARAM_SET SIM_GPS_DISABLE=0 on each vehicle's fc/rx."""

    kind: ClassVar[str] = "gps_restore"
    at_s: float
    sysids: tuple[int, ...]

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action=self.kind)


@dataclass(frozen=True)
class Hold:
    """MAV_CMD_DO_PAUSE_CONTINUE 0 (hover) to each vehicle."""

    kind: ClassVar[str] = "hold"
    at_s: float
    sysids: tuple[int, ...]

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action="command", command=self.kind)


@dataclass(frozen=True)
class Resume:
    """MAV_CMD_DO_PAUSE_CONTINUE 1 (the mobility intent resumes) to each vehicle."""

    kind: ClassVar[str] = "resume"
    at_s: float
    sysids: tuple[int, ...]

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action="command", command=self.kind)


@dataclass(frozen=True)
class PlateYaw:
    """MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: body-relative yaw (clockwise), plate 0 for all."""

    kind: ClassVar[str] = "plate_yaw"
    at_s: float
    sysids: tuple[int, ...]
    yaw_deg: float = 0.0
    plate: int = 0

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action="command", command=self.kind)


@dataclass(frozen=True)
class SetParam:
    """PARAM_SET ``param`` = ``value`` (float32) on each vehicle."""

    kind: ClassVar[str] = "param"
    at_s: float
    sysids: tuple[int, ...]
    param: str
    value: float

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action="command", command=self.kind)


@dataclass(frozen=True)
class SetChannel:
    """PARAM_SET to the channel (system 250): a vehicle's environment or a blockage zone."""

    kind: ClassVar[str] = "set"
    at_s: float
    key: str  # matches SET_KEY
    value: float

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action=self.kind)


@dataclass(frozen=True)
class Kill:
    """SIGKILL to the vehicles of ``sysids`` or to the named node."""

    kind: ClassVar[str] = "kill"
    at_s: float
    sysids: tuple[int, ...] = ()
    node: str | None = None

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action=self.kind)


@dataclass(frozen=True)
class Freeze:
    """SIGSTOP to the vehicles of ``sysids`` or to the named node (lost after the timeout)."""

    kind: ClassVar[str] = "freeze"
    at_s: float
    sysids: tuple[int, ...] = ()
    node: str | None = None

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action=self.kind)


@dataclass(frozen=True)
class Pause:
    """Hold the clock for ``duration_s`` of wall time."""

    kind: ClassVar[str] = "pause"
    at_s: float
    duration_s: float

    def to_toml(self) -> dict[str, Any]:
        return _table(self, action=self.kind)


ScriptAction = GpsDeny | GpsRestore | Hold | Resume | PlateYaw | SetParam | SetChannel | Kill \
    | Freeze | Pause
VEHICLE_COMMANDS = (GpsDeny, GpsRestore, Hold, Resume, PlateYaw, SetParam)  # carry sysids


@dataclass(frozen=True)
class ScriptFields:
    """Every key a ``[[script]]`` table may hold, with its default and range: what the
    parser reads before it builds the one record the action names."""

    at_s: float = bounded(minimum=0.0, maximum=1e7)
    action: str = ""
    command: str = ""
    sysids: tuple[int, ...] = ()
    node: str = ""
    yaw_deg: float = bounded(0.0, -360.0, 360.0)
    plate: int = bounded(0, 0, 6)
    param: str = ""
    key: str = ""
    value: float = bounded(0.0, -1e6, 1e6)  # sent as a float32 PARAM_SET
    duration_s: float = bounded(0.0, 0.0, 3600.0)


# --------------------------------------------------------------------------- expect


def _op_value(op: str, value: Any) -> str:
    return f"{op} {value!r}"


@dataclass(frozen=True)
class MetricExpect:
    """A metrics.json value (dotted path) compared with ``value``."""

    metric: str
    op: str
    value: float | str | bool
    name: str | None = None

    def describe(self) -> str:
        return self.name or f"{self.metric} {_op_value(self.op, self.value)}"

    def to_toml(self) -> dict[str, Any]:
        return _table(self)


@dataclass(frozen=True)
class EventExpect:
    """Events of a kind (for a sysid), in a window and/or a number of times."""

    event: str
    sysid: int | None = None
    between_s: tuple[float, float] | None = None
    count: int | None = None
    name: str | None = None

    def describe(self) -> str:
        if self.name:
            return self.name
        who = f" sysid {self.sysid}" if self.sysid is not None else ""
        when = f" between {self.between_s[0]:g} and {self.between_s[1]:g} s" \
            if self.between_s else ""
        many = f" count {self.count}" if self.count is not None else ""
        return f"event {self.event}{who}{when}{many}"

    def to_toml(self) -> dict[str, Any]:
        return _table(self)


@dataclass(frozen=True)
class SeriesExpect:
    """A statistic of a recorded time series over a window, compared with ``value``."""

    series: str
    between_s: tuple[float, float]
    op: str
    value: float | str | bool
    stat: str = "mean"
    name: str | None = None

    def describe(self) -> str:
        if self.name:
            return self.name
        w = self.between_s
        return f"{self.stat}({self.series}) over {w[0]:g}..{w[1]:g} s " \
            f"{_op_value(self.op, self.value)}"

    def to_toml(self) -> dict[str, Any]:
        return _table(self)


Expect = MetricExpect | EventExpect | SeriesExpect
