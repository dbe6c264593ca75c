"""The scenario file (../shared/INTERFACES.md): TOML into frozen dataclasses, validated at once.

Every process of a run reads the same resolved scenario, so the schema lives
in the base package. `load_scenario` reads a file or a built-in name, applies
``--set`` overrides, and either returns a `Scenario` or raises
`ScenarioError` listing every problem (file, key path, expected, found).
Units: metres, seconds; angles in the file are compass/body degrees and are
converted to model radians by the packages that use them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from comms import CommsError
from comms.schema import Issues, Reader, describe, join, tables

MOBILITY_MODELS = ("smooth_turn", "random_direction", "hold")
ESTIMATORS = ("gps", "rssi", "fusion")
ANTENNA_CONTROLLERS = ("mpcm_pi", "gps_align", "fixed")
AVOIDANCE = ("none", "stop", "turn", "reverse")
MODES = ("lockstep", "realtime")

#: telemetry every vehicle emits, with its default rate
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 10.0,
    "GLOBAL_POSITION_INT": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "ATTITUDE": 10.0,
    "GIMBAL_DEVICE_ATTITUDE_STATUS": 10.0,
}


class ScenarioError(CommsError):
    """Raised with every problem of a scenario; ``errors`` holds one line each."""

    def __init__(self, errors: list[str]) -> None:
        super().__init__("\n".join(errors))
        self.errors = errors


@dataclass(frozen=True)
class RunConfig:
    name: str
    seed: int = 1
    dt_s: float = 0.1
    duration_s: float = 60.0
    mode: str = "lockstep"
    ack_timeout_s: float = 5.0
    join_timeout_s: float = 60.0
    record: bool = True  # write run.rrd (the Rerun recorder process)

    @property
    def ticks(self) -> int:
        return int(round(self.duration_s / self.dt_s))


@dataclass(frozen=True)
class Airspace:
    kind: str = "open"
    size_m: float = 0.0


@dataclass(frozen=True)
class WorldConfig:
    home_lat_deg: float = 32.7357
    home_lon_deg: float = -97.1081
    home_alt_m: float = 180.0
    airspace: Airspace = Airspace()


@dataclass(frozen=True)
class DenialWindow:
    start_s: float
    end_s: float
    sysids: tuple[int, ...] = ()  # empty: every vehicle

    def covers(self, t_s: float, sysid: int) -> bool:
        return self.start_s <= t_s < self.end_s and (not self.sysids or sysid in self.sysids)


@dataclass(frozen=True)
class GpsConfig:
    sigma_m: float = 1.0
    rate_hz: float = 10.0
    denied: tuple[DenialWindow, ...] = ()


@dataclass(frozen=True)
class Blockage:
    polygon: tuple[tuple[float, float], ...]  # (x_m, y_m) vertices
    loss_db: float = 20.0


@dataclass(frozen=True)
class RadioConfig:
    frequency_hz: float = 5.8e9
    tx_power_dbm: float = 20.0
    sensitivity_dbm: float = -90.0
    noise_sigma_db: float = 1.0
    topology: str | tuple[tuple[int, int], ...] = "all"
    per_midpoint_db: float = 3.0  # margin at which half the frames get through
    per_slope_db: float = 1.0  # logistic scale of the packet-success curve
    shadowing_sigma_db: float = 0.0  # log-normal shadowing (0: off)
    shadowing_corr_m: float = 50.0  # decorrelation distance of the shadowing
    blockage: tuple[Blockage, ...] = ()
    link_up_margin_db: float = 3.0  # hysteresis: up at sensitivity + this, down below it
    link_hold_ticks: int = 5  # ticks a new link state must persist before an event


@dataclass(frozen=True)
class AntennaConfig:
    elements: int = 8
    spacing_wavelengths: float = 0.1
    gain_max_dbi: float = 13.0
    gain_min_dbi: float = -10.0
    plate_rate_max_dps: float = 90.0


@dataclass(frozen=True)
class OnboardConfig:
    companions: bool = True  # one companion computer process per UAV (and the channel)
    estimator: str = "fusion"
    antenna_controller: str = "mpcm_pi"
    avoidance: str = "none"
    sense_m: float = 10.0
    collide_m: float = 1.0


@dataclass(frozen=True)
class TelemetryConfig:
    rates_hz: tuple[tuple[str, float], ...] = tuple(sorted(DEFAULT_RATES_HZ.items()))

    def rate_hz(self, name: str) -> float:
        return dict(self.rates_hz)[name]


@dataclass(frozen=True)
class GcsConfig:
    failsafe: str = "continue"  # on ground-station heartbeat loss: "continue" or "hold"
    heartbeat_timeout_s: float = 5.0  # sim time without a GCS HEARTBEAT that counts as lost
    signing_key: str = ""  # 64 hex digits: vehicles then accept only signed commands


@dataclass(frozen=True)
class BusSection:
    zenoh_connect: tuple[str, ...] = ()
    lease_s: float = 10.0


@dataclass(frozen=True)
class Start:
    x_m: float = 0.0
    y_m: float = 0.0
    alt_m: float = 100.0
    heading_deg: float = 0.0


@dataclass(frozen=True)
class Mobility:
    model: str = "hold"
    speed_min_mps: float = 10.0  # smooth_turn
    speed_max_mps: float = 15.0  # smooth_turn
    curvature_sigma_per_m: float = 0.01  # smooth_turn
    mean_hold_s: float = 20.0  # smooth_turn
    switch: str = "exact"  # smooth_turn: "exact" 1 - exp(-dt/mean) or "first_order" dt/mean
    speed_mps: float = 1.0  # random_direction
    travel_steps: int = 1  # random_direction


_MOBILITY_KEYS = {
    "smooth_turn": ("speed_min_mps", "speed_max_mps", "curvature_sigma_per_m", "mean_hold_s",
                    "switch"),
    "random_direction": ("speed_mps", "travel_steps"),
    "hold": (),
}


@dataclass(frozen=True)
class AntennaMount:
    peer: int
    yaw_deg: float = 0.0


@dataclass(frozen=True)
class Environment:
    gain_max_dbi: float | None = None  # None: the datasheet value
    gain_min_dbi: float | None = None
    shift_deg: float = 0.0


@dataclass(frozen=True)
class VehicleConfig:
    sysid: int
    start: Start = Start()
    mobility: Mobility = Mobility()
    antennas: tuple[AntennaMount, ...] = ()
    environment: Environment = Environment()


SET_KEY = re.compile(r"vehicle\.(\d+)\.environment\.(shift_deg|gain_max_dbi|gain_min_dbi)"
                      r"|radio\.blockage\.(\d+)\.enabled")
SCRIPT_ACTIONS = ("gps_deny", "gps_restore", "command", "set", "kill", "freeze", "pause")
SCRIPT_COMMANDS = ("hold", "resume", "plate_yaw", "param")
OPS = ("<", "<=", "==", "!=", ">=", ">")
SERIES_STATS = ("mean", "min", "max")


@dataclass(frozen=True)
class ScriptAction:
    """A timed action (``[[script]]``), carried out through the paths a user would take."""

    at_s: float
    action: str
    sysids: tuple[int, ...] = ()
    node: str = ""  # kill / freeze: a node name instead of the vehicles of ``sysids``
    command: str = ""  # command: hold | resume | plate_yaw | param
    yaw_deg: float = 0.0  # plate_yaw: body-relative, clockwise
    plate: int = 0  # plate_yaw: plate id, 0 for all
    param: str = ""  # command = "param": the parameter name
    key: str = ""  # set: what to change (see the README)
    value: float = 0.0  # param / set
    duration_s: float = 0.0  # pause: wall-clock seconds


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


@dataclass(frozen=True)
class Scenario:
    run: RunConfig
    vehicles: tuple[VehicleConfig, ...]
    world: WorldConfig = WorldConfig()
    gps: GpsConfig = GpsConfig()
    radio: RadioConfig = RadioConfig()
    antenna: AntennaConfig = AntennaConfig()
    onboard: OnboardConfig = OnboardConfig()
    telemetry: TelemetryConfig = TelemetryConfig()
    bus: BusSection = BusSection()
    gcs: GcsConfig = GcsConfig()
    script: tuple[ScriptAction, ...] = ()
    expect: tuple[Expect, ...] = ()
    source: str = field(default="<scenario>", compare=False)

    @property
    def sysids(self) -> tuple[int, ...]:
        return tuple(v.sysid for v in self.vehicles)

    @functools.cached_property
    def _by_sysid(self) -> dict[int, VehicleConfig]:  # vehicles look themselves up every tick
        return {v.sysid: v for v in self.vehicles}

    def vehicle(self, sysid: int) -> VehicleConfig:
        try:
            return self._by_sysid[sysid]
        except KeyError:
            raise KeyError(f"no vehicle with sysid {sysid} in {self.source}") from None

    def links(self) -> tuple[tuple[int, int], ...]:
        """Directed links (transmitter, receiver) of the radio topology, sorted."""
        ids = self.sysids
        if self.radio.topology == "all":
            pairs = {(a, b) for a in ids for b in ids if a != b}
        else:
            pairs = {p for a, b in self.radio.topology for p in ((a, b), (b, a))}
        return tuple(sorted(pairs))

    def peers_of(self, sysid: int) -> tuple[int, ...]:
        """The neighbours ``sysid`` hears over the radio topology, sorted."""
        return tuple(t for t, r in self.links() if r == sysid)


# --------------------------------------------------------------------------- parsing


def _run(r: Reader, default_name: str) -> RunConfig:
    cfg = RunConfig(
        name=r.string("name", default_name),
        seed=r.integer("seed", 1, minimum=0, maximum=2**63 - 1),
        dt_s=r.number("dt_s", 0.1, minimum=0.0, exclusive_minimum=True, maximum=10.0),
        duration_s=r.number("duration_s", 60.0, minimum=0.0, exclusive_minimum=True),
        mode=r.string("mode", "lockstep", choices=MODES),
        ack_timeout_s=r.number("ack_timeout_s", 5.0, minimum=0.0, exclusive_minimum=True),
        join_timeout_s=r.number("join_timeout_s", 60.0, minimum=0.0, exclusive_minimum=True),
        record=r.boolean("record", True),
    )
    if cfg.name and not all(c.isalnum() or c in "-_." for c in cfg.name):
        r.check(False, "name", "letters, digits, '-', '_' or '.'", describe(cfg.name))
    if math.isfinite(cfg.dt_s) and math.isfinite(cfg.duration_s) and cfg.duration_s < cfg.dt_s:
        r.check(False, "duration_s", f"at least one step (>= dt_s = {cfg.dt_s:g})",
                describe(cfg.duration_s))
    return cfg


def _world(r: Reader) -> WorldConfig:
    a = r.table_of("airspace")
    kind = a.string("kind", "open", choices=("open", "torus"))
    if kind == "torus":
        size = a.number("size_m", minimum=0.0, exclusive_minimum=True)
    else:
        size = a.number("size_m", 0.0, minimum=0.0)
    a.finish()
    return WorldConfig(
        home_lat_deg=r.number("home_lat_deg", 32.7357, minimum=-90.0, maximum=90.0),
        home_lon_deg=r.number("home_lon_deg", -97.1081, minimum=-180.0, maximum=180.0),
        home_alt_m=r.number("home_alt_m", 180.0),
        airspace=Airspace(kind, size),
    )


def _window(r: Reader) -> DenialWindow:
    start = r.number("start_s", minimum=0.0)
    end = r.number("end_s", minimum=0.0)
    r.check(not (end <= start), "end_s", f"a time after start_s = {start:g}", describe(end))
    sysids = r.array("sysids", [])
    for i, s in enumerate(sysids):
        if isinstance(s, bool) or not isinstance(s, int):
            r.issues.add(join(join(r.path, "sysids"), i), "an integer sysid", describe(s))
    return DenialWindow(start, end, tuple(s for s in sysids if isinstance(s, int)))


def _gps(r: Reader) -> GpsConfig:
    return GpsConfig(
        sigma_m=r.number("sigma_m", 1.0, minimum=0.0),
        rate_hz=r.number("rate_hz", 10.0, minimum=0.0, exclusive_minimum=True),
        denied=tuple(tables(r, "denied", _window)),
    )


def _radio(r: Reader) -> RadioConfig:
    topo = r.raw("topology", "all")
    topology: str | tuple[tuple[int, int], ...] = "all"
    if isinstance(topo, str):
        r.check(topo == "all", "topology", "'all' or an array of [a, b] pairs", describe(topo))
    elif isinstance(topo, list):
        pairs = []
        for i, pair in enumerate(topo):
            ok = (isinstance(pair, list) and len(pair) == 2
                  and all(isinstance(s, int) and not isinstance(s, bool) for s in pair)
                  and pair[0] != pair[1])
            if ok:
                pairs.append((pair[0], pair[1]))
            else:
                r.issues.add(join(join(r.path, "topology"), i),
                             "a pair [a, b] of two different sysids", describe(pair))
        topology = tuple(pairs)
    else:
        r.check(False, "topology", "'all' or an array of [a, b] pairs", describe(topo))
    return RadioConfig(
        frequency_hz=r.number("frequency_hz", 5.8e9, minimum=0.0, exclusive_minimum=True),
        tx_power_dbm=r.number("tx_power_dbm", 20.0),
        sensitivity_dbm=r.number("sensitivity_dbm", -90.0),
        noise_sigma_db=r.number("noise_sigma_db", 1.0, minimum=0.0),
        topology=topology,
        per_midpoint_db=r.number("per_midpoint_db", 3.0, minimum=0.0),
        per_slope_db=r.number("per_slope_db", 1.0, minimum=0.0, exclusive_minimum=True),
        shadowing_sigma_db=r.number("shadowing_sigma_db", 0.0, minimum=0.0),
        shadowing_corr_m=r.number("shadowing_corr_m", 50.0, minimum=0.0, exclusive_minimum=True),
        blockage=tuple(tables(r, "blockage", _blockage)),
        link_up_margin_db=r.number("link_up_margin_db", 3.0, minimum=0.0),
        link_hold_ticks=r.integer("link_hold_ticks", 5, minimum=1),
    )


def _blockage(r: Reader) -> Blockage:
    raw = r.array("polygon")
    points = []
    for i, p in enumerate(raw):
        ok = (isinstance(p, list) and len(p) == 2
              and all(isinstance(c, int | float) and not isinstance(c, bool) for c in p))
        if ok:
            points.append((float(p[0]), float(p[1])))
        else:
            r.issues.add(join(join(r.path, "polygon"), i), "a point [x_m, y_m]", describe(p))
    r.check(len(raw) >= 3, "polygon", "at least 3 points", f"{len(raw)}")
    return Blockage(tuple(points), r.number("loss_db", 20.0, minimum=0.0))


def _antenna(r: Reader) -> AntennaConfig:
    cfg = AntennaConfig(
        elements=r.integer("elements", 8, minimum=1, maximum=64),
        spacing_wavelengths=r.number("spacing_wavelengths", 0.1, minimum=0.0,
                                     exclusive_minimum=True),
        gain_max_dbi=r.number("gain_max_dbi", 13.0),
        gain_min_dbi=r.number("gain_min_dbi", -10.0),
        plate_rate_max_dps=r.number("plate_rate_max_dps", 90.0, minimum=0.0,
                                    exclusive_minimum=True),
    )
    r.check(not cfg.gain_min_dbi >= cfg.gain_max_dbi, "gain_min_dbi",
            f"a gain below gain_max_dbi = {cfg.gain_max_dbi:g}", describe(cfg.gain_min_dbi))
    return cfg


def _onboard(r: Reader) -> OnboardConfig:
    cfg = OnboardConfig(
        companions=r.boolean("companions", True),
        estimator=r.string("estimator", "fusion", choices=ESTIMATORS),
        antenna_controller=r.string("antenna_controller", "mpcm_pi", choices=ANTENNA_CONTROLLERS),
        avoidance=r.string("avoidance", "none", choices=AVOIDANCE),
        sense_m=r.number("sense_m", 10.0, minimum=0.0, exclusive_minimum=True),
        collide_m=r.number("collide_m", 1.0, minimum=0.0),
    )
    r.check(not cfg.collide_m >= cfg.sense_m, "collide_m",
            f"a distance below sense_m = {cfg.sense_m:g}", describe(cfg.collide_m))
    return cfg


def _telemetry(r: Reader, dt_s: float) -> TelemetryConfig:
    t = r.table_of("rates_hz")
    rates = dict(DEFAULT_RATES_HZ)
    for name in DEFAULT_RATES_HZ:
        if name in t.table:
            rates[name] = t.number(name, minimum=0.0)
    t.finish()
    if math.isfinite(dt_s) and dt_s > 0:
        for name, rate in rates.items():
            if rate > 1.0 / dt_s + 1e-9:
                r.issues.add(join(t.path, name), f"a rate <= the tick rate {1.0 / dt_s:g} Hz",
                             describe(rate))
    return TelemetryConfig(tuple(sorted(rates.items())))


def _bus(r: Reader) -> BusSection:
    endpoints = r.array("zenoh_connect", [])
    for i, e in enumerate(endpoints):
        if not isinstance(e, str) or "/" not in e:
            r.issues.add(join(join(r.path, "zenoh_connect"), i),
                         "a Zenoh endpoint such as 'tcp/192.0.2.1:7447'", describe(e))
    return BusSection(
        zenoh_connect=tuple(e for e in endpoints if isinstance(e, str)),
        lease_s=r.number("lease_s", 10.0, minimum=0.5),
    )


def _mobility(r: Reader) -> Mobility:
    model = r.string("model", "hold", choices=MOBILITY_MODELS)
    wanted = _MOBILITY_KEYS.get(model, ())
    d = Mobility()
    values: dict[str, Any] = {"model": model}
    for key in wanted:
        default = getattr(d, key)
        if key == "travel_steps":
            values[key] = r.integer(key, default, minimum=1)
        elif key == "switch":
            values[key] = r.string(key, default, choices=("exact", "first_order"))
        elif key == "mean_hold_s":
            values[key] = r.number(key, default, minimum=0.0, exclusive_minimum=True)
        else:
            values[key] = r.number(key, default, minimum=0.0)
    m = replace(d, **values)
    if model == "smooth_turn":
        r.check(not m.speed_min_mps > m.speed_max_mps, "speed_max_mps",
                f"a speed >= speed_min_mps = {m.speed_min_mps:g}", describe(m.speed_max_mps))
    return m


def _start(r: Reader) -> Start:
    return Start(
        x_m=r.number("x_m", 0.0),
        y_m=r.number("y_m", 0.0),
        alt_m=r.number("alt_m", 100.0),
        heading_deg=r.number("heading_deg", 0.0, minimum=-360.0, maximum=360.0),
    )


def _mount(r: Reader) -> AntennaMount:
    return AntennaMount(peer=r.integer("peer", minimum=1, maximum=255),
                        yaw_deg=r.number("yaw_deg", 0.0, minimum=-360.0, maximum=360.0))


def _environment(r: Reader) -> Environment:
    gmax = r.number("gain_max_dbi") if "gain_max_dbi" in r.table else None
    gmin = r.number("gain_min_dbi") if "gain_min_dbi" in r.table else None
    if gmax is not None and gmin is not None:
        r.check(not gmin >= gmax, "gain_min_dbi", f"a gain below gain_max_dbi = {gmax:g}",
                describe(gmin))
    return Environment(gmax, gmin, r.number("shift_deg", 0.0, minimum=-90.0, maximum=90.0))


def _vehicle(r: Reader) -> VehicleConfig:
    sysid = r.integer("sysid", minimum=1, maximum=255)
    start = r.table_of("start")
    mobility = r.table_of("mobility")
    environment = r.table_of("environment")
    v = VehicleConfig(
        sysid=sysid,
        start=_start(start),
        mobility=_mobility(mobility),
        antennas=tuple(tables(r, "antennas", _mount)),
        environment=_environment(environment),
    )
    for sub in (start, mobility, environment):
        sub.finish()
    return v


def _script(r: Reader) -> ScriptAction:
    action = r.string("action", choices=SCRIPT_ACTIONS)
    sysids = r.array("sysids", [])
    for i, x in enumerate(sysids):
        if isinstance(x, bool) or not isinstance(x, int):
            r.issues.add(join(join(r.path, "sysids"), i), "an integer sysid", describe(x))
    a = ScriptAction(
        at_s=r.number("at_s", minimum=0.0), action=action,
        sysids=tuple(x for x in sysids if isinstance(x, int) and not isinstance(x, bool)),
        node=r.string("node", ""),
        command=r.string("command", "", choices=SCRIPT_COMMANDS if "command" in r.table else ()),
        yaw_deg=r.number("yaw_deg", 0.0, minimum=-360.0, maximum=360.0),
        plate=r.integer("plate", 0, minimum=0, maximum=6),
        param=r.string("param", ""), key=r.string("key", ""),
        value=r.number("value", 0.0), duration_s=r.number("duration_s", 0.0, minimum=0.0),
    )
    if action in ("gps_deny", "gps_restore", "command"):
        r.check(bool(a.sysids), "sysids", f"the vehicles the {action} applies to", "none")
    if action == "command":
        r.check(bool(a.command), "command", "one of " + ", ".join(SCRIPT_COMMANDS), "nothing")
        if a.command == "param":
            r.check(bool(a.param), "param", "a parameter name", "nothing")
    if action in ("kill", "freeze"):
        r.check(bool(a.sysids) != bool(a.node), "node", "either node or sysids", "both or none")
    if action == "set":
        r.check(SET_KEY.fullmatch(a.key) is not None, "key",
                "vehicle.<sysid>.environment.(shift_deg|gain_max_dbi|gain_min_dbi) or "
                "radio.blockage.<i>.enabled", describe(a.key))
    return a


def _expect(r: Reader) -> Expect:
    kinds = [k for k in ("metric", "event", "series") if k in r.table]
    r.check(len(kinds) == 1, "", "exactly one of metric, event or series",
            f"{', '.join(kinds) or 'none'}")
    between = r.raw("between_s", None)
    window = None
    if between is not None:
        ok = (isinstance(between, list) and len(between) == 2
              and all(isinstance(v, int | float) and not isinstance(v, bool) for v in between)
              and between[0] <= between[1])
        r.check(ok, "between_s", "[start_s, end_s] with start <= end", describe(between))
        window = (float(between[0]), float(between[1])) if ok else None
    value = r.raw("value", None)
    e = Expect(
        metric=r.string("metric", ""), event=r.string("event", ""), series=r.string("series", ""),
        op=r.string("op", "", choices=OPS if "op" in r.table else ()), value=value,
        sysid=r.integer("sysid", minimum=1, maximum=255) if "sysid" in r.table else None,
        between_s=window, count=r.integer("count", minimum=0) if "count" in r.table else None,
        stat=r.string("stat", "mean", choices=SERIES_STATS), name=r.string("name", ""),
    )
    if e.metric or e.series:
        r.check(bool(e.op), "op", "one of " + " ".join(OPS), "nothing")
        r.check(value is not None and not isinstance(value, dict | list), "value",
                "a number, string or boolean to compare with", describe(value))
    if e.series:
        r.check(window is not None, "between_s", "the window [start_s, end_s]", "nothing")
    if e.event:
        r.check(window is not None or e.count is not None, "between_s",
                "between_s, count, or both", "neither")
    return e


def _signing_key(r: Reader) -> str:
    key = r.string("signing_key", "")
    ok = key == "" or (len(key) == 64 and all(c in "0123456789abcdefABCDEF" for c in key))
    r.check(ok, "signing_key", "64 hex digits (a 32-byte key) or empty", f"{len(key)} characters")
    return key.lower() if ok else ""


def _cross_checks(s: Scenario, issues: Issues) -> None:
    seen: dict[int, int] = {}
    for i, v in enumerate(s.vehicles):
        if v.sysid in seen:
            issues.add(f"vehicle[{i}].sysid", "a sysid not used by another vehicle",
                       f"{v.sysid}, already vehicle[{seen[v.sysid]}].sysid")
        seen.setdefault(v.sysid, i)
    ids = set(seen)
    for i, v in enumerate(s.vehicles):
        peers = [m.peer for m in v.antennas]
        for j, peer in enumerate(peers):
            if peer not in ids or peer == v.sysid:
                issues.add(f"vehicle[{i}].antennas[{j}].peer", "the sysid of another vehicle",
                           f"{peer}")
            elif peers.index(peer) != j:
                issues.add(f"vehicle[{i}].antennas[{j}].peer", "one antenna per peer",
                           f"a second antenna for peer {peer}")
        if s.world.airspace.kind == "torus":
            b = s.world.airspace.size_m
            for key, val in (("x_m", v.start.x_m), ("y_m", v.start.y_m)):
                if not 0.0 <= val < b:
                    issues.add(f"vehicle[{i}].start.{key}",
                               f"a position in [0, {b:g}) inside the torus airspace", f"{val:g}")
    for i, a in enumerate(s.script):
        if a.at_s >= s.run.duration_s:
            issues.add(f"script[{i}].at_s",
                       f"a time within the run (< duration_s = {s.run.duration_s:g})",
                       f"{a.at_s:g}")
        for who in a.sysids:
            if who not in ids:
                issues.add(f"script[{i}].sysids", "sysids of vehicles in the scenario",
                           f"unknown sysid {who}")
    for i, e in enumerate(s.expect):
        if e.sysid is not None and e.sysid not in ids:
            issues.add(f"expect[{i}].sysid", "the sysid of a vehicle in the scenario",
                       f"{e.sysid}")
    if s.radio.topology != "all":
        for i, (a, b) in enumerate(s.radio.topology):
            for who in (a, b):
                if who not in ids:
                    issues.add(f"radio.topology[{i}]", "sysids of vehicles in the scenario",
                               f"unknown sysid {who}")
    for i, w in enumerate(s.gps.denied):
        for who in w.sysids:
            if who not in ids:
                issues.add(f"gps.denied[{i}].sysids", "sysids of vehicles in the scenario",
                           f"unknown sysid {who}")
        # a window after the run's end is allowed (it never applies): shortening a
        # scenario with --set run.duration_s must not turn it invalid


def parse_scenario(raw: dict[str, Any], source: str = "<scenario>",
                   default_name: str = "scenario") -> Scenario:
    """Validate a decoded TOML document; raises `ScenarioError` with every problem."""
    issues = Issues()
    top = Reader(raw, "", issues)
    run_r = top.table_of("run", required=True)
    run = _run(run_r, default_name)
    sections = {name: top.table_of(name) for name in
                ("world", "gps", "radio", "antenna", "onboard", "telemetry", "bus", "gcs")}
    vehicles = tuple(tables(top, "vehicle", _vehicle, required=True))
    if "vehicle" in raw and not vehicles:
        issues.add("vehicle", "at least one [[vehicle]]", "an empty array")
    s = Scenario(
        run=run,
        vehicles=vehicles,
        world=_world(sections["world"]),
        gps=_gps(sections["gps"]),
        radio=_radio(sections["radio"]),
        antenna=_antenna(sections["antenna"]),
        onboard=_onboard(sections["onboard"]),
        telemetry=_telemetry(sections["telemetry"], run.dt_s),
        bus=_bus(sections["bus"]),
        gcs=GcsConfig(
            failsafe=sections["gcs"].string("failsafe", "continue", choices=("continue", "hold")),
            heartbeat_timeout_s=sections["gcs"].number("heartbeat_timeout_s", 5.0, minimum=0.0,
                                                       exclusive_minimum=True),
            signing_key=_signing_key(sections["gcs"])),
        script=tuple(tables(top, "script", _script)),
        expect=tuple(tables(top, "expect", _expect)),
        source=source,
    )
    for r in (run_r, *sections.values(), top):
        r.finish()
    if not issues:
        _cross_checks(s, issues)
    if issues:
        raise ScenarioError([i.format(source) for i in issues.items])
    return s


# --------------------------------------------------------------------------- overrides


def parse_override_value(text: str) -> Any:
    """A ``--set`` value: any TOML value (``20``, ``true``, ``[1, 2]``), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(raw: dict[str, Any], assignment: str, source: str = "--set") -> None:
    """Apply ``key.path=value`` to a decoded scenario in place.

    In ``vehicle.N.…`` the segment N is the vehicle's sysid.
    """
    if "=" not in assignment:
        raise ScenarioError([f"{source}: {assignment}: expected key.path=value, found no '='"])
    path, value_text = assignment.split("=", 1)
    parts = [p for p in path.strip().split(".")]
    if not all(parts):
        raise ScenarioError([f"{source}: {path}: expected a dotted key path, found empty parts"])
    node: Any = raw
    for i, part in enumerate(parts[:-1]):
        if part == "vehicle" and i == 0:
            if len(parts) < 3:
                raise ScenarioError([f"{source}: {path}: expected vehicle.<sysid>.<key>"])
            try:
                sysid = int(parts[1])
            except ValueError:
                raise ScenarioError([f"{source}: {path}: expected a sysid after 'vehicle.', "
                                     f"found {parts[1]!r}"]) from None
            match = [v for v in raw.get("vehicle", []) if v.get("sysid") == sysid]
            if not match:
                raise ScenarioError([f"{source}: {path}: expected the sysid of a vehicle, "
                                     f"found {sysid}"])
            node = match[0]
            rest = parts[2:]
            for sub in rest[:-1]:
                node = node.setdefault(sub, {})
                if not isinstance(node, dict):
                    raise ScenarioError([f"{source}: {path}: {sub} is not a table"])
            node[rest[-1]] = parse_override_value(value_text)
            return
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            raise ScenarioError([f"{source}: {path}: expected {'.'.join(parts[:i + 1])} "
                                 f"to be a table, found {describe(nxt)}"])
        node = nxt
    node[parts[-1]] = parse_override_value(value_text)


