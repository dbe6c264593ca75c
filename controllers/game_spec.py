"""A game from a small TOML document (``swarmlink game``, docs/interfaces.md): the dynamics,
the weights, the random parameters' pdfs and the learner's options, checked with the
scenario schema's reader (every problem listed, ``path: expected ..., found ...``).

    kind = "zero_sum"            # or "nash"
    a = [[0.0]]                  # A_0
    b = [[1.0]]                  # zero_sum: B (u), C (d), Q, R, gamma
    c = [[1.0]]
    q = [[1.0]]
    r = [[1.0]]
    gamma = 2.0

    [[parameter]]                # A(a) = A_0 + sum_p a_p A_p, a_p independent
    name = "drag"
    a = [[-1.0]]                 # A_p
    pdf = { uniform = [0.5, 1.5] }   # or { normal = [mean, std] }, { exponential = rate }

    [[player]]                   # nash, one per player: B_i, Q_i, R_ij (one per player)
    b = [[1.0]]
    q = [[1.0]]
    r = [[[1.0]], [[0.5]]]

    [learn]                      # controllers.game_learning.learn's options
    horizon_s = 0.5              # T
    points = 3                   # MPCM points per parameter
    monte_carlo = 0              # > 0: that many draws per state instead of MPCM points
    basis_degree = 2             # even: monomials of degree 2..D
    off_policy = false
    states = 0                   # 0: 4 x the unknowns
    steps = 20                   # Runge-Kutta steps per interval
    seed = 0
    reference_points = 40        # Gauss points per parameter of the expected-value reference

Built-in games sit beside this module (``game_specs/*.toml``), named by their stem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comms.scenario import Pdf, ScenarioError, read_raw
from comms.scenario.dynamics import pdf as read_pdf
from comms.scenario.schema import Issues, Reader, bounded, describe, join, tables
from controllers import games
from controllers.games import GameError
from estimators import mpcm

KINDS = ("zero_sum", "nash")


@dataclass(frozen=True)
class LearnOptions:
    horizon_s: float = bounded(0.5, 0.0, 1000.0, exclusive_minimum=True)
    points: int = bounded(3, 1, 20)
    monte_carlo: int = bounded(0, 0, 100_000)
    basis_degree: int = bounded(2, 2, 6)
    off_policy: bool = False
    states: int = bounded(0, 0, 100_000)
    steps: int = bounded(20, 1, 10_000)
    seed: int = bounded(0, 0, 2**32 - 1)
    max_iterations: int = bounded(40, 1, 1000)
    tolerance: float = bounded(1e-10, 0.0, 1.0, exclusive_minimum=True)
    state_scale: float = bounded(1.0, 0.0, 1e6, exclusive_minimum=True)
    reference_points: int = bounded(40, 2, 100)


@dataclass(frozen=True)
class Parameter:
    name: str = ""
    a: Any = None
    pdf: Pdf | None = None


@dataclass(frozen=True)
class Spec:
    name: str
    game: games.Game
    learn: LearnOptions
    parameter_names: tuple[str, ...]
    pdfs: tuple[Pdf, ...]


def builtin_dir() -> Path:
    return Path(__file__).resolve().parent / "game_specs"


def builtin_names() -> list[str]:
    return sorted(p.stem for p in builtin_dir().glob("*.toml"))


def mpcm_input(pdf: Pdf) -> mpcm.Input:
    """The `estimators.mpcm` input of a scenario's pdf (one home for the conversion)."""
    if pdf.kind == "uniform":
        return mpcm.Uniform(*pdf.values)
    if pdf.kind == "normal":
        return mpcm.Normal(*pdf.values)
    return mpcm.Exponential(pdf.values[0])


def _matrix(r: Reader, key: str) -> list[list[float]] | None:
    raw = r.raw(key)
    if raw is None:
        r.issues.add(join(r.path, key), "a value (required)", "nothing")
        return None
    return _as_matrix(r.issues, join(r.path, key), raw)


