"""A decoded TOML document into a `Scenario`, or a `ScenarioError` listing every problem.

Section parsers read through a `Reader` made with the section's record, so no
default or bound is written here; what is here are the checks that tie keys
together (a window's end after its start, a torus position inside the box, a
telemetry rate within the tick rate, sysids that exist).
"""

from __future__ import annotations

import math
import re
from typing import Any

from comms.scenario.actions import EventExpect, ScriptFields
from comms.scenario.checks import cooperative_checks, game_checks, host_checks
from comms.scenario.errors import ScenarioError
from comms.scenario.items import (
    app_name,
    app_names,
    app_params,
    cooperative,
    expect,
    game,
    hosts,
    script,
    sysid_list,
    vehicle,
)
from comms.scenario.records import (
    APP_SLOTS,
    DEFAULT_RATES_HZ,
    MAX_TICKS,
    MAX_VEHICLES,
    MODES,
    RATE_LIMIT_HZ,
    Airspace,
    AntennaConfig,
    Blockage,
    BusSection,
    CooperativeConfig,
    DenialWindow,
    GameConfig,
    GcsConfig,
    GpsConfig,
    OnboardConfig,
    RadioConfig,
    RunConfig,
    Scenario,
    TelemetryConfig,
    TlsFiles,
    VehicleConfig,
    WorldConfig,
)
from comms.scenario.schema import REQUIRED, Issues, Reader, describe, join, tables

#: a Zenoh endpoint the launcher's router may connect to: protocol/host:port
ENDPOINT = re.compile(r"(tcp|udp|tls|quic)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.-]*)"
                      r":(\d{1,5})")


def _run(r: Reader, default_name: str) -> RunConfig:
    cfg = RunConfig(
        name=r.string("name", default_name),
        seed=r.integer("seed"),
        dt_s=r.number("dt_s"),
        duration_s=r.number("duration_s"),
        mode=r.string("mode", choices=MODES),
        ack_timeout_s=r.number("ack_timeout_s"),
        join_timeout_s=r.number("join_timeout_s"),
        record=r.boolean("record"),
        pack=r.integer("pack"),
    )
    if cfg.name and not all(c.isalnum() or c in "-_." for c in cfg.name):
        r.check(False, "name", "letters, digits, '-', '_' or '.'", describe(cfg.name))
    r.check(len(cfg.name) <= 64, "name", "a name of at most 64 characters",
            f"{len(cfg.name)} characters")
    if math.isfinite(cfg.dt_s) and math.isfinite(cfg.duration_s):
        if cfg.duration_s < cfg.dt_s:
            r.check(False, "duration_s", f"at least one step (>= dt_s = {cfg.dt_s:g})",
                    describe(cfg.duration_s))
        elif cfg.duration_s / cfg.dt_s > MAX_TICKS:
            r.check(False, "duration_s", f"at most {MAX_TICKS} ticks (duration_s / dt_s = "
                    f"{cfg.duration_s:g} / {cfg.dt_s:g})", f"{cfg.duration_s / cfg.dt_s:.3g} ticks")
    return cfg


def _world(r: Reader) -> WorldConfig:
    a = r.table_of("airspace", record=Airspace)
    kind = a.string("kind", choices=("open", "torus"))
    if kind == "torus":
        size = a.number("size_m", REQUIRED, minimum=0.0, exclusive_minimum=True, maximum=1e6)
    else:
        size = a.number("size_m")
    a.finish()
    return WorldConfig(home_lat_deg=r.number("home_lat_deg"),
                       home_lon_deg=r.number("home_lon_deg"),
                       home_alt_m=r.number("home_alt_m"), airspace=Airspace(kind, size))


def _window(r: Reader) -> DenialWindow:
    start, end = r.number("start_s"), r.number("end_s")
    r.check(not (end <= start), "end_s", f"a time after start_s = {start:g}", describe(end))
    return DenialWindow(start, end, sysid_list(r, "sysids"))


