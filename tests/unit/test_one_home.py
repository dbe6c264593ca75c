"""One home per piece of maths (the house-in-order issue): a second helper fails this test.

Angle wrapping lives in `comms.angles.wrap_angle`; torus differences, pairwise
differences and pair indices and the unicycle step in `comms.geometry`; the torus's
side (None for open airspace) in `Airspace.torus_m`; durations, rates and
stamps turned into ticks in `comms.timebase`; MAVLink's units in `comms.units`, the
scenario's home point in `comms.geo.home_of`, the commands and masks more than one
side builds in `comms.commands`; bus keys parsed in `comms.keys`; the command line's
lists in `ground.cli.inputs.comma_list`; the wall-clock metrics in
`ground.record.recorder.WALL_CLOCK_FIELDS`; free-space loss in `comms.radio`; truth
decoding in `comms.truth`; a process's log set-up and bus configuration in
`comms.process`, its signal handling in `comms.shell`. The patterns below are the shapes
the copies that were removed had; a new module that writes one of them again fails here.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("comms", "vehicles", "estimators", "controllers", "ground")

RULES = {
    "angle wrap": (re.compile(r"math\.remainder\([^)]*(2\.0 \* math\.pi|TWO_PI|2 \* math\.pi)"
                              r"|np\.(mod|remainder|fmod)\([^)]*math\.pi"
                              r"|math\.fmod\([^)]*(math\.pi|TWO_PI)"
                              r"|def wrap(_pi|_to_pi|_angle)\b"), "comms/angles.py"),
    "torus difference": (re.compile(r"\b(\w+) \* np\.(round|rint)\([^)]*/ \1\)"
                                    r"|% (box|size)\w* - (box|size)\w* / 2"
                                    r"|\+ (\w+) / 2\.?0?\) % \5 - \5 / 2"
                                    r"|math\.remainder\([^,]+, (b|box\w*|size\w*)\)"),
                         "comms/geometry.py"),
    "pairwise differences": (re.compile(r"torus_delta\(\w+\[[^\]]+\] - \w+\[[^\]]+\]"
                                        r"|np\.triu_indices\("),
                             "comms/geometry.py"),
    "the torus's side": (re.compile(r"kind == \"torus\" else None"),
                         "comms/scenario/records.py"),
    "durations to ticks": (re.compile(r"round\(.*/ ?[\w.]*dt(_s)?\)|ceil\(.*/ ?[\w.]*dt"
                                      r"|round\(1\.0 / \("), "comms/timebase.py"),
    "MAVLink units": (re.compile(r"time_usec \* 1e-6|\* 1e6\)|round\(\w+ \* 1e9\)"
                                 r"|& 0xFFFFFFFF|% 36000|\* 1e7\)"
                                 r"|\* 1000\.0\)\)|\* 100\.0\)\)|1e6 / \w+|split\(\"\\x00\""),
                      "comms/units.py"),
    "the scenario's home point": (re.compile(r"Home\(\w+(\.world)?\.home_lat_deg"), "comms/geo.py"),
    "shared MAVLink commands": (re.compile(r"POSITION_TARGET_TYPEMASK_X_IGNORE"
                                           r"|MAV_CMD_DO_PAUSE_CONTINUE, (0,|go\))"),
                                "comms/commands.py"),
    "bus keys by position": (re.compile(r"int\(\w+\.r?split\(\"/\"\)|\.rsplit\(\"/\", 1\)\[-1\]"),
                             "comms/keys.py"),
    "the command line's lists": (re.compile(r"args\.\w+\.split\(\",\"\)|\btext\.split\(\",\"\)"
                                            r"|\"hosts\", None\) or \"\"\)\.split"),
                                 "ground/cli/inputs.py"),
    "the wall-clock metrics": (re.compile(r"\"wall_s\", \"real_time_factor\""),
                               "ground/record/recorder.py"),
    "free-space loss": (re.compile(r"log10\(4\.0 \* math\.pi\)|/ \(4\.0 \* math\.pi\)"),
                        "comms/radio.py"),
    "truth decoding": (re.compile(r"MAVLINK_MSG_ID_SWARM_TRUTH\b|== \"SWARM_TRUTH\""),
                       "comms/truth.py"),
    "a process's start": (re.compile(r"BusConfig\.from_json\(|format=\"%\(asctime\)"),
                          "comms/process.py"),
    "a process's stop": (re.compile(r"signal\.signal\((signal\.)?SIG(TERM|INT), "
                                    r"(?!signal\.SIG_)|signal\.signal\(sig, lambda"),
                         "comms/shell.py"),
}


def sources():
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if "dialect" not in path.parts:
                yield path


@pytest.mark.parametrize("what", sorted(RULES))
def test_each_piece_of_maths_has_one_home(what):
    pattern, home = RULES[what]
    offenders = [f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
                 for path in sources() if path.relative_to(ROOT).as_posix() != home
                 for n, line in enumerate(path.read_text().splitlines(), 1)
                 if pattern.search(line)]
    assert offenders == [], f"{what} belongs in {home}:\n" + "\n".join(offenders)


def test_the_rules_catch_the_copies_that_were_removed():
    removed = {"angle wrap": ["x = math.remainder(x, 2.0 * math.pi)",
                              "h = np.mod(b + math.pi, 2.0 * math.pi) - math.pi",
                              "def wrap_pi(angle_rad):"],
               "torus difference": ["d -= b * np.round(d / b)",
                                    "dx = (dx + box / 2) % box - box / 2",
                                    "dx, dy = (dx + b / 2) % b - b / 2, (dy + b / 2) % b - b / 2",
                                    "ex = math.remainder(ex, b)"],
               "pairwise differences": ["dx = torus_delta(xy[None, :, 0] - xy[:, None, 0], box_m)",
                                        "return (torus_delta(x[:, None, :] - x[:, :, None], b),",
                                        "return np.triu_indices(n, 1)"],
               "the torus's side": ['box = a.size_m if a.kind == "torus" else None'],
               "durations to ticks": [
                   "self.heartbeat_every = max(1, int(round(1.0 / scn.run.dt_s)))",
                   "at = int(round(msg.time_usec * 1e-6 / dt))",
                   "return int(math.ceil(at_s / scn.run.dt_s - 1e-9))",
                   "return max(1, int(round(1.0 / (rate_hz * dt_s))))",
                   "self.flush_ticks = max(1, round(flush_s / dt_s))"],
               "MAVLink units": ["return int(round(t_s * 1000)) & 0xFFFFFFFF",
                                 "us = int(round(t_s * 1e6))",
                                 "stamp = round(t_s * 1e9)",
                                 "h.gps_time_s = msg.time_usec * 1e-6",
                                 "hdg = int(round(enu_rad_to_compass_deg(h) * 100.0)) % 36000",
                                 "s, int(round(lat * 1e7)), int(round(lon * 1e7)),",
                                 "rate = 1e6 / interval_us",
                                 'return text.split("\\x00", 1)[0]'],
               "the scenario's home point": [
                   "self.home = Home(scn.world.home_lat_deg, scn.world.home_lon_deg, h)",
                   "return Home(w.home_lat_deg, w.home_lon_deg, w.home_alt_m)"],
               "shared MAVLink commands": [
                   "_VELOCITY_ONLY = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | y",
                   "sysid, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0,",
                   "return [(s, _command(s, mav.MAV_CMD_DO_PAUSE_CONTINUE, go)) for s in a]"],
               "bus keys by position": ['sysid = int(key.split("/")[-3])',
                                        'recorder.truth(int(key.split("/")[-2]), t, payload)',
                                        'name = key.rsplit("/", 1)[-1]'],
               "the command line's lists": [
                   'for item in (e.strip() for e in args.edges.split(",") if e.strip()):',
                   'return [kind(v) for v in text.split(",") if v]',
                   'for item in (h.strip() for h in (getattr(args, "hosts", None) or "")'
                   '.split(","))'],
               "the wall-clock metrics": [
                   'WALL_CLOCK = ("wall_s", "real_time_factor", "startup_s", "barrier")'],
               "free-space loss": ["p = tx - 20.0 * math.log10(4.0 * math.pi)"],
               "truth decoding": ['if msg.get_type() == "SWARM_TRUTH":'],
               "a process's start": [
                   "cfg = BusConfig.from_json(args.bus)",
                   'format="%(asctime)s %(name)s %(levelname)s %(message)s")'],
               "a process's stop": [
                   "signal.signal(signal.SIGTERM, on_signal)",
                   "signal.signal(sig, lambda *_: stop.set())"]}
    for what, lines in removed.items():
        for line in lines:
            assert RULES[what][0].search(line), (what, line)
