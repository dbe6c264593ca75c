"""Parsers of the scenario's arrays of tables: ``[[vehicle]]``, ``[[script]]``, ``[[expect]]``.

Each takes a `Reader` made with its record, so defaults and bounds come from
`comms.scenario.records` and `comms.scenario.actions`.
"""

from __future__ import annotations

import re
from dataclasses import fields, replace
from typing import Any

from comms.keys import AGENT_NAME, AGENT_NAME_RULE
from comms.scenario.actions import (
    OPS,
    SCRIPT_ACTIONS,
    SCRIPT_COMMANDS,
    SERIES_STATS,
    SET_KEY,
    EventExpect,
    Expect,
    Freeze,
    GpsDeny,
    GpsRestore,
    Hold,
    Kill,
    MetricExpect,
    Pause,
    PlateYaw,
    Resume,
    ScriptAction,
    SeriesExpect,
    SetChannel,
    SetParam,
)
from comms.scenario.dynamics import Dynamics
from comms.scenario.dynamics import dynamics as read_dynamics
from comms.scenario.records import (
    ANTENNA_CONTROLLERS,
    APP_SLOTS,
    AVOIDANCE,
    COOPERATIVE_DESIGNS,
    COOPERATIVE_FRAMES,
    COOPERATIVE_PLANTS,
    ESTIMATORS,
    FORMATION_LAWS,
    MOBILITY_KEYS,
    MOBILITY_MODELS,
    AntennaMount,
    CooperativeConfig,
    Environment,
    Follower,
    GameConfig,
    HostConfig,
    Mobility,
    Offset,
    Perturbation,
    Start,
    VehicleConfig,
)
from comms.scenario.schema import Reader, describe, join, tables


def sysid_list(r: Reader, key: str) -> tuple[int, ...]:
    """An optional array of integer sysids; each bad item is reported with its index."""
    items = r.array(key, [])
    for i, s in enumerate(items):
        if isinstance(s, bool) or not isinstance(s, int):
            r.issues.add(join(join(r.path, key), i), "an integer sysid", describe(s))
    return tuple(s for s in items if isinstance(s, int) and not isinstance(s, bool))


def _mobility(r: Reader) -> Mobility:
    model = r.string("model", choices=MOBILITY_MODELS)
    values: dict[str, Any] = {"model": model}
    for key in MOBILITY_KEYS.get(model, ()):
        if key == "travel_steps":
            values[key] = r.integer(key)
        elif key == "switch":
            values[key] = r.string(key, choices=("exact", "first_order"))
        else:
            values[key] = r.number(key)
    m = replace(Mobility(), **values)
    if model == "smooth_turn":
        r.check(not m.speed_min_mps > m.speed_max_mps, "speed_max_mps",
                f"a speed >= speed_min_mps = {m.speed_min_mps:g}", describe(m.speed_max_mps))
    return m


def _start(r: Reader) -> Start:
    return Start(x_m=r.number("x_m"), y_m=r.number("y_m"), alt_m=r.number("alt_m"),
                 heading_deg=r.number("heading_deg"))


def _mount(r: Reader) -> AntennaMount:
    return AntennaMount(peer=r.integer("peer"), yaw_deg=r.number("yaw_deg"))


def _environment(r: Reader) -> Environment:
    gmax, gmin = r.number("gain_max_dbi"), r.number("gain_min_dbi")
    if gmax is not None and gmin is not None:
        r.check(not gmin >= gmax, "gain_min_dbi", f"a gain below gain_max_dbi = {gmax:g}",
                describe(gmin))
    return Environment(gmax, gmin, r.number("shift_deg"))


#: the built-in apps of each slot (`controllers.builtin_apps`)
BUILTIN_APPS = {"estimator": ESTIMATORS, "avoidance": AVOIDANCE, "formation": FORMATION_LAWS,
                "antenna_controller": ANTENNA_CONTROLLERS}
