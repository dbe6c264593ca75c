"""The run commands: ``run``, ``check``, ``scenarios``, ``batch``, ``test`` and ``view``."""

from __future__ import annotations

import datetime as dt
import logging
import sys
import threading
from pathlib import Path

from comms.keys import AGENT_NAME, AGENT_NAME_RULE
from comms.scenario import (
    ScenarioError,
    builtin_names,
    load_scenario,
    read_raw,
    resolve_path,
)
from comms.shell import stopping_on_signals
from ground.cli.inputs import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_OK,
    BadInput,
    comma_list,
    output_folder,
    router_reachable,
    udp_endpoint,
)
from ground.record.outputs import write_json_atomic

log = logging.getLogger("swarmlink")


def _load(args) -> object:
    overrides = list(getattr(args, "set", None) or [])
    if getattr(args, "mode", None):
        overrides.append(f"run.mode={args.mode}")
    if getattr(args, "duration_s", None) is not None:
        overrides.append(f"run.duration_s={args.duration_s}")
    if getattr(args, "pack", None) is not None:
        overrides.append(f"run.pack={args.pack}")
    named: set[str] = set()
    for item in comma_list("--hosts", getattr(args, "hosts", None)):
        name, eq, sysids = (part.strip() for part in item.partition("="))
        if not eq or not name:
            raise BadInput(f"--hosts: expected NAME=SYSIDS such as b=17-32, found {item!r}")
        if not AGENT_NAME.fullmatch(name):
            raise BadInput(f"--hosts: expected a name of {AGENT_NAME_RULE} before '=', "
                           f"found {name!r}")
        if name in named:  # b=1-2,b=3-4 would quietly keep the last
            raise BadInput(f"--hosts: expected each host once, found {name} twice (several "
                           f"ranges for one host go in [hosts]: {name} = {{ sysids = "
                           f"\"1-2,5\" }})")
        named.add(name)
        if '"' in sysids or "\\" in sysids:
            raise BadInput(f"--hosts: expected sysid ranges such as 17-32, found {sysids!r}")
        overrides.append(f'hosts.{name}.sysids="{sysids}"')
    for item in comma_list("--external", getattr(args, "external", None)):
        sysid, eq, endpoint = (part.strip() for part in item.partition("="))
        if not eq or not sysid.isascii() or not sysid.isdigit() or '"' in endpoint:
            raise BadInput(f"--external: expected SYSID=udp:HOST:PORT such as "
                           f"2=udp:127.0.0.1:14600, found {item!r}")
        overrides.append(f'vehicle.{sysid}.companion.external="{endpoint}"')
    scn = load_scenario(args.scenario, tuple(overrides), seed=getattr(args, "seed", None))
    from ground.record.expect import expectation_problems

    problems = expectation_problems(scn)
    if scn.onboard.companions:  # every app imported and its parameters checked, here
        from controllers.app_loading import check_scenario

        problems += check_scenario(scn)
    if problems:
        raise ScenarioError([f"{scn.source}: {p}" for p in problems])
    tls = scn.bus.tls
    if tls.given:  # read as the router will, so a bad file is one line before anything runs
        from ground.live.certs import CertError, check_tls

        try:
            check_tls(tls.ca, tls.cert, tls.key, where=f"{scn.source}: bus.tls")
        except CertError as exc:
            raise BadInput(str(exc)) from None
    return scn


def _out_dir(args, name: str) -> Path:
    """The checked, empty output folder: ``--out`` or ``runs/<name>-<UTC time>`` (made now)."""
    overwrite = getattr(args, "overwrite", False)
    if args.out is not None:
        return output_folder(args.out, overwrite)
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    base = Path("runs") / f"{name}-{stamp}"
    path, n = base, 1
    while path.exists():  # two runs in the same second
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return output_folder(str(path))


def _point_latest(out_dir: Path) -> None:
    latest = out_dir.parent / "latest"
    try:
        if latest.is_symlink() or latest.exists():
            latest.unlink()
        latest.symlink_to(out_dir.name)
    except OSError as exc:
        log.warning("could not point %s at %s: %s", latest, out_dir, exc)


