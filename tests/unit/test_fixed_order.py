"""The onboard numbers do not depend on the machine's BLAS kernel (the same-results issue).

Every code path whose results reach ``truth.csv``, ``plates.csv``,
``estimates.csv`` or the metrics by default (the compiled companion, the RSSI
learner, the formation law and its gains, the MPCM points, the channel, the
recorder's NEES) does its linear algebra in `comms.smallmat`'s fixed order. A
matrix product (``@``), ``np.dot`` and its kin, ``np.linalg``, ``scipy.linalg``
or ``scipy.optimize`` there hands the arithmetic to OpenBLAS, whose kernels round
differently on different CPUs; this test reads those functions' source (the AST)
and fails on any of them. (The digests test catches the consequence on a machine
whose kernel differs from the one the digests were made with; this catches the
cause on every machine.)
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# module -> the functions or classes checked (None: the whole module); the checks beside them
# (riccati's _check_weights and _hurwitz) only decide whether to go on
CHECKED = {
    "comms/smallmat.py": None,
    "comms/channel.py": None,
    "estimators/own_filter_compiled.py": None,
    "estimators/neighbour_compiled.py": None,
    "estimators/least_squares.py": None,
    "estimators/neighbour_particles.py": None,  # the rssi mode's neighbour filter
    "estimators/rssi_information.py": None,
    "controllers/pointing_compiled.py": None,
    "controllers/rssi_learning.py": None,
    "controllers/formation.py": ("FollowerControl", "gains", "loop_margins", "sampled_plant"),
    # (not riccati's checks: _check_weights, _hurwitz, _schur)
    "controllers/riccati.py": ("lqr_gain", "care", "r_inv_bt_p", "dlqr_gain", "dare",
                               "_design_inputs"),
    "controllers/cooperative.py": ("margins",),
    "controllers/sampled.py": None,
    "comms/eigen.py": None,
    # (not the games' checks: _check_weights, _hurwitz, _stabilising)
    "controllers/games.py": ("Game", "_solve", "_kron", "lyapunov", "policy_gains",
                             "closed_loop", "stage_weights", "initial_gains", "nash_riccati"),
    "controllers/game_expectation.py": None,
    "controllers/game_basis.py": None,
    "controllers/game_learning.py": None,
    "controllers/pursuit.py": None,
    "vehicles/dynamics.py": None,
    "ground/record/game_monitor.py": None,
    "estimators/mpcm.py": ("Input", "Uniform", "Normal", "collocate"),
    "ground/record/tracks.py": ("nees_of",),
}
BLAS_CALLS = {"dot", "vdot", "inner", "outer", "matmul", "tensordot", "kron", "linalg",
              "optimize"}


def offences(tree: ast.AST) -> list[str]:
    # np.linalg.LinAlgError is an exception class, not arithmetic
    errors = {id(n.value) for n in ast.walk(tree)
              if isinstance(n, ast.Attribute) and n.attr == "LinAlgError"}
    found = []
    for node in ast.walk(tree):
        if id(node) in errors:
            continue
        if isinstance(node, ast.BinOp | ast.AugAssign) and isinstance(node.op, ast.MatMult):
            found.append(f"line {node.lineno}: a matrix product (@)")
        elif isinstance(node, ast.Attribute) and node.attr in BLAS_CALLS and not (
                isinstance(node.value, ast.Name) and node.value.id == "smallmat"):
            found.append(f"line {node.lineno}: .{node.attr}")
        elif isinstance(node, ast.ImportFrom) and node.module and (
                node.module.startswith(("scipy.linalg", "scipy.optimize", "numpy.linalg"))
                or node.module == "scipy" and {a.name for a in node.names} & {"linalg",
                                                                               "optimize"}):
            found.append(f"line {node.lineno}: from {node.module} import ...")
    return found


def checked_nodes(path: str, names):
    tree = ast.parse((ROOT / path).read_text())
    if names is None:
        return [tree]
    nodes = [n for n in tree.body
             if isinstance(n, ast.FunctionDef | ast.ClassDef) and n.name in names]
    assert sorted(n.name for n in nodes) == sorted(names), f"{path}: expected {names}"
    return nodes


@pytest.mark.parametrize("path", sorted(CHECKED))
def test_onboard_arithmetic_never_reaches_blas(path):
    found = [o for node in checked_nodes(path, CHECKED[path]) for o in offences(node)]
    assert found == [], f"{path}: BLAS-dependent arithmetic on the default path:\n" + "\n".join(
        found)


def test_the_check_finds_what_it_looks_for():
    """Each kind of offence is caught (and smallmat's own loops are not one)."""
    src = ("import numpy as np\nfrom scipy.optimize import least_squares\n"
           "def f(a, b):\n    c = a @ b\n    c @= b\n    return np.linalg.inv(np.dot(a, b))\n")
    found = offences(ast.parse(src))
    assert sorted(int(o.split(":")[0].split()[1]) for o in found) == [2, 4, 5, 6, 6], found
    assert offences(ast.parse("import numpy as np\ndef g(a, b):\n    if a is None:\n"
                              "        raise np.linalg.LinAlgError('x')\n"
                              "    return a * b + a[0, 1]\n")) == []
