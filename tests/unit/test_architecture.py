"""The architecture DESIGN.md draws, checked on the source: no import runs back up the
package order, and onboard code (estimators, controllers) never reaches simulation truth."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: what each package may import (besides itself and the standard library / third parties)
ALLOWED = {"comms": set(), "vehicles": {"comms"}, "estimators": {"comms", "vehicles"},
           "controllers": {"comms", "vehicles", "estimators"},
           "ground": {"comms", "vehicles", "estimators", "controllers"}}
ONBOARD = ("estimators", "controllers")


def modules(package: str):
    for path in sorted((ROOT / package).rglob("*.py")):
        if "dialect" not in path.parts:
            yield path, ast.parse(path.read_text(), str(path))


def imported(tree: ast.AST) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_no_import_runs_back_up(package):
    ours = set(ALLOWED)
    bad = [f"{path.relative_to(ROOT)}: {name}" for path, tree in modules(package)
           for name in imported(tree)
           if name.split(".")[0] in ours - {package} - ALLOWED[package]]
    assert bad == []


@pytest.mark.parametrize("package", ONBOARD)
def test_onboard_code_never_reaches_truth(package):
    bad = []
    for path, tree in modules(package):
        for name in imported(tree):
            if name == "comms.truth" or name.startswith("ground"):
                bad.append(f"{path.relative_to(ROOT)}: imports {name}")
        for node in ast.walk(tree):
            # keys.truth(...) / keys.uav_all("truth"): subscribing to the truth key
            if isinstance(node, ast.Attribute) and node.attr == "truth":
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: .truth")
            if isinstance(node, ast.Constant) and node.value == "truth":
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: the 'truth' key leaf")
    assert bad == []


def test_the_rules_see_a_violation():
    tree = ast.parse("from comms.truth import decode_truth\nx = keys.truth(1)\n")
    assert "comms.truth" in imported(tree)
    assert any(isinstance(n, ast.Attribute) and n.attr == "truth" for n in ast.walk(tree))
