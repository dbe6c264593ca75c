"""The study commands: ``airspace`` (collision probability and capacity against theory) and
``margins`` (a graph's stability margins, simulated if asked)."""

from __future__ import annotations

import json
import math
import sys

from ground.cli.inputs import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    BadInput,
    comma_list,
    output_folder,
)
from ground.record.outputs import write_json_atomic

COLLIDE_M = 1.0  # airspace --collide-m's default


def _csv(option: str, kind, text: str) -> list:
    return comma_list(option, text, kind, "whole numbers" if kind is int else "names")


def cmd_airspace(args) -> int:
    from controllers.avoidance import PROTOCOLS
    from ground.studies.airspace.engine import AirspaceParams
    from ground.studies.airspace.report import run_airspace, table, write

    args.collide_given = args.collide_m is not None
    if args.collide_m is None:
        args.collide_m = COLLIDE_M
    protocols = _csv("--protocol", str, args.protocol)
    bad = [p for p in protocols if p not in PROTOCOLS]
    fleet = _csv("--vehicles", int, args.vehicles)
    errors = []
    if not protocols:
        errors.append(f"--protocol: expected some of {', '.join(PROTOCOLS)}, found none")
    if fleet and max(fleet) > 10_000:
        errors.append(f"--vehicles: expected fleet sizes <= 10000, found {max(fleet)}")
    for name, hi in (("steps", 100_000_000), ("travel_steps", 1_000_000)):
        value = getattr(args, name)
        if not 1 <= value <= hi:
            errors.append(f"--{name.replace('_', '-')}: expected a whole number in 1-{hi}, "
                          f"found {value}")
    if bad:
        errors.append(f"--protocol: expected some of {', '.join(PROTOCOLS)}, found {bad}")
    if not fleet or min(fleet) < 2:
        errors.append(f"--vehicles: expected fleet sizes >= 2, found {args.vehicles!r}")
    for name in ("box_m", "speed_mps", "sense_m", "collide_m"):
        value = getattr(args, name)
        # from a micrometre: the closed forms square the lengths (1e-200 m squared is 0)
        if not 1e-6 <= value <= 1e6:  # also false for nan
            errors.append(f"--{name.replace('_', '-')}: expected a number in [1e-6, 1e6], "
                          f"found {value}")
    if not 1 <= args.jobs <= 256:
        errors.append(f"--jobs: expected a whole number in 1-256, found {args.jobs}")
    if 1e-6 <= args.sense_m <= 1e6 and 1e-6 <= args.box_m <= 1e6 \
            and args.sense_m > args.box_m / 2:
        # the closed forms (docs/models.md section 7) hold for discs that fit in the torus
        errors.append(f"--box-m: expected at least twice --sense-m = {args.sense_m:g} (the "
                      f"theory's discs must fit in the torus), found {args.box_m:g}")
    if args.seed < 0:  # numpy's SeedSequence takes no negative entropy
        errors.append(f"--seed: expected a whole number of at least 0, found {args.seed}")
    if not 0 < args.threshold < 1:
        errors.append(f"--threshold: expected a probability in (0, 1), found {args.threshold}")
    if args.collide_m >= args.sense_m:  # name the one the user wrote, not a default
        if args.collide_given:
            errors.append(f"--collide-m: expected below --sense-m = {args.sense_m:g}, "
                          f"found {args.collide_m:g}")
        else:
            errors.append(f"--sense-m: expected above --collide-m's default "
                          f"{args.collide_m:g}, found {args.sense_m:g}")
    if errors:
        for e in errors:
            print(f"swarmlink airspace: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    params = AirspaceParams(box_m=args.box_m, speed_mps=args.speed_mps, sense_m=args.sense_m,
                            collide_m=args.collide_m, steps=args.steps,
                            travel_steps=args.travel_steps, seed=args.seed,
                            steps_per_replica=min(args.steps, 4000),
                            burn_in=min(1000, args.steps))
    out = output_folder("runs/airspace", overwrite=True) if args.out is None \
        else output_folder(args.out, args.overwrite)
    from ground.studies.sweep import check_scheduler, stderr_progress

    scheduler = check_scheduler(args.scheduler) if args.scheduler else None
    report, results = run_airspace(protocols, fleet, params, args.threshold,
                                   scheduler=scheduler, jobs=args.jobs,
                                   progress=stderr_progress("airspace") if scheduler else None)
    print(table(report))
    for path in write(report, results, params, out):
        print(f"wrote {path}")
    return EXIT_OK


def _ids(option: str, text: str) -> list[int]:
    return comma_list(option, text, int, "agent ids")


