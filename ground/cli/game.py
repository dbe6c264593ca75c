"""``swarmlink game``: solve and learn a differential game (docs/models.md section 9) from a
small TOML file or a built-in name, and print the learned values beside the reference."""

from __future__ import annotations

import json
import math

import numpy as np

from ground.cli.inputs import EXIT_FAILED, EXIT_OK, BadInput


def cmd_game(args) -> int:
    from controllers import game_expectation, game_learning, games
    from controllers.game_learning import Basis
    from controllers.game_spec import load_game

    spec = load_game(args.game)
    g, opt = spec.game, spec.learn
    for name in ("points", "monte_carlo", "off_policy", "seed"):
        if getattr(args, name) is not None:
            opt = _replace(opt, name, getattr(args, name))
    try:
        basis = Basis.polynomial(g.n, opt.basis_degree)
        learned = game_learning.learn(
            g, opt.horizon_s, points=opt.points, monte_carlo=opt.monte_carlo or None,
            basis=basis, states=opt.states or None, steps=opt.steps,
            tolerance=opt.tolerance, max_iterations=opt.max_iterations, seed=opt.seed,
            off_policy=opt.off_policy, state_scale=opt.state_scale)
        if g.parameters:
            ref = game_expectation.expected_solution(g, opt.horizon_s, points=opt.reference_points)
            ref_values, ref_gains, ref_kind, ref_error = ref.values, ref.gains, "expected", \
                ref.reference_error
        else:
            ref_values = games.reference(g)
            ref_gains, ref_kind, ref_error = games.policy_gains(g, ref_values), "riccati", 0.0
    except games.GameError as exc:
        raise BadInput(f"{args.game}: {exc}") from None
    mean_a = g.a_at(g.mean_parameters()[None, :])[0] if g.parameters else g.a
    gamma_star = games.smallest_gamma(g, mean_a) if g.kind == "zero_sum" else None
    errors = [_rel(p, r) for p, r in zip(learned.values, ref_values, strict=True)]
    out = {
        "game": {"name": spec.name, "kind": g.kind, "states": g.n, "inputs": list(g.names),
                 "gamma": g.gamma, "gamma_star_at_mean": gamma_star,
                 "parameters": [{"name": n, "pdf": p.to_toml()}
                                for n, p in zip(spec.parameter_names, spec.pdfs, strict=True)]},
        "learned": {"values": [p.tolist() for p in learned.values],
                    "weights": [w.tolist() for w in learned.weights],
                    "basis": [list(t) for t in basis.terms],
                    "gains": [k.tolist() for k in game_learning.learned_gains(g, learned)],
                    "iterations": learned.iterations, "converged": learned.converged,
                    "history": [None if math.isinf(h) else h for h in learned.history],
                    "mean_square_radius": learned.mean_square_radius,
                    "cost": learned.cost.to_json(), "horizon_s": opt.horizon_s},
        "reference": {"kind": ref_kind, "values": [p.tolist() for p in ref_values],
                      "gains": [k.tolist() for k in ref_gains], "own_error": ref_error},
        "relative_error": errors,
    }
    if args.json:
        print(json.dumps(out, sort_keys=True))
    else:
        _print(spec, learned, ref_values, ref_kind, ref_error, errors, gamma_star, basis, opt,
               game_learning.learned_gains(g, learned), ref_gains)
    return EXIT_OK if learned.converged else EXIT_FAILED  # not converged: the run failed


#: the command line's bounds on the options it may override (the file's are LearnOptions')
_LIMITS = {"points": (1, 20), "monte_carlo": (0, 100_000), "seed": (0, 2**32 - 1)}


def _replace(opt, name, value):
    import dataclasses

    if name in _LIMITS and not _LIMITS[name][0] <= value <= _LIMITS[name][1]:
        lo, hi = _LIMITS[name]
        raise BadInput(f"--{name.replace('_', '-')}: expected a whole number in {lo}-{hi}, "
                       f"found {value}")
    return dataclasses.replace(opt, **{name: value})


def _rel(a, b) -> float:
    return float(np.abs(a - b).max() / max(1e-300, float(np.abs(b).max())))


def _print(spec, learned, ref_values, ref_kind, ref_error, errors, gamma_star, basis, opt,
           gains, ref_gains) -> None:
    g = spec.game
    params = ", ".join(f"{n} ~ {p.kind}{list(p.values)}"
                       for n, p in zip(spec.parameter_names, spec.pdfs, strict=True))
    states = f"{g.n} state{'s' if g.n != 1 else ''}"
    print(f"game {spec.name}: {g.kind}, {states}, inputs {', '.join(g.names)}"
          + (f"; random {params}" if params else ""))
    if g.kind == "zero_sum":
        print(f"gamma {g.gamma:g} (smallest feasible at the mean parameter: {gamma_star:.6g})")
    c = learned.cost
    how = {"mpcm": f"MPCM {c.points_per_interval} points per interval",
           "monte_carlo": f"Monte Carlo {c.points_per_interval} draws per state",
           "fixed": "fixed parameters", "off_policy": "off-policy, recorded once"}[c.method]
    print(f"learned by integral RL: T {opt.horizon_s:g} s, {how}, basis degree "
          f"{opt.basis_degree}, {c.states} states")
    state = "converged" if learned.converged else "NOT converged"
    print(f"  iterations {learned.iterations} ({state}), simulated intervals {c.intervals}, "
          f"Runge-Kutta steps {c.steps}, mean-square radius "
          f"{learned.mean_square_radius:.4g}")
    what = "the expected-value solution for T" if ref_kind == "expected" else \
        "the Riccati solution"
    print(f"reference: {what}" + (f" (its quadrature's own error {ref_error:.2g})"
                                  if ref_kind == "expected" else ""))
    n = g.n
    for i, (p, ref) in enumerate(zip(learned.values, ref_values, strict=True)):
        print(f"value {i + 1}: {'P[i,j]':<8} {'learned':>14} {'reference':>14}   "
              f"relative error {errors[i]:.2g}")
        for a in range(n):
            for b in range(a, n):
                print(f"         P[{a},{b}]   {p[a, b]:>14.8g} {ref[a, b]:>14.8g}")
    higher = [(t, w) for t, w in zip(basis.terms, learned.weights[0], strict=True)
              if len(t) > 2]
    if higher:
        print(f"higher-degree weights (reference 0): max |w| "
              f"{max(abs(w) for _, w in higher):.2g}")
    for name, k, kr in zip(g.names, gains, ref_gains, strict=True):
        print(f"gain {name}: learned {np.array2string(k, precision=6)}  reference "
              f"{np.array2string(kr, precision=6)}")
