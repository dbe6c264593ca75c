"""The ``swarmlink`` command line (docs/interfaces.md).

Exit codes: 0 success, 1 the run failed or was interrupted, 2 bad input.
"""

from __future__ import annotations

import argparse
import logging
import sys

from comms.scenario import (
    ScenarioError,
)
from controllers.variant import batched_by_default
from ground import GroundError
from ground.cli.game import cmd_game
from ground.cli.hosts import cmd_agent, cmd_bridge, cmd_certs
from ground.cli.inputs import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    BadInput,
    path_name,
)
from ground.cli.new_app import cmd_new_app
from ground.cli.runs import cmd_batch, cmd_check, cmd_run, cmd_scenarios, cmd_test, cmd_view
from ground.cli.studies import cmd_airspace, cmd_margins

#: the arguments that name files or folders (attribute, as the user wrote it)
PATH_ARGUMENTS = (("scenario", "SCENARIO"), ("game", "NAME|FILE"), ("targets", "PATH_OR_NAME"),
                  ("run", "RUN"), ("dir", "DIR"), ("out", "--out"), ("screenshot", "--screenshot"),
                  ("junit", "--junit"), ("certs", "--certs"), ("logs", "--logs"))
MAX_ERRORS_SHOWN = 20  # a scenario with thousands of errors prints these, then "and N more"