def _tick_rate_hz(dt_s: float) -> float:
    return 1.0 / dt_s if math.isfinite(dt_s) and dt_s > 0 else math.inf


def _rate(r: Reader, key: str, nominal_hz: float, dt_s: float, **bounds) -> float:
    """A stream rate: as written (checked against the tick rate), else min(nominal, tick rate).

    Defaults follow the step size, so a scenario at 1 s steps needs no rates written.
    """
    tick_hz = _tick_rate_hz(dt_s)
    if key not in r.table:
        return min(nominal_hz, tick_hz)
    rate = r.number(key, REQUIRED, **bounds)
    if math.isfinite(rate) and rate > tick_hz + 1e-9:
        r.issues.add(join(r.path, key), f"a rate <= the tick rate {tick_hz:g} Hz (lower "
                     f"{join(r.path, key)} or run.dt_s)", describe(rate))
    return rate


def _gps(r: Reader, dt_s: float) -> GpsConfig:
    return GpsConfig(sigma_m=r.number("sigma_m"),
                     velocity_sigma_mps=r.number("velocity_sigma_mps"),
                     rate_hz=_rate(r, "rate_hz", GpsConfig.rate_hz, dt_s, minimum=0.0,
                                   exclusive_minimum=True, maximum=RATE_LIMIT_HZ),
                     denied=tuple(tables(r, "denied", _window, record=DenialWindow)))


def _topology(r: Reader) -> str | tuple[tuple[int, int], ...]:
    topo = r.raw("topology", "all")
    if isinstance(topo, list):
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
        return tuple(pairs)
    r.check(topo == "all", "topology", "'all' or an array of [a, b] pairs", describe(topo))
    return "all"


def _blockage(r: Reader) -> Blockage:
    raw = r.array("polygon", REQUIRED)
    points = []
    for i, p in enumerate(raw):
        ok = (isinstance(p, list) and len(p) == 2
              and all(isinstance(c, int | float) and not isinstance(c, bool)
                      and math.isfinite(c) and abs(c) <= 1e6 for c in p))
        if ok:
            points.append((float(p[0]), float(p[1])))
        else:
            r.issues.add(join(join(r.path, "polygon"), i),
                         "a point [x_m, y_m] within +-1e6 m", describe(p))
    r.check(len(raw) >= 3, "polygon", "at least 3 points", f"{len(raw)}")
    return Blockage(tuple(points), r.number("loss_db"))


def _radio(r: Reader) -> RadioConfig:
    names = ("frequency_hz", "tx_power_dbm", "sensitivity_dbm", "noise_sigma_db",
             "per_midpoint_db", "per_slope_db", "shadowing_sigma_db", "shadowing_corr_m",
             "link_up_margin_db")
    return RadioConfig(**{n: r.number(n) for n in names}, topology=_topology(r),
                       blockage=tuple(tables(r, "blockage", _blockage, record=Blockage)),
                       link_hold_ticks=r.integer("link_hold_ticks"))


def _antenna(r: Reader) -> AntennaConfig:
    cfg = AntennaConfig(
        elements=r.integer("elements"), spacing_wavelengths=r.number("spacing_wavelengths"),
        gain_max_dbi=r.number("gain_max_dbi"), gain_min_dbi=r.number("gain_min_dbi"),
        plate_rate_max_dps=r.number("plate_rate_max_dps"))
    r.check(not cfg.gain_min_dbi >= cfg.gain_max_dbi, "gain_min_dbi",
            f"a gain below gain_max_dbi = {cfg.gain_max_dbi:g}", describe(cfg.gain_min_dbi))
    return cfg


def _onboard(r: Reader) -> OnboardConfig:
    cfg = OnboardConfig(
        companions=r.boolean("companions"),
        **{slot: app_name(r, slot) for slot in APP_SLOTS},
        apps=app_names(r, "apps"), params=app_params(r),
        sense_m=r.number("sense_m"), collide_m=r.number("collide_m"))
    r.check(not cfg.collide_m >= cfg.sense_m, "collide_m",
            f"a distance below sense_m = {cfg.sense_m:g}", describe(cfg.collide_m))
    return cfg


