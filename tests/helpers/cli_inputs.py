"""Hypothesis strategies for the command line: argument lists for every subcommand, drawn
from each option's own kind of value and from values of the wrong kind, and scenario
values for ``--set`` (real keys and invented ones, TOML values of every type, numbers
past every bound). Paths stay inside the folder the test runs in (or name places no one
can write, such as ``/proc/1/x``), so a generated run can only write where it is let.
"""

from __future__ import annotations

from hypothesis import strategies as st

from comms.scenario import builtin_names

COMMANDS = ("run", "check", "batch", "test", "airspace", "margins", "view", "certs", "agent",
            "bridge", "new-app", "game")

# text a user might type: ASCII, a few Unicode digits and letters, separators, quotes
_ALPHABET = st.characters(codec="utf-8", categories=("L", "N", "P", "S", "Zs"),
                          exclude_characters="\x00")
text = st.text(_ALPHABET, max_size=24)
numbers = st.one_of(
    st.integers(-10**25, 10**25).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0", "1", "-1", "1e400", "nan", "inf", "-0", "2", "10", "255", "256",
                     "0.1", "65536", "²", "١", "0x10", "1_000"]))
# relative names inside the test's folder: no "..", no leading "/"
_segment = st.text(st.characters(codec="ascii", categories=("L", "N"),
                                 include_characters="-_. "), min_size=1, max_size=12) \
    .filter(lambda s: s not in (".", ".."))
paths = st.one_of(
    st.lists(_segment, min_size=1, max_size=3).map("/".join),
    st.sampled_from(["", ".", "a-file", "a-file/under", "a-folder", "full-folder",
                     "/proc/1/swarmlink", "x" * 300, "runs", "a-run", "a-run/run.rrd"]))
scenarios = st.one_of(st.sampled_from(list(builtin_names())), paths, text,
                      st.sampled_from(["a-file", "a-scenario.toml", "nonexistent.toml"]))

SET_KEYS = ("run.duration_s", "run.dt_s", "run.seed", "run.mode", "run.ack_timeout_s",
            "run.join_timeout_s", "run.record", "run.name", "bus.listen", "bus.lease_s",
            "bus.insecure", "bus.tls.ca", "bus.tls.cert", "bus.tls.key", "bus.zenoh_connect",
            "hosts.b.sysids", "hosts.b.channel", "hosts.*.sysids", "radio.sensitivity_dbm",
            "radio.tx_power_dbm", "antenna.elements", "antenna.spacing_wavelengths",
            "onboard.antenna_controller", "onboard.estimator", "onboard.avoidance",
            "onboard.sense_m", "world.airspace.kind", "world.airspace.size_m", "gcs.signing_key",
            "cooperative.design", "vehicle.1.sysid", "vehicle", "expect", "script", "nothing",
            "run", "run.duration_s.x", "")
toml_values = st.one_of(
    numbers, st.sampled_from(["true", "false", "[]", "[1, 2]", '["tcp/127.0.0.1:7447"]',
                              '["tls/198.18.0.1:7447"]', "{}", '{ sysids = "1-2" }',
                              '"1-100000"', '"1-99999999999999999999"', '"3-4"', '"gps"',
                              '"mpcm_pi"', '"torus"', "[[1]]", '"', "= =", "[", "{"]),
    text.map(lambda t: '"' + t.replace("\\", "").replace('"', "") + '"'), text)
set_items = st.tuples(st.one_of(st.sampled_from(SET_KEYS), text), toml_values) \
    .map(lambda kv: f"{kv[0]}={kv[1]}")
endpoints = st.one_of(text, st.sampled_from([
    "tcp/127.0.0.1:7447", "tls/127.0.0.1:7447", "udp:127.0.0.1:14550", "udp:localhost:0",
    "tcp/127.0.0.1:99999", "tls/198.18.0.1:7447", "quic/[::1]:7447", "127.0.0.1:7447",
    "udp:999.1.1.1:5", "tcp://127.0.0.1:8786"]))
names = st.one_of(text, st.sampled_from(["b", "c", "*", "$*", "a b", "a/b", "..", "x" * 64,
                                         "ca", "router", "b,b", ""]))


def _options(spec: dict[str, st.SearchStrategy | None]) -> st.SearchStrategy[list[str]]:
    """Some of the options (each at most once, in any order; None: a flag), with values."""
    def flat(chosen: list[tuple[str, str | None]]) -> list[str]:
        return [part for opt, val in chosen for part in ([opt] if val is None else [opt, val])]

    items = [st.tuples(st.just(opt), st.none() if strat is None else strat)
             for opt, strat in spec.items()]
    return st.lists(st.one_of(items), max_size=5, unique_by=lambda kv: kv[0]).map(flat)


_SCENARIO_OPTIONS = {"--set": set_items, "--seed": numbers, "--out": paths,
                     "--overwrite": None}