def _as_matrix(issues: Issues, where: str, raw: Any) -> list[list[float]] | None:
    ok = (isinstance(raw, list) and raw and all(isinstance(row, list) and row for row in raw)
          and len({len(row) for row in raw}) == 1
          and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                  for row in raw for v in row))
    if not ok:
        issues.add(where, "a matrix: an array of equally long arrays of finite numbers",
                   describe(raw))
        return None
    return [[float(v) for v in row] for row in raw]


def _parameter(r: Reader) -> Parameter:
    return Parameter(r.string("name", ""), _matrix(r, "a"), read_pdf(r, "pdf"))


def _player(r: Reader) -> tuple:
    b, q = _matrix(r, "b"), _matrix(r, "q")
    rows = r.array("r", [])
    weights = [_as_matrix(r.issues, join(join(r.path, "r"), j), item)
               for j, item in enumerate(rows)]
    r.check(bool(rows), "r", "one weight matrix R_ij per player", "none")
    return b, q, weights


def parse_game(raw: dict[str, Any], source: str, name: str = "game") -> Spec:
    """A `Spec` of the decoded TOML, or a ScenarioError listing every problem."""
    issues = Issues()
    top = Reader(raw, "", issues)
    kind = top.string("kind", "zero_sum", choices=KINDS)
    a = _matrix(top, "a")
    params = tables(top, "parameter", _parameter, record=Parameter)
    learn_r = top.table_of("learn", record=LearnOptions)
    options = LearnOptions(**{
        f: (learn_r.boolean(f) if f == "off_policy" else
            learn_r.integer(f) if f in ("points", "monte_carlo", "basis_degree", "states",
                                        "steps", "seed", "max_iterations", "reference_points")
            else learn_r.number(f))
        for f in LearnOptions.__dataclass_fields__})
    learn_r.check(options.basis_degree % 2 == 0, "basis_degree", "an even degree (2, 4, 6)",
                  str(options.basis_degree))
    if kind == "zero_sum":
        mats = {k: _matrix(top, k) for k in ("b", "c", "q", "r")}
        gamma = top.number("gamma", None, minimum=0.0, exclusive_minimum=True)
        if gamma is None:
            issues.add("gamma", "a value (required for kind = \"zero_sum\")", "nothing")
        players = []
    else:
        players = tables(top, "player", _player)
        top.check(bool(players), "player", "at least one [[player]] (kind = \"nash\")", "none")
    learn_r.finish()
    top.finish()
    game = None
    if not issues:
        try:
            terms = [p.a for p in params]
            inputs = [mpcm_input(p.pdf) for p in params]
            if kind == "zero_sum":
                game = games.zero_sum(a, mats["b"], mats["c"], mats["q"], mats["r"], gamma,
                                      a_terms=terms, parameters=inputs)
            else:
                game = games.nash(a, [p[0] for p in players], [p[1] for p in players],
                                  [p[2] for p in players], a_terms=terms, parameters=inputs)
        except (GameError, mpcm.MpcmError) as exc:
            issues.add("game", "a well-posed game", str(exc))
    if issues:
        raise ScenarioError([i.format(source) for i in issues.items])
    return Spec(name, game, options, tuple(p.name or f"a{i + 1}" for i, p in enumerate(params)),
                tuple(p.pdf for p in params))


def load_game(name_or_path: str) -> Spec:
    """A built-in game's name or a TOML file's path, read and checked."""
    path = Path(name_or_path)
    if not (path.suffix == ".toml" or "/" in name_or_path or path.exists()):
        candidate = builtin_dir() / f"{name_or_path}.toml"
        if not candidate.exists():
            raise ScenarioError([f"{name_or_path}: expected a TOML file or a built-in game "
                                 f"({', '.join(builtin_names())}), found neither"])
        path = candidate
    return parse_game(read_raw(path), str(path), path.stem)