# package.module:attr, or an entry-point name (`controllers.app_loading` resolves both)
_APP_REFERENCE = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*|[A-Za-z0-9][\w.-]{0,99}")


_UDP_ENDPOINT = re.compile(r"udp:[A-Za-z0-9.\-]+:(6553[0-5]|655[0-2]\d|65[0-4]\d\d|6[0-4]\d{3}"
                           r"|[1-5]\d{4}|[1-9]\d{0,3})")


def app_name(r: Reader, slot: str) -> str:
    """A slot's app: a built-in name, a package.module:attr or an installed app's name
    (whether it imports is `swarmlink check`'s, with `controllers.app_loading`)."""
    name = r.string(slot)
    if name not in BUILTIN_APPS[slot] and not _APP_REFERENCE.fullmatch(name):
        r.issues.add(join(r.path, slot), "one of " + ", ".join(BUILTIN_APPS[slot])
                     + ", a package.module:attr or an installed app's name", describe(name))
    return name


def app_names(r: Reader, key: str) -> tuple[str, ...]:
    """Extra apps (``apps = ["pkg.mod:Logger", ...]``), each a reference or a name."""
    out = []
    for i, name in enumerate(r.array(key, [])):
        if not isinstance(name, str) or not _APP_REFERENCE.fullmatch(name):
            r.issues.add(join(join(r.path, key), i), "a package.module:attr or an installed "
                         "app's name", describe(name))
        else:
            out.append(name)
    return tuple(out)


def app_params(r: Reader) -> tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]:
    """``params = { app = { key = value } }``: each app's raw parameters, checked against
    the app's own ``Params`` by `controllers.app_loading` (only TOML scalars here)."""
    raw = r.raw("params", {})
    if not isinstance(raw, dict):
        r.issues.add(join(r.path, "params"), "a table of apps' parameter tables",
                     describe(raw))
        return ()
    out = []
    for app, values in sorted(raw.items()):
        where = join(join(r.path, "params"), app)
        if not isinstance(values, dict):
            r.issues.add(where, "a table of parameters", describe(values))
            continue
        for key, value in values.items():
            if isinstance(value, dict | list):
                r.issues.add(join(where, key), "a number, string or boolean",
                             describe(value))
        out.append((app, tuple(sorted(values.items()))))
    return tuple(out)


def _vehicle_onboard(r: Reader) -> tuple[tuple[tuple[str, str], ...], tuple[str, ...],
                                         tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]]:
    """``[[vehicle]] onboard = {...}``: this vehicle's slots, extra apps and parameters."""
    slots = tuple((slot, app_name(r, slot)) for slot in APP_SLOTS if slot in r.table)
    return slots, app_names(r, "apps"), app_params(r)


def vehicle(r: Reader) -> VehicleConfig:
    sysid = r.integer("sysid")
    start = r.table_of("start", record=Start)
    mobility = r.table_of("mobility", record=Mobility)
    environment = r.table_of("environment", record=Environment)
    onboard = r.table_of("onboard")
    slots, apps, params = _vehicle_onboard(onboard)
    companion = r.table_of("companion")
    dynamics = r.table_of("dynamics", record=Dynamics)
    external = companion.string("external", "")
    if external and not _UDP_ENDPOINT.fullmatch(external):
        r.issues.add(join(companion.path, "external"), "udp:HOST:PORT (the program's MAVLink "
                     "endpoint; a port in 1-65535)", describe(external))
    v = VehicleConfig(
        sysid=sysid,
        start=_start(start),
        mobility=_mobility(mobility),
        antennas=tuple(tables(r, "antennas", _mount, record=AntennaMount)),
        environment=_environment(environment),
        onboard=slots, apps=apps, params=params, external_companion=external,
        dynamics=read_dynamics(dynamics),
    )
    for sub in (start, mobility, environment, onboard, companion, dynamics):
        sub.finish()
    return v