log = logging.getLogger("swarmlink")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarmlink", description=__doc__.splitlines()[0])
    p.add_argument("-v", "--verbose", action="store_true")
    sub = p.add_subparsers(dest="command", required=True)

    def scenario_args(sp, run_options: bool = True):
        sp.add_argument("scenario", help="a TOML file or a built-in scenario name")
        sp.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                        help="override a scenario value (repeatable)")
        if run_options:
            sp.add_argument("--seed", type=int)
            out_options(sp)

    def out_options(sp, default: str = "runs/<name>-<UTC time>"):
        sp.add_argument("--out", help=f"output folder (default {default}); must be new or empty")
        sp.add_argument("--overwrite", action="store_true",
                        help="clear --out first (only a previous swarmlink output)")

    run = sub.add_parser("run", help="launch the multi-process co-simulation")
    scenario_args(run)
    run.add_argument("--mode", choices=("lockstep", "realtime"))
    run.add_argument("--duration-s", type=float, dest="duration_s")
    run.add_argument("--pack", type=int, metavar="K",
                     help="up to K vehicles per process, and K companions ([run] pack)")
    run.add_argument("--quiet", action="store_true", help="no progress line")
    run.add_argument("--hosts", metavar="NAME=SYSIDS[,NAME=SYSIDS]",
                     help="run those vehicles and their companions on agent NAME "
                          "(`swarmlink agent --name NAME` on that host; see [hosts])")
    run.add_argument("--external", metavar="SYSID=udp:HOST:PORT[,...]",
                     help="your own program is that UAV's companion, over MAVLink on UDP "
                          "(lockstep handshake: TIMESYNC; see the README)")
    run.add_argument("--viewer", action="store_true",
                     help="also stream the recording to a Rerun viewer it spawns")
    run.add_argument("--gcs", metavar="udp:HOST:PORT",
                     help="send every vehicle's MAVLink there "
                          "(QGroundControl: udp:127.0.0.1:14550)")
    run.add_argument("--gcs-per-vehicle", action="store_true", dest="gcs_per_vehicle",
                     help="one local UDP port per vehicle instead of one for all")
    run.set_defaults(func=cmd_run)

    check = sub.add_parser("check", help="validate a scenario only")
    scenario_args(check, run_options=False)
    check.set_defaults(func=cmd_check)

    scen = sub.add_parser("scenarios", help="list the built-in scenarios")
    scen.set_defaults(func=cmd_scenarios)

    batch = sub.add_parser("batch", help="repeat a scenario in-process over N seeds")
    scenario_args(batch)
    batch.add_argument("--runs", type=int, required=True)
    batch.add_argument("--jobs", type=int, default=1, help="local processes")
    batch.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                       help="run on this Dask distributed scheduler's workers instead")
    batch.add_argument("--quiet", action="store_true", help="no progress lines")
    batch.set_defaults(func=cmd_batch)
    test = sub.add_parser("test", help="run scenarios with expectations, report pass/fail")
    test.add_argument("targets", nargs="+", metavar="PATH_OR_NAME",
                      help="scenario files, folders of them, built-in names, or 'builtins'")
    test.add_argument("--jobs", type=int, default=1)
    test.add_argument("--junit", help="write JUnit XML here")
    test.add_argument("--inprocess", action="store_true", help="run without processes")
    out_options(test, "runs/test-<UTC time>")
    test.set_defaults(func=cmd_test)

    bridge = sub.add_parser("bridge", help="connect ground stations to a running swarm")
    bridge.add_argument("run", help="the output folder of a running `swarmlink run`")
    bridge.add_argument("--gcs", required=True, metavar="udp:HOST:PORT")
    bridge.add_argument("--per-vehicle", action="store_true", dest="per_vehicle")
    bridge.set_defaults(func=cmd_bridge)

    view = sub.add_parser("view", help="a run's recording in the Rerun viewer, or screenshots")
    view.add_argument("run", help="the output folder of a `swarmlink run`")
    view.add_argument("--web", action="store_true",
                      help="serve the web viewer on 127.0.0.1 and print its URL")
    view.add_argument("--screenshot", metavar="DIR",
                      help="render PNGs headless into DIR instead of opening a window")
    view.add_argument("--at", default="10,30", metavar="S,...",
                      help="sim times of the screenshots, in seconds (default 10,30)")
    view.set_defaults(func=cmd_view)

    marg = sub.add_parser("margins", help="lambda_R and the stability margins of a "
                                          "cooperative-tracking graph (docs/models.md 8.1)")
    marg.add_argument("--edges", default="", metavar="J-I,...",
                      help="directed edges: J-I means agent I receives J's state")
    marg.add_argument("--pinned", default="", metavar="I,...",
                      help="the agents that receive the leader's state")
    marg.add_argument("--scenario", metavar="NAME|FILE",
                      help="the designed graph of a scenario's [cooperative] section instead "
                           "(and, with --simulate, its weights and design)")
    marg.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                      help="override a --scenario value (repeatable)")
    marg.add_argument("--json", action="store_true", help="one JSON object instead of text")
    marg.add_argument("--simulate", action="store_true",
                      help="also simulate the double-integrator network (LQR) and write "
                           "margins.json and sync_errors.png")
    marg.add_argument("--gain", type=float, help="--simulate: input gain on every channel "
                                                   "(-1000 to 1000, default 1)")
    marg.add_argument("--design", choices=("lqr", "graphical_game"), default=None,
                      help="--simulate's gains: one local LQR gain (the default), or the "
                           "graphical game's one per agent (docs/models.md 8.2)")
    marg.add_argument("--delay-s", type=float, dest="delay_s",
                      help="--simulate: input delay (0-60 s, default 0)")
    marg.add_argument("--t-end-s", type=float, dest="t_end_s",
                      help="--simulate: how long (at most 3600 s, default 30)")
    marg.add_argument("--q", type=float, help="--simulate: LQR state weight, Q = q I "
                                              "(above 0, at most 1e6, default 1)")
    marg.add_argument("--r", type=float, help="--simulate: LQR input weight, R = r I "
                                              "(above 0, at most 1e6, default 1)")
    marg.add_argument("--seed", type=int, help="--simulate: the initial states' seed "
                                               "(default 1)")
    marg.add_argument("--dt", type=float, dest="dt_s", metavar="S",
                      help="also the exact margins of the loop sampled every S seconds "
                           "(docs/models.md 8.4: the discrete design, neighbours one tick "
                           "late; --q, --r, --design apply); with --scenario its run.dt_s "
                           "unless given")
    out_options(marg, "runs/margins, replaced each time")
    marg.set_defaults(func=cmd_margins)

    game = sub.add_parser("game", help="solve and learn a differential game under random "
                                       "parameters (docs/models.md 9)")
    game.add_argument("game", metavar="NAME|FILE",
                      help="a game TOML file or a built-in game (aircraft, aircraft_weather, "
                           "pursuit_axis, nash_pair)")
    game.add_argument("--points", type=int, help="MPCM points per parameter (over [learn])")
    game.add_argument("--monte-carlo", type=int, dest="monte_carlo", metavar="DRAWS",
                      help="Monte Carlo draws per state instead of MPCM points (0: MPCM)")
    game.add_argument("--off-policy", action="store_const", const=True, dest="off_policy",
                      help="learn off-policy from intervals recorded once (fixed parameters)")
    game.add_argument("--seed", type=int, help="the sampled states' seed (over [learn])")
    game.add_argument("--json", action="store_true", help="one JSON object instead of text")
    game.set_defaults(func=cmd_game)

    agent = sub.add_parser("agent", help="on another host: run the nodes a launcher assigns")
    agent.add_argument("--connect", required=True, metavar="tls/HOST:PORT",
                       help="the launcher's router endpoint (its [bus] listen)")
    agent.add_argument("--name", required=True,
                       help="this host's name in [hosts] (with --certs, the common name of "
                            "its certificate)")
    agent.add_argument("--certs", metavar="DIR",
                       help="mutual TLS from DIR/ca.pem and DIR/<name>.pem, <name>.key "
                            "(`swarmlink certs`)")
    agent.add_argument("--logs", default="agent-logs", help="where the nodes' logs are kept")
    agent.add_argument("--join-timeout-s", type=float, default=3600.0, dest="join_timeout_s",
                       help="give up if no run is assigned within this long")
    agent.add_argument("--lease-s", type=float, default=10.0, dest="lease_s",
                       help="the transport lease: a host silent this long is lost")
    agent.set_defaults(func=cmd_agent)

    certs = sub.add_parser("certs", help="a test CA and certificates for mutual TLS")
    certs.add_argument("dir", help="where to write ca.pem, router.pem, <agent>.pem and keys")
    certs.add_argument("--host", default="", metavar="ADDR,...",
                       help="addresses or names agents reach the router at (with "
                            "localhost and 127.0.0.1)")
    certs.add_argument("--agents", default="", metavar="NAME,...", help="one certificate each")
    certs.add_argument("--days", type=int, default=30)
    certs.add_argument("--add", action="store_true",
                       help="add --agents' certificates to DIR, signed by the CA already "
                            "there (without it, a folder holding a CA is refused)")
    certs.set_defaults(func=cmd_certs)

    new = sub.add_parser("new-app", help="write an installable package with one onboard app "
                                         "(the template), its entry point and its test")
    new.add_argument("dir", help="the package's folder (new or empty)")
    new.add_argument("--slot", default="antenna_controller", help="the app's slot")
    new.add_argument("--name", help="the package and entry-point name (default: DIR's name)")
    new.set_defaults(func=cmd_new_app)

    air = sub.add_parser("airspace", help="airspace statistics: theory beside simulation")
    air.add_argument("--protocol", default="none,stop,turn,reverse")
    air.add_argument("--vehicles", default="2,4,6,8")
    air.add_argument("--box-m", type=float, default=20.0, dest="box_m")
    air.add_argument("--speed-mps", type=float, default=1.0, dest="speed_mps",
                     help="metres per step (steps are 1 s)")
    air.add_argument("--sense-m", type=float, default=2.0, dest="sense_m")
    air.add_argument("--collide-m", type=float, dest="collide_m",
                     help="collision distance (default 1, below --sense-m)")
    air.add_argument("--steps", type=int, default=200_000, help="scored steps per fleet size")
    air.add_argument("--travel-steps", type=int, default=1, dest="travel_steps")
    air.add_argument("--threshold", type=float, default=0.05)
    air.add_argument("--seed", type=int, default=1)
    air.add_argument("--jobs", type=int, default=1, help="local processes")
    air.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                     help="run on this Dask distributed scheduler's workers instead")
    out_options(air, "runs/airspace, replaced each time")
    air.set_defaults(func=cmd_airspace)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on bad options, 0 on --help
        return int(exc.code or 0)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        batched_by_default()  # a bad SWARMLINK_COMPANION fails here, not in every node
    except ValueError as exc:
        print(f"swarmlink {args.command}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        for attr, option in PATH_ARGUMENTS:  # names the system cannot look up, refused once
            values = getattr(args, attr, None)
            for value in values if isinstance(values, list) else [values]:
                if isinstance(value, str):
                    path_name(option, value)
        return args.func(args)
    except ScenarioError as exc:
        for line in exc.errors[:MAX_ERRORS_SHOWN]:
            print(line, file=sys.stderr)
        if len(exc.errors) > MAX_ERRORS_SHOWN:
            print(f"and {len(exc.errors) - MAX_ERRORS_SHOWN} more", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BadInput as exc:
        print(f"swarmlink {args.command}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except GroundError as exc:
        print(f"swarmlink: {exc}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    raise SystemExit(main())