def _summary(metrics: dict) -> str:
    rows = [("vehicle", "lost", "distance_m", "mean_speed_mps", "gps_fix_ratio", "telemetry")]
    for sysid, v in metrics["vehicles"].items():
        frames = metrics.get("telemetry", {}).get(sysid, {}).get("frames", 0)
        rows.append((sysid, "yes" if v["lost"] else "no", f"{v['distance_m']:.1f}",
                     f"{v['mean_speed_mps']:.2f}", f"{v['gps_fix_ratio']:.3f}", str(frames)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    head = (f"{metrics['scenario']} seed {metrics['seed']} {metrics['mode']}: "
            f"{metrics['ticks']} ticks, {metrics['sim_s']:.1f} s sim in "
            f"{metrics['wall_s']:.2f} s wall (RTF {metrics['real_time_factor']:.1f}x)")
    return "\n".join([head, *lines, *_cooperative_summary(metrics)])


def _cooperative_summary(metrics: dict) -> list[str]:
    coop = metrics.get("cooperative")
    if coop is None:
        return []
    fmt = "{:.2f}".format
    errors = ", ".join(f"{s}: {fmt(f['mean_error_m'])}/{fmt(f['max_error_m'])}/"
                       f"{fmt(f['final_error_m'])}" for s, f in coop["followers"].items()
                       if f["samples"])
    lam = coop["lambda_r"]
    ratio = coop["margin_guaranteed_ratio"]
    return [f"formation ({coop['design']}, leader {coop['leader']}) error mean/max/final m: "
            f"{errors}",
            f"live graph: lambda_R mean {fmt(lam['mean'] or 0.0)} min {fmt(lam['min'] or 0.0)}"
            f"; margin guaranteed {100 * (ratio or 0.0):.0f} % of the time, no spanning tree "
            f"{coop['no_spanning_tree_s']:.1f} s"]


def cmd_run(args) -> int:
    from ground.cli.inputs import scenario_warnings
    from ground.live.launcher import LaunchError
    from ground.start import launch

    scn = _load(args)
    for line in scenario_warnings(scn):  # what check says, said again where it matters
        print(f"{scn.source}: warning: {line}", file=sys.stderr)
    gcs = udp_endpoint(args.gcs) if args.gcs is not None else None
    router_reachable(scn.bus.zenoh_connect)
    out_dir = _out_dir(args, scn.run.name)
    # from here on, a signal ends the run with a complete folder
    try:
        with stopping_on_signals(threading.Event(), "stopping the run", logging.WARNING) as stop:
            result = launch(scn, out_dir, show_progress=not args.quiet, stop=stop,
                            viewer=args.viewer, gcs=gcs, gcs_per_vehicle=args.gcs_per_vehicle)
    except LaunchError as exc:
        print(f"swarmlink run: {exc}", file=sys.stderr)
        return EXIT_FAILED
    if not args.out:
        _point_latest(out_dir)
    print(_summary(result.metrics))
    for o in result.metrics.get("expectations", []):
        print(f"{'ok  ' if o['passed'] else 'FAIL'} {o['expect']}: found {o['found']!r}")
    for name in result.lost:
        host = scn.host_of(name)
        where = out_dir / "logs" / f"{name}.log" if host is None else \
            f"its log on agent {host}'s host"
        print(f"lost: {name} (see {where})")
    print(f"output: {out_dir}")
    return result.exit_code


def cmd_check(args) -> int:
    from ground.cli.inputs import scenario_warnings

    scn = _load(args)
    print(f"{scn.source}: ok ({len(scn.vehicles)} vehicles, {scn.run.ticks} ticks)")
    for line in scenario_warnings(scn):
        print(f"{scn.source}: warning: {line}", file=sys.stderr)
    return EXIT_OK


def cmd_scenarios(_args) -> int:
    for name in builtin_names():
        path = resolve_path(name)
        first = path.read_text().splitlines()[0].lstrip("# ").strip()
        raw = read_raw(path)
        print(f"{name:<16} {len(raw.get('vehicle', []))} UAVs  {first}")
    return EXIT_OK


def _at_least(option: str, value: int, minimum: int, maximum: int | None = None) -> None:
    if value < minimum or (maximum is not None and value > maximum):
        upper = f" and at most {maximum}" if maximum is not None else ""
        raise BadInput(f"{option}: expected a whole number of at least {minimum}{upper}, "
                       f"found {value}")


def _variants(sets: list[str] | None) -> tuple[int, str, list[str]] | None:
    """The one ``--set KEY=A,B,...`` that sweeps (a value that is no TOML value and holds
    commas): its index, key and values; None if no --set sweeps."""
    from comms.scenario.overrides import parse_override_value

    found = []
    for i, item in enumerate(sets or []):
        key, eq, value = item.partition("=")
        if eq and "," in value and isinstance(parse_override_value(value), str) \
                and parse_override_value(value) == value:
            found.append((i, key.strip(), [v.strip() for v in value.split(",")]))
    if len(found) > 1:
        raise BadInput(f"--set: expected at most one swept key (KEY=A,B,...), found "
                       f"{', '.join(k for _, k, _ in found)}")
    if found:
        _, key, values = found[0]
        if len(set(values)) != len(values) or not all(values):
            raise BadInput(f"--set {key}: expected distinct, non-empty variants, found "
                           f"{','.join(values)!r}")
    return found[0] if found else None


def cmd_batch(args) -> int:
    from ground.studies.batch import compare, run_batch

    _at_least("--runs", args.runs, 1, 100_000)
    _at_least("--jobs", args.jobs, 1, 256)
    from ground.studies.sweep import check_scheduler, stderr_progress

    sweep = _variants(args.set)
    labels = sweep[2] if sweep else [None]
    scenarios = []
    for label in labels:  # every variant checked before the first run
        sets = list(args.set or [])
        if sweep is not None:
            sets[sweep[0]] = f"{sweep[1]}={label}"
        scenarios.append(_load(argparse_copy(args, set=sets)))
    scheduler = check_scheduler(args.scheduler) if args.scheduler else None
    out_dir = _out_dir(args, f"{scenarios[0].run.name}-batch")
    summaries = [run_batch(scn, args.runs, jobs=args.jobs, scheduler=scheduler,
                           progress=None if args.quiet else stderr_progress("batch"))
                 for scn in scenarios]
    if sweep is None:
        report = summaries[0]
    else:
        report = compare(sweep[1], labels, summaries)
    write_json_atomic(out_dir / "batch.json", report.to_json())
    print(report.table())
    print(f"output: {out_dir / 'batch.json'}")
    return EXIT_OK


def argparse_copy(args, **changes):
    """``args`` with some attributes replaced (each variant's own --set list)."""
    import argparse

    return argparse.Namespace(**{**vars(args), **changes})


def cmd_test(args) -> int:
    from ground.testing.scenario_tests import collect, junit, run_all, table

    scenarios = collect(args.targets)
    if not scenarios:
        print("swarmlink test: no scenario with [[expect]] found in "
              + ", ".join(args.targets), file=sys.stderr)
        return EXIT_BAD_INPUT
    _at_least("--jobs", args.jobs, 1, 256)
    out = _out_dir(args, "test")
    results = run_all(scenarios, out, inprocess=args.inprocess, jobs=args.jobs)
    print(table(results))
    if args.junit:
        junit(results, Path(args.junit))
        print(f"wrote {args.junit}")
    return EXIT_OK if all(r.passed for r in results) else EXIT_FAILED


def cmd_view(args) -> int:
    from ground.rerun.view import (
        check_readable,
        open_viewer,
        parse_times,
        recording,
        require_vulkan,
        screenshot_folder,
        screenshots,
    )

    rrd, last_tick, end_s = recording(args.run)
    if args.screenshot is None:
        return open_viewer(rrd, args.web)
    check_readable(rrd)
    times = parse_times(args.at, end_s)
    out = screenshot_folder(args.screenshot)
    try:
        require_vulkan()  # after the inputs, before anything is made: the machine
        written = screenshots(rrd, last_tick, out, times)
    except RuntimeError as exc:
        print(f"view: {exc}", file=sys.stderr)
        return EXIT_FAILED
    for path in written:
        print(path)
    return EXIT_OK