def game(r: Reader) -> GameConfig:
    """``[game]`` (cross-checked by the scenario parser: two vehicles with dynamics)."""
    return GameConfig(**{f.name: r.integer(f.name) if isinstance(f.default, int) else
                         r.number(f.name) for f in fields(GameConfig)})


def _follower(r: Reader) -> Follower:
    offset = r.table_of("offset", record=Offset)
    f = Follower(sysid=r.integer("sysid"), hears=sysid_list(r, "hears"),
                 offset=Offset(offset.number("x_m"), offset.number("y_m")))
    offset.finish()
    r.check(bool(f.hears), "hears", "the sysids whose states this follower tracks (the "
            "leader's for a pinned follower)", "none")
    return f


def cooperative(r: Reader) -> CooperativeConfig:
    """``[cooperative]`` and its ``[[cooperative.follower]]`` tables (cross-checked by the
    scenario parser: sysids, links, a graph reached from the leader)."""
    p = r.table_of("perturbation", record=Perturbation)
    names = ("q_position", "q_velocity", "r", "delivery_threshold", "window_s",
             "accel_max_mps2", "speed_max_mps", "position_share")
    cfg = CooperativeConfig(
        leader=r.integer("leader"), design=r.string("design", choices=COOPERATIVE_DESIGNS),
        plant=r.string("plant", choices=COOPERATIVE_PLANTS),
        frame=r.string("frame", choices=COOPERATIVE_FRAMES),
        feedforward=r.boolean("feedforward"),
        **{n: r.number(n) for n in names},
        perturbation=Perturbation(p.number("gain"), p.number("phase_deg"), p.number("delay_s")),
        followers=tuple(tables(r, "follower", _follower, record=Follower)))
    p.finish()
    if cfg.followers or "leader" in r.table:
        r.check(cfg.leader >= 1, "leader", "the sysid of the leading vehicle", f"{cfg.leader}")
        r.check(bool(cfg.followers), "follower", "at least one [[cooperative.follower]]",
                "none")
    return cfg


def _sysid_ranges(r: Reader, key: str) -> tuple[int, ...]:
    """``"17-32,40"`` or ``[17, 18]``: sysids, each bad item reported. Ranges are checked
    against MAVLink's 1-255 before they are expanded, so no range is ever large."""
    raw = r.raw(key, "")
    if isinstance(raw, list):
        return sysid_list(r, key)
    out: list[int] = []
    for part in (p.strip() for p in str(raw).split(",") if p.strip()):
        lo, _, hi = part.partition("-")
        hi = hi or lo
        if _SYSID.fullmatch(lo) and _SYSID.fullmatch(hi) and 1 <= int(lo) <= int(hi) <= 255:
            out.extend(range(int(lo), int(hi) + 1))
        else:
            r.issues.add(join(r.path, key), "sysids 1-255 as ranges such as '17-32,40' or an "
                         "array", describe(raw))
    return tuple(out)


_SYSID = re.compile(r"[0-9]{1,3}")  # ASCII digits only: str.isdigit takes '²' too


def hosts(r: Reader) -> tuple[HostConfig, ...]:
    """``[hosts]``: one table per agent name (cross-checked by `comms.scenario.checks`)."""
    out = []
    for name in sorted(r.table):
        sub = r.table_of(name, record=HostConfig)
        if not AGENT_NAME.fullmatch(name):
            r.issues.add(join(r.path, name), f"a host name of {AGENT_NAME_RULE}", describe(name))
        out.append(HostConfig(name, _sysid_ranges(sub, "sysids"), sub.boolean("channel")))
        sub.finish()
    return tuple(out)


#: the keys each script action takes (besides ``action`` and ``at_s``)
ACTION_KEYS = {"gps_deny": ("sysids",), "gps_restore": ("sysids",), "set": ("key", "value"),
               "kill": ("sysids", "node"), "freeze": ("sysids", "node"), "pause": ("duration_s",),
               "command": ("command", "sysids", "yaw_deg", "plate", "param", "value")}