# --------------------------------------------------------------------------- files


def builtin_dir() -> Path:
    return Path(__file__).resolve().parent.parent / "ground" / "scenarios"


def builtin_names() -> list[str]:
    return sorted(p.stem for p in builtin_dir().glob("*.toml"))


def resolve_path(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    candidate = builtin_dir() / f"{name_or_path}.toml"
    if candidate.exists():
        return candidate
    raise ScenarioError([f"{name_or_path}: expected a TOML file or a built-in scenario "
                         f"({', '.join(builtin_names())}), found neither"])


def read_raw(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ScenarioError([f"{path}: expected a readable TOML file, found no such file"]) \
            from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"{path}: expected valid TOML, found a syntax error: {exc}"]) \
            from None


def load_scenario(name_or_path: str, overrides: tuple[str, ...] = (),
                  seed: int | None = None) -> Scenario:
    """Read, override and validate a scenario; raises `ScenarioError` listing every problem."""
    path = resolve_path(name_or_path)
    raw = read_raw(path)
    errors = []
    for assignment in overrides:
        try:
            apply_override(raw, assignment)
        except ScenarioError as exc:
            errors.extend(exc.errors)
    if seed is not None:
        raw.setdefault("run", {})
        if isinstance(raw["run"], dict):
            raw["run"]["seed"] = seed
    try:
        scenario = parse_scenario(raw, str(path), default_name=path.stem)
    except ScenarioError as exc:
        errors.extend(exc.errors)
        raise ScenarioError(errors) from None
    if errors:
        raise ScenarioError(errors)
    return scenario