_SPECS: dict[str, tuple[list[st.SearchStrategy], dict]] = {
    "run": ([scenarios], {**_SCENARIO_OPTIONS, "--mode": st.one_of(
        st.sampled_from(["lockstep", "realtime"]), text), "--duration-s": numbers,
        "--quiet": None, "--hosts": st.one_of(text, st.sampled_from(
            ["b=3-4", "b=1-2,b=3-4", "*=3", "b=1-99999999999999999999", "=2", "b"])),
        "--viewer": None, "--gcs": endpoints, "--gcs-per-vehicle": None,
        "--external": st.one_of(text, st.sampled_from(["2=udp:127.0.0.1:14600",
                                                       "9=udp:127.0.0.1:1", "2=tcp:1",
                                                       "x=udp:a:1", "2=udp:198.18.0.1:5"]))}),
    "check": ([scenarios], {"--set": set_items, "--hosts": text}),
    "batch": ([scenarios], {**_SCENARIO_OPTIONS, "--runs": numbers, "--jobs": numbers,
                            "--scheduler": endpoints, "--quiet": None}),
    "test": ([st.one_of(paths, scenarios)], {"--jobs": numbers, "--junit": paths,
                                             "--inprocess": None, "--out": paths}),
    "airspace": ([], {"--protocol": st.one_of(text, st.sampled_from(
        ["none,stop", "stop,,turn", "fly"])), "--vehicles": st.one_of(text, st.sampled_from(
            ["2,4", "1", "2,99999", "²"])), "--box-m": numbers, "--speed-mps": numbers,
        "--sense-m": numbers, "--collide-m": numbers, "--steps": numbers,
        "--travel-steps": numbers, "--threshold": numbers, "--seed": numbers,
        "--jobs": numbers, "--scheduler": endpoints, "--out": paths}),
    "margins": ([], {"--edges": st.one_of(text, st.sampled_from(
        ["1-2,2-3", "²-1", "1-1", "1-2-3", "a-b", "1-2,,2-1"])), "--pinned": st.one_of(
            text, st.sampled_from(["1", "7", "1,2", ""])), "--scenario": scenarios,
        "--set": set_items, "--json": None, "--simulate": None, "--gain": numbers,
        "--design": st.one_of(st.sampled_from(["lqr", "graphical_game"]), text),
        "--delay-s": numbers, "--t-end-s": numbers, "--q": numbers, "--r": numbers,
        "--seed": numbers, "--out": paths, "--overwrite": None}),
    "view": ([paths], {"--web": None, "--screenshot": paths, "--at": st.one_of(
        text, numbers, st.sampled_from(["10,30", "1,,2", "-1", "inf", "99999"]))}),
    "certs": ([paths], {"--host": st.one_of(text, st.sampled_from(
        ["198.18.0.1,sim.lab", "not a host!!", "-x.example", "::1"])), "--agents": names,
        "--days": numbers, "--add": None}),
    "agent": ([], {"--connect": endpoints, "--name": names, "--certs": paths,
                   "--logs": paths, "--join-timeout-s": numbers, "--lease-s": numbers}),
    "bridge": ([paths], {"--gcs": endpoints, "--per-vehicle": None}),
    "new-app": ([paths], {"--slot": st.one_of(st.sampled_from(
        ["antenna_controller", "estimator"]), text), "--name": names}),
    "game": ([st.one_of(paths, st.sampled_from(["aircraft", "aircraft_weather", "nash_pair",
                                                "a-game.toml", "nope"]))],
             {"--points": numbers, "--monte-carlo": numbers, "--off-policy": None,
              "--seed": numbers, "--json": None}),
}


@st.composite
def argv(draw, command: str | None = None) -> list[str]:
    """One command line: a subcommand, its positionals (sometimes left out), its options."""
    cmd = command or draw(st.sampled_from(COMMANDS))
    positionals, options = _SPECS[cmd]
    out = [cmd]
    if draw(st.integers(0, 9)) > 0:  # now and then a required argument is missing
        out += [draw(p) for p in positionals]
    required = {"batch": ["--runs"], "agent": ["--connect", "--name"], "bridge": ["--gcs"]}
    drawn = draw(_options(options))
    for opt in required.get(cmd, []):
        if opt not in drawn and draw(st.integers(0, 9)) > 0:
            drawn += [opt, draw(options[opt])]
    return out + drawn


#: a valid command line per subcommand (in the folder the test prepares): the base that
#: `near_valid` changes in one or two places, so the checks deep in each command are reached
GOOD = {
    "run": ["run", "acda_pair", "--out", "o", "--quiet"],
    "check": ["check", "acda_pair"],
    "batch": ["batch", "acda_pair", "--runs", "2", "--out", "o", "--quiet"],
    "test": ["test", "a-test.toml", "--out", "o"],
    "airspace": ["airspace", "--steps", "100", "--vehicles", "2", "--out", "o"],
    "margins": ["margins", "--edges", "1-2,2-3", "--pinned", "1"],
    "view": ["view", "a-good-run", "--screenshot", "shots", "--at", "0.5"],
    "certs": ["certs", "c", "--agents", "b"],
    "agent": ["agent", "--connect", "tcp/127.0.0.1:7447", "--name", "b"],
    "bridge": ["bridge", "a-live-run", "--gcs", "udp:127.0.0.1:14550"],
    "new-app": ["new-app", "my-app"],
    "game": ["game", "aircraft_weather"],
}


@st.composite
def near_valid(draw) -> list[str]:
    """A `GOOD` command line with one or two options added or replaced by drawn values."""
    cmd = draw(st.sampled_from(COMMANDS))
    line = list(GOOD[cmd])
    options = _SPECS[cmd][1]
    for _ in range(draw(st.integers(1, 2))):
        opt = draw(st.sampled_from(sorted(options)))
        strat = options[opt]
        if opt in line and strat is not None and opt != "--set":
            line[line.index(opt) + 1] = draw(strat)
        else:
            line += [opt] if strat is None else [opt, draw(strat)]
    return line


command_lines = st.one_of(argv(), near_valid())