def _telemetry(r: Reader, dt_s: float) -> TelemetryConfig:
    t = r.table_of("rates_hz")
    rates = {name: _rate(t, name, nominal, dt_s, minimum=0.0, maximum=RATE_LIMIT_HZ)
             for name, nominal in DEFAULT_RATES_HZ.items()}
    t.finish()
    return TelemetryConfig(tuple(sorted(rates.items())))


LOOPBACK_HOSTS = ("localhost", "[::1]")


def is_loopback(endpoint: str) -> bool:
    """A Zenoh endpoint on this host only (127.0.0.0/8, ::1, localhost)."""
    m = ENDPOINT.fullmatch(endpoint)
    return m is not None and (m.group(2).startswith("127.") or m.group(2) in LOOPBACK_HOSTS)


def _endpoints(r: Reader, key: str) -> tuple[str, ...]:
    endpoints = r.array(key)
    for i, e in enumerate(endpoints):
        m = ENDPOINT.fullmatch(e) if isinstance(e, str) else None
        if m is None or not 1 <= int(m.group(3)) <= 65535:
            r.issues.add(join(join(r.path, key), i),
                         "a Zenoh endpoint PROTOCOL/HOST:PORT such as 'tcp/192.0.2.1:7447' "
                         "(tcp, udp, tls or quic; port 1-65535)", describe(e))
    return tuple(e for e in endpoints if isinstance(e, str))


def _bus(r: Reader) -> BusSection:
    t = r.table_of("tls", record=TlsFiles)
    tls = TlsFiles(t.string("ca"), t.string("cert"), t.string("key"))
    t.finish()
    cfg = BusSection(zenoh_connect=_endpoints(r, "zenoh_connect"), lease_s=r.number("lease_s"),
                     listen=_endpoints(r, "listen"), insecure=r.boolean("insecure"), tls=tls)
    if tls.given:
        missing = [k for k in ("ca", "cert", "key") if not getattr(tls, k)]
        r.check(not missing, "tls", "all of ca, cert and key (PEM file paths)",
                f"no {', '.join(missing)}")
    secure = ("tls/", "quic/")
    for i, e in enumerate(cfg.listen):
        path = join(join(r.path, "listen"), i)
        if e.startswith(secure) and not tls.given:
            r.issues.add(path, "[bus] tls = { ca, cert, key } for a TLS endpoint",
                         f"{e} without certificates")
        elif not e.startswith(secure) and not is_loopback(e) and not cfg.insecure:
            r.issues.add(path, "a tls/ endpoint off loopback, or [bus] insecure = true for "
                         "plain traffic anyone on that network can read and inject", e)
    return cfg


def _gcs(r: Reader) -> GcsConfig:
    key = r.string("signing_key")
    ok = key == "" or (len(key) == 64 and all(c in "0123456789abcdefABCDEF" for c in key))
    r.check(ok, "signing_key", "64 hex digits (a 32-byte key) or empty", f"{len(key)} characters")
    return GcsConfig(failsafe=r.string("failsafe", choices=("continue", "hold")),
                     heartbeat_timeout_s=r.number("heartbeat_timeout_s"),
                     signing_key=key.lower() if ok else "")


