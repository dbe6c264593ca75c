"""The architecture docs/architecture.md draws, checked on the source: no import runs back up the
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
            # a vehicle's true antenna environment: only the channel reads it; the apps get
            # the mission plan without it (`controllers.apps.onboard_plan`, the one reader)
            if isinstance(node, ast.Attribute) and node.attr == "environment" \
                    and path.relative_to(ROOT).as_posix() != "controllers/apps.py":
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: .environment")
    assert bad == []


def test_the_apps_get_the_plan_without_the_environment_truth():
    from comms.scenario import load_scenario
    from controllers.apps import onboard_plan

    scn = load_scenario("acda_pair")
    assert any(v.environment.shift_deg != 0.0 for v in scn.vehicles)  # acda_pair has one
    plan = onboard_plan(scn)
    assert all(v.environment == type(v.environment)() for v in plan.vehicles)
    assert [v.start for v in plan.vehicles] == [v.start for v in scn.vehicles]


def test_the_rules_see_a_violation():
    tree = ast.parse("from comms.truth import decode_truth\nx = keys.truth(1)\n")
    assert "comms.truth" in imported(tree)
    assert any(isinstance(n, ast.Attribute) and n.attr == "truth" for n in ast.walk(tree))


def module_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Every module of ours (dotted name) and the modules of ours it imports, at any depth
    of its code (a function-level import is an edge too: it is how a circle hides)."""
    paths = {}
    for package in ALLOWED:
        for path in sorted((root / package).rglob("*.py")):
            if "dialect" in path.parts:
                continue
            parts = path.relative_to(root).with_suffix("").parts
            paths[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {}
    for name, path in paths.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                edges |= {a.name for a in node.names if a.name in paths}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                subs = {f"{node.module}.{a.name}" for a in node.names} & set(paths)
                edges |= subs or ({node.module} & set(paths))
        graph[name] = edges - {name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_between_modules():
    found = cycles(module_graph())
    assert found == [], "import circles:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_the_circle_check_finds_a_circle_through_a_function_level_import(tmp_path):
    (tmp_path / "ground").mkdir()
    (tmp_path / "ground" / "__init__.py").write_text("")
    (tmp_path / "ground" / "a.py").write_text("from ground.b import x\n")
    (tmp_path / "ground" / "b.py").write_text("def x():\n    from ground import c\n")
    (tmp_path / "ground" / "c.py").write_text("import ground.a\n")
    for package in set(ALLOWED) - {"ground"}:
        (tmp_path / package).mkdir()
    assert cycles(module_graph(tmp_path)) == [["ground.a", "ground.b", "ground.c"]]