def _margins_graph(args):
    """The graph of ``--edges``/``--pinned``, or of ``--scenario``'s [cooperative] section."""
    from controllers.cooperative import CooperativeError, Graph

    if args.scenario is not None:
        if args.edges or args.pinned:
            raise BadInput("--scenario: expected either a scenario or --edges/--pinned, "
                           "found both")
        from comms.scenario import load_scenario
        from controllers.formation import designed_graph

        scn = load_scenario(args.scenario, tuple(args.set))
        if not scn.cooperative.enabled:
            raise BadInput(f"--scenario: expected a scenario with a [cooperative] section, "
                           f"found none in {scn.source}")
        if args.dt_s is None:
            args.dt_s = scn.run.dt_s
        return designed_graph(scn.cooperative), scn.cooperative
    if args.set:
        raise BadInput(f"--set: expected only with --scenario (it overrides the scenario's "
                       f"values), found --set {args.set[0]} without it")
    edges = []
    for item in comma_list("--edges", args.edges):
        parts = item.split("-")
        try:
            if len(parts) != 2:
                raise ValueError
            edges.append((int(parts[0]), int(parts[1])))
        except ValueError:  # int() takes only decimal digits: not a superscript
            raise BadInput(f"--edges: expected J-I pairs (I receives J's state) such as 1-2, "
                           f"found {item!r}") from None
    pinned = _ids("--pinned", args.pinned)
    if not pinned:
        raise BadInput("--pinned: expected the agents that receive the leader's state, "
                       "found none")
    agents = {a for e in edges for a in e}
    strangers = [p for p in pinned if edges and p not in agents]
    if strangers:
        known = ", ".join(map(str, sorted(agents)))
        raise BadInput(f"--pinned: expected agents of --edges ({known}), found "
                       f"{', '.join(map(str, strangers))}")
    try:
        return Graph.from_edges(edges, pinned), None
    except CooperativeError as exc:
        raise BadInput(f"--edges: {exc}") from None


#: --simulate's options: (default, range text, test); given without --simulate they would be
#: silently ignored, so they are refused
SIMULATE_OPTIONS = {
    "gain": (1.0, "-1000 to 1000", lambda v: abs(v) <= 1e3),
    "delay_s": (0.0, "0-60 s", lambda v: 0.0 <= v <= 60.0),
    "t_end_s": (30.0, "above 0 and at most 3600 s", lambda v: 0.0 < v <= 3600.0),
    "q": (1.0, "above 0 and at most 1e6", lambda v: 0.0 < v <= 1e6),
    "r": (1.0, "above 0 and at most 1e6", lambda v: 0.0 < v <= 1e6),
    "seed": (1, "a whole number of at least 0", lambda v: v >= 0),
    "design": (None, "lqr or graphical_game", lambda v: True),
}


#: the options of the design, which the sampled margins (--dt) use too
DESIGN_OPTIONS = ("q", "r", "design")


def _simulate_options(args) -> None:
    """Each --simulate option given only with --simulate (the design's also with --dt) and
    within its range; the defaults filled in (the parser leaves them None, so that a given
    one can be told apart)."""
    if args.dt_s is not None and not (math.isfinite(args.dt_s) and 0.0 < args.dt_s <= 10.0):
        raise BadInput(f"--dt: expected a step above 0 and at most 10 s, found {args.dt_s}")
    args.given = {name for name in SIMULATE_OPTIONS if getattr(args, name) is not None}
    for name, (default, text, ok) in SIMULATE_OPTIONS.items():
        option = "--" + name.replace("_", "-")
        value = getattr(args, name)
        used = args.simulate or (name in DESIGN_OPTIONS and args.dt_s is not None)
        if value is not None and not used:
            needs = "--simulate or --dt" if name in DESIGN_OPTIONS else "--simulate"
            raise BadInput(f"{option}: expected only with {needs} (it sets the "
                           f"{'design' if name in DESIGN_OPTIONS else 'simulation'}), found "
                           f"{option} {value} without it")
        if value is None:
            setattr(args, name, default)
        elif not ok(value):  # also false for nan
            raise BadInput(f"{option}: expected {text}, found {value}")