def to_toml_dict(s: Scenario) -> dict[str, Any]:
    """The fully resolved scenario as a TOML-ready dict (``parse_scenario`` inverts it)."""

    def clean(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items() if v is not None}
        if isinstance(value, list | tuple):
            return [clean(v) for v in value]
        return value

    out: dict[str, Any] = {}
    for f in fields(s):
        if f.name in ("source", "vehicles", "telemetry", "script", "expect"):
            continue
        out[f.name] = clean(asdict(getattr(s, f.name)))
    out["script"] = [_non_default(a) for a in s.script]
    out["expect"] = [_non_default(e) for e in s.expect]
    out["telemetry"] = {"rates_hz": dict(s.telemetry.rates_hz)}
    out["vehicle"] = []
    for v in s.vehicles:
        d = clean(asdict(v))
        model = v.mobility.model
        d["mobility"] = {"model": model,
                         **{k: getattr(v.mobility, k) for k in _MOBILITY_KEYS[model]}}
        out["vehicle"].append(d)
    if s.world.airspace.kind == "open":
        out["world"]["airspace"] = {"kind": "open"}
    return out


def _non_default(obj: Any) -> dict[str, Any]:
    """The fields of a dataclass that differ from their defaults (required ones always)."""
    out = {}
    for f in fields(obj):
        value = getattr(obj, f.name)
        if f.default is dataclasses.MISSING or value != f.default:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def dump_scenario(s: Scenario) -> str:
    import tomli_w

    return tomli_w.dumps(to_toml_dict(s))
