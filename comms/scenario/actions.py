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
                     r"|radio\.blockage\.(\d+)\.enabled"
                     r"|vehicle\.(\d+)\.antenna\.(\d+)\.loss_db")
SCRIPT_ACTIONS = ("gps_deny", "gps_restore", "command", "set", "kill", "freeze", "pause")
SCRIPT_COMMANDS = ("hold", "resume", "plate_yaw", "param")
OPS = ("<", "<=", "==", "!=", ">=", ">")
# abs_mean: the mean of |x|; abs_p95: the 95th percentile of |x| (95 % of samples at most it)
SERIES_STATS = ("mean", "min", "max", "abs_mean", "abs_p95")

def _table(obj: Any, **tags: str) -> dict[str, Any]:
    out: dict[str, Any] = dict(tags)
    for f in fields(obj):  # the record's own fields, not its ClassVar tag
        value = getattr(obj, f.name)
        if value is not None:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


# --------------------------------------------------------------------------- script


class _Action:
    """What every script record shares: its tag, and its table in a scenario file."""

    kind: ClassVar[str]
    is_command: ClassVar[bool] = False  # written as action = "command", command = kind

    def to_toml(self) -> dict[str, Any]:
        if self.is_command:
            return _table(self, action="command", command=self.kind)
        return _table(self, action=self.kind)


@dataclass(frozen=True)
class _ToVehicles(_Action):
    at_s: float
    sysids: tuple[int, ...]


@dataclass(frozen=True)
class GpsDeny(_ToVehicles):
    """PARAM_SET SIM_GPS_DISABLE=1 on each vehicle's fc/rx."""

    kind: ClassVar[str] = "gps_deny"


@dataclass(frozen=True)
class GpsRestore(_ToVehicles):
    """PARAM_SET SIM_GPS_DISABLE=0 on each vehicle's fc/rx."""

    kind: ClassVar[str] = "gps_restore"


@dataclass(frozen=True)
class Hold(_ToVehicles):
    """MAV_CMD_DO_PAUSE_CONTINUE 0 (hover) to each vehicle."""

    kind: ClassVar[str] = "hold"
    is_command: ClassVar[bool] = True


@dataclass(frozen=True)
class Resume(_ToVehicles):
    """MAV_CMD_DO_PAUSE_CONTINUE 1 (the mobility intent resumes) to each vehicle."""

    kind: ClassVar[str] = "resume"
    is_command: ClassVar[bool] = True


@dataclass(frozen=True)
class PlateYaw(_ToVehicles):
    """MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: body-relative yaw (clockwise), plate 0 for all."""

    kind: ClassVar[str] = "plate_yaw"
    is_command: ClassVar[bool] = True
    yaw_deg: float = 0.0
    plate: int = 0


@dataclass(frozen=True)
class SetParam(_ToVehicles):
    """PARAM_SET ``param`` = ``value`` (float32) on each vehicle."""

    kind: ClassVar[str] = "param"
    is_command: ClassVar[bool] = True
    param: str = ""
    value: float = 0.0


@dataclass(frozen=True)
class SetChannel(_Action):
    """PARAM_SET to the channel (system 250): a vehicle's environment, a blockage zone, or
    the loss on a vehicle's antenna (``vehicle.<sysid>.antenna.<peer>.loss_db``)."""

    kind: ClassVar[str] = "set"
    at_s: float
    key: str  # matches SET_KEY
    value: float


@dataclass(frozen=True)
class _Signal(_Action):
    """A signal to the vehicles of ``sysids`` or to the named node."""

    at_s: float
    sysids: tuple[int, ...] = ()
    node: str | None = None


@dataclass(frozen=True)
class Kill(_Signal):
    """SIGKILL: the process ends, and the run reports it lost."""

    kind: ClassVar[str] = "kill"


@dataclass(frozen=True)
class Freeze(_Signal):
    """SIGSTOP: the process stops acking and is lost after ``run.ack_timeout_s``."""

    kind: ClassVar[str] = "freeze"


@dataclass(frozen=True)
class Pause(_Action):
    """Hold the clock for ``duration_s`` of wall time."""

    kind: ClassVar[str] = "pause"
    at_s: float
    duration_s: float


ScriptAction = GpsDeny | GpsRestore | Hold | Resume | PlateYaw | SetParam | SetChannel | Kill \
    | Freeze | Pause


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