def _known(issues: Issues, path: str, sysids: tuple[int, ...], ids: set[int]) -> None:
    for who in sysids:
        if who not in ids:
            issues.add(path, "sysids of vehicles in the scenario", f"unknown sysid {who}")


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
        _known(issues, f"script[{i}].sysids", getattr(a, "sysids", ()), ids)
    for i, e in enumerate(s.expect):
        if isinstance(e, EventExpect) and e.sysid is not None and e.sysid not in ids:
            issues.add(f"expect[{i}].sysid", "the sysid of a vehicle in the scenario",
                       f"{e.sysid}")
    if s.radio.topology != "all":
        for i, pair in enumerate(s.radio.topology):
            _known(issues, f"radio.topology[{i}]", pair, ids)
    for i, w in enumerate(s.gps.denied):
        # a window after the run's end is allowed (it never applies): shortening a
        # scenario with --set run.duration_s must not turn it invalid
        _known(issues, f"gps.denied[{i}].sysids", w.sysids, ids)
    cooperative_checks(s, issues)
    game_checks(s, issues)
    host_checks(s, issues, ids)
    ports = {}
    for i, v in enumerate(s.vehicles):
        ext = v.external_companion
        if not ext:
            continue
        where = f"vehicle[{i}].companion.external"
        if not is_loopback("tcp/" + ext.split(":", 1)[1]) and not s.bus.insecure:
            issues.add(where, "a loopback address (127.0.0.1), or [bus] insecure = true for "
                       "plain MAVLink anyone on that network can read and inject", ext)
        if ext in ports:
            issues.add(where, "one endpoint per external companion", f"{ext}, also vehicle "
                       f"{ports[ext]}'s")
        if not s.onboard.companions:
            issues.add(where, "onboard.companions = true (it stands for a companion)", ext)
        if s.host_of(f"companion-{v.sysid}") is not None:
            issues.add(where, "an external companion on the launcher's host", "one in [hosts]")
        ports[ext] = v.sysid


SECTIONS = {"world": WorldConfig, "gps": GpsConfig, "radio": RadioConfig,
            "antenna": AntennaConfig, "onboard": OnboardConfig, "telemetry": TelemetryConfig,
            "bus": BusSection, "gcs": GcsConfig, "cooperative": CooperativeConfig,
            "game": GameConfig, "hosts": None}


def parse_scenario(raw: dict[str, Any], source: str = "<scenario>",
                   default_name: str = "scenario") -> Scenario:
    """Validate a decoded TOML document; raises `ScenarioError` with every problem."""
    issues = Issues()
    top = Reader(raw, "", issues)
    run_r = top.table_of("run", required=True, record=RunConfig)
    run = _run(run_r, default_name)
    sec = {name: top.table_of(name, record=record) for name, record in SECTIONS.items()}
    raw_vehicles = raw.get("vehicle")
    if isinstance(raw_vehicles, list) and len(raw_vehicles) > MAX_VEHICLES:
        issues.add("vehicle", f"at most {MAX_VEHICLES} vehicles (MAVLink system ids 1-255)",
                   f"{len(raw_vehicles)}")
        vehicles: tuple = ()
    else:
        vehicles = tuple(tables(top, "vehicle", vehicle, required=True, record=VehicleConfig))
        if isinstance(raw_vehicles, list) and not vehicles:
            issues.add("vehicle", "at least one [[vehicle]]", "an empty array")
    top.used.add("vehicle")
    s = Scenario(
        run=run, vehicles=vehicles, world=_world(sec["world"]), gps=_gps(sec["gps"], run.dt_s),
        radio=_radio(sec["radio"]), antenna=_antenna(sec["antenna"]),
        onboard=_onboard(sec["onboard"]), telemetry=_telemetry(sec["telemetry"], run.dt_s),
        bus=_bus(sec["bus"]), gcs=_gcs(sec["gcs"]), cooperative=cooperative(sec["cooperative"]),
        game=game(sec["game"]),
        hosts=hosts(sec["hosts"]),
        script=tuple(a for a in tables(top, "script", script, record=ScriptFields) if a),
        expect=tuple(e for e in tables(top, "expect", expect) if e),
        source=source,
    )
    for r in (run_r, *sec.values(), top):
        r.finish()
    if not issues:
        _cross_checks(s, issues)
    if issues:
        raise ScenarioError([i.format(source) for i in issues.items])
    return s