COMMAND_KEYS = {"hold": (), "resume": (), "plate_yaw": ("yaw_deg", "plate"),
                "param": ("param", "value")}


def script(r: Reader) -> ScriptAction | None:
    """One ``[[script]]`` table as the record of its action (None when it has errors)."""
    action = r.string("action", choices=SCRIPT_ACTIONS)
    at_s = r.number("at_s")
    command = r.string("command", choices=SCRIPT_COMMANDS if "command" in r.table else ())
    taken = set(ACTION_KEYS.get(action, ())) | {"action", "at_s"}
    if action == "command":
        taken = (taken - {"yaw_deg", "plate", "param", "value"}) | set(COMMAND_KEYS.get(command,
                                                                                     ()))
    for key in sorted(set(r.table) - taken):
        what = f"command {command!r}" if action == "command" else f"action {action!r}"
        r.issues.add(join(r.path, key), f"a key {what} takes ({', '.join(sorted(taken))})",
                     f"key {key!r}")
        r.used.add(key)
    sysids = sysid_list(r, "sysids")
    node = r.string("node")
    if action in ("gps_deny", "gps_restore", "command"):
        r.check(bool(sysids), "sysids", f"the vehicles the {action} applies to", "none")
    if action == "command":
        r.check(bool(command), "command", "one of " + ", ".join(SCRIPT_COMMANDS), "nothing")
    if action in ("kill", "freeze"):
        r.check(bool(sysids) != bool(node), "node", "either node or sysids", "both or none")
    if action == "gps_deny":
        return GpsDeny(at_s, sysids)
    if action == "gps_restore":
        return GpsRestore(at_s, sysids)
    if action == "command":
        if command == "hold":
            return Hold(at_s, sysids)
        if command == "resume":
            return Resume(at_s, sysids)
        if command == "plate_yaw":
            return PlateYaw(at_s, sysids, r.number("yaw_deg"), r.integer("plate"))
        if command == "param":
            param = r.string("param")
            r.check(bool(param), "param", "a parameter name", "nothing")
            return SetParam(at_s, sysids, param, r.number("value"))
        return None
    if action == "set":
        key = r.string("key")
        r.check(SET_KEY.fullmatch(key) is not None, "key",
                "vehicle.<sysid>.environment.(shift_deg|gain_max_dbi|gain_min_dbi) or "
                "radio.blockage.<i>.enabled or vehicle.<sysid>.antenna.<peer>.loss_db",
                describe(key))
        return SetChannel(at_s, key, r.number("value"))
    if action in ("kill", "freeze"):
        return (Kill if action == "kill" else Freeze)(at_s, sysids, node or None)
    if action == "pause":
        return Pause(at_s, r.number("duration_s"))
    return None


def expect(r: Reader) -> Expect | None:
    """One ``[[expect]]`` table as a metric, event or series expectation."""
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
    name = r.string("name", "") or None
    op = r.string("op", "", choices=OPS if "op" in r.table else ())
    metric, event, series = r.string("metric", ""), r.string("event", ""), r.string("series", "")
    sysid = r.integer("sysid", minimum=1, maximum=255) if "sysid" in r.table else None
    count = r.integer("count", minimum=0) if "count" in r.table else None
    stat = r.string("stat", "mean", choices=SERIES_STATS)
    if metric or series:
        r.check(bool(op), "op", "one of " + " ".join(OPS), "nothing")
        r.check(value is not None and not isinstance(value, dict | list), "value",
                "a number, string or boolean to compare with", describe(value))
    if series:
        r.check(window is not None, "between_s", "the window [start_s, end_s]", "nothing")
    if event:
        r.check(window is not None or count is not None, "between_s",
                "between_s, count, or both", "neither")
    if len(kinds) != 1:
        return None
    if metric:
        return MetricExpect(metric, op, value, name)
    if event:
        return EventExpect(event, sysid, window, count, name)
    return SeriesExpect(series, window, op, value, stat, name) if window else None