def cmd_margins(args) -> int:
    from controllers.cooperative import margins

    _simulate_options(args)
    graph, coop = _margins_graph(args)
    m = margins(graph)
    sampled = None if args.dt_s is None else _sampled_margins(args, graph, coop)
    if args.simulate:
        _simulate_margins(args, graph, m, coop)
    if args.json:
        out = m.to_json()
        if sampled is not None:
            out["sampled"] = {**sampled.to_json(), "dt_s": args.dt_s}
        print(json.dumps(out, sort_keys=True))
        return EXIT_OK
    eig = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" if abs(z.imag) > 1e-12 else f"{z.real:.4g}"
                    for z in m.eigenvalues)
    print(f"lambda_R {m.lambda_r:.6g}  spanning tree {'yes' if m.spanning_tree else 'no'}")
    print("phase margin " + (f"+-{m.phase_margin_deg:.2f} deg" if m.phase_margin_deg is not None
                             else "none guaranteed"))
    print("gain margin " + (f"[{m.gain_margin_low:.4g}, inf)" if m.gain_margin_low is not None
                            else "none guaranteed"))
    print(f"eigenvalues of L + G: {eig}")
    if sampled is not None:
        if sampled.phase_margin_deg is None:
            print(f"sampled every {args.dt_s:g} s: unstable (spectral radius "
                  f"{sampled.radius:.4g})")
        else:
            high = sampled.gain_margin_high
            print(f"sampled every {args.dt_s:g} s (neighbours one tick late): spectral radius "
                  f"{sampled.radius:.4g}, phase margin +-{sampled.phase_margin_deg:.2f} deg, "
                  f"gain margin ({sampled.gain_margin_low:.4g}, "
                  f"{'inf' if math.isinf(high) else format(high, '.4g')})")
    return EXIT_OK


def _sampled_margins(args, graph, coop):
    """The exact margins of the sampled loop (docs/models.md 8.4): a scenario's gains for
    its plant and design, or the discrete design for Q = q I, R = r I (--design)."""
    import numpy as np

    from controllers.cooperative import CooperativeError
    from controllers.formation import loop_margins, sampled_plant
    from controllers.sampled import sampled_game_gains, sampled_lqr_gain, sampled_margins

    if coop is not None and not set(DESIGN_OPTIONS) & args.given:
        return loop_margins(coop, graph, args.dt_s)
    qm, rm = args.q * np.eye(4), args.r * np.eye(2)
    if coop is not None:  # the scenario's weights, unless given
        from controllers.formation import weights

        _, _, q_scn, r_scn = weights(coop)
        qm = qm if "q" in args.given else q_scn
        rm = rm if "r" in args.given else r_scn
    design = args.design or (coop.design if coop is not None else "lqr")
    ad, bd = sampled_plant(args.dt_s)
    try:
        k = sampled_game_gains(graph, ad, bd, qm, rm, args.dt_s) \
            if design == "graphical_game" else sampled_lqr_gain(ad, bd, qm, rm, args.dt_s)
    except CooperativeError as exc:
        raise BadInput(f"--design {design}: {exc}") from None
    return sampled_margins(graph, ad, bd, k)


def _simulate_margins(args, graph, m, coop=None) -> None:
    """Simulate the double-integrator network (Q = q I, R = r I, or a scenario's weights;
    local LQR or the graphical game's gains) under the given gain and delay; write
    margins.json and sync_errors.png."""
    import numpy as np

    from controllers.cooperative import (
        CooperativeError,
        double_integrator,
        graphical_game,
        lqr_gain,
        simulate,
    )

    a, b = double_integrator(2)
    q, r = args.q * np.eye(4), args.r * np.eye(2)
    design = args.design or "lqr"
    if coop is not None:  # the scenario's weights, and its design unless --design says
        from controllers.formation import weights

        _, _, q, r = weights(coop)
        design = args.design or coop.design
    try:
        k = (graphical_game(graph, a, b, q, r).gains if design == "graphical_game"
             else lqr_gain(a, b, q, r)[0])
    except CooperativeError as exc:
        raise BadInput(f"--design {design}: {exc}") from None
    out = output_folder(args.out if args.out is not None else "runs/margins",
                        overwrite=args.out is None or args.overwrite)
    rng = np.random.default_rng(args.seed)
    x0 = rng.normal(0.0, 10.0, (len(graph.labels), 4))
    run = simulate(graph, a, b, k, x0, np.array([0.0, 0.0, 2.0, -1.0]), t_end_s=args.t_end_s,
                   gain=args.gain, delay_s=args.delay_s)
    report = {**m.to_json(), "simulation": {
        "design": design, "gain": args.gain, "delay_s": args.delay_s,
        "t_end_s": args.t_end_s, "seed": args.seed,
        "q": np.diag(q).tolist(), "r": np.diag(r).tolist(), "converged": run.converged(),
        "final_errors": {str(a_): float(e) for a_, e in zip(graph.labels, run.errors[-1],
                                                             strict=True)}}}
    write_json_atomic(out / "margins.json", report)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, label in enumerate(graph.labels):
        ax.semilogy(run.t_s, np.maximum(run.errors[:, i], 1e-12), label=f"agent {label}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|x_i - x_0| (m, m/s)")
    ax.set_title(f"synchronisation error ({design}): gain {args.gain:g}, delay "
                 f"{args.delay_s:g} s, "
                 f"lambda_R {m.lambda_r:.3g}")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "sync_errors.png", dpi=100)
    plt.close(fig)
    print(f"simulated {args.t_end_s:g} s: {'converged' if run.converged() else 'did not converge'}"
          f"; wrote {out / 'margins.json'} and {out / 'sync_errors.png'}")
