"""``swarmlink test``: run every scenario that has expectations, report, write JUnit XML.

Each scenario runs multi-process (real processes over Zenoh) by default, or
in-process with ``--inprocess``; ``--jobs`` runs several at once (each
multi-process run is a swarm of processes: mind the cores).
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from comms.scenario import Scenario, ScenarioError, builtin_names, load_scenario
from comms.scenario.files import exists


@dataclass
class CaseResult:
    name: str
    source: str
    passed: bool
    seconds: float
    outcomes: list[dict] = field(default_factory=list)
    error: str = ""


def collect(targets: list[str]) -> list[Scenario]:
    """Scenarios with expectations from files, folders of files and built-in names."""
    paths: list[str] = []
    for t in targets:
        p = Path(t)
        if exists(p) and p.is_dir():
            paths += [str(f) for f in sorted(p.glob("*.toml"))]
        elif t == "builtins":
            paths += builtin_names()
        else:
            paths.append(t)
    scenarios, errors = [], []
    for path in paths:
        try:
            scn = load_scenario(path)
        except ScenarioError as exc:
            errors.extend(exc.errors)
            continue
        if scn.expect:
            scenarios.append(scn)
    if errors:
        raise ScenarioError(errors)
    return scenarios


def run_case(scn: Scenario, out_root: Path, inprocess: bool) -> CaseResult:
    t0 = time.monotonic()
    out = out_root / scn.run.name
    try:
        from ground.start import open_run

        options = {} if inprocess else {"show_progress": False}
        with open_run(scn, out, "inprocess" if inprocess else "multiprocess", **options) as run:
            res = run.run_all()
        metrics, passed = res.metrics, res.passed
    except Exception as exc:  # a crashed run is a failed case, reported, not ignored
        return CaseResult(scn.run.name, scn.source, False, time.monotonic() - t0,
                          error=f"{type(exc).__name__}: {exc}")
    return CaseResult(scn.run.name, scn.source, passed, time.monotonic() - t0,
                      metrics.get("expectations", []))


def run_all(scenarios: list[Scenario], out_root: Path, *, inprocess: bool = False,
            jobs: int = 1) -> list[CaseResult]:
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        return list(pool.map(lambda s: run_case(s, out_root, inprocess), scenarios))


def table(results: list[CaseResult]) -> str:
    lines = []
    for r in results:
        lines.append(f"{'PASS' if r.passed else 'FAIL'}  {r.name:<20} {r.seconds:6.1f} s  "
                     f"{sum(o['passed'] for o in r.outcomes)}/{len(r.outcomes)} expectations")
        if r.error:
            lines.append(f"      error: {r.error}")
        for o in r.outcomes:
            if not o["passed"]:
                lines.append(f"      failed: {o['expect']}: found {o['found']!r}")
    passed = sum(r.passed for r in results)
    lines.append(f"{passed} passed, {len(results) - passed} failed")
    return "\n".join(lines)


def junit(results: list[CaseResult], path: Path) -> None:
    suite = ET.Element("testsuite", name="swarmlink", tests=str(len(results)),
                       failures=str(sum(not r.passed and not r.error for r in results)),
                       errors=str(sum(bool(r.error) for r in results)),
                       time=f"{sum(r.seconds for r in results):.3f}")
    for r in results:
        case = ET.SubElement(suite, "testcase", classname="scenario", name=r.name,
                             file=r.source, time=f"{r.seconds:.3f}")
        if r.error:
            ET.SubElement(case, "error", message=r.error).text = r.error
        failed = [o for o in r.outcomes if not o["passed"]]
        if failed:
            text = "\n".join(f"{o['expect']}: found {o['found']!r}" for o in failed)
            ET.SubElement(case, "failure", message=f"{len(failed)} expectation(s) failed").text \
                = text
        out = ET.SubElement(case, "system-out")
        out.text = "\n".join(f"{'ok  ' if o['passed'] else 'FAIL'} {o['expect']}: found "
                             f"{o['found']!r}" for o in r.outcomes)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(suite).write(path, encoding="utf-8", xml_declaration=True)
