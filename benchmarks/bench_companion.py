"""One companion's CPU per tick, batched against the per-neighbour reference, on the same
recorded inputs in the same run (issue 17).

For each case it records a companion's inputs in process (`ground.run.replay`), then
replays them through a fresh `controllers.node.CompanionNode` of each
implementation, ``--rounds`` times alternating (so drift of this machine's speed
hits both alike), and prints per implementation the median and mean thread CPU
per tick and the CPU per tick of each stage, then the ratio of the medians.

Cases: ``ring`` (UAV 1 of a 4-UAV ring: two neighbours, two antennas, ``mpcm_pi``
+ ``fusion``) and ``acda_network5`` (UAV 1: three neighbours, three antennas).

``--api-cost``: the cost of the onboard app API (issue 30) instead: the batched companion
of this tree against the one of the commit before the API (the stage pipeline; checked
out into a git worktree), on the same recorded inputs. Each side replays in a process of
its own (the baseline's modules are its own), with the garbage collector's view frozen
after start-up as the fork server leaves a node; the two run at once, one per CPU, a
pass at a time, and swap CPUs each round; a tick's cost is its least over the passes.
``--same``: this tree on both sides (A/A), the floor of what that can resolve here.
``--baseline REV``: against that revision instead of the one before the API.
``--instructions``: instead of timing, the instructions each side executes per tick
(valgrind's cachegrind, PYTHONHASHSEED fixed): deterministic, so a difference of a
fraction of a percent is resolved where this machine's timing is not.

    python benchmarks/bench_companion.py [--rounds 3] [--duration-s 60]
        [--api-cost [--passes 10] [--same] [--instructions] [--case ring] [--baseline REV]]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import tomli_w

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.keys import Keys, companion_node  # noqa: E402
from comms.scenario import load_scenario  # noqa: E402
from comms.scenario.generate import ring  # noqa: E402
from controllers.node import CompanionNode  # noqa: E402
from ground.run.inprocess import PREFIX  # noqa: E402
from ground.run.replay import record_inputs  # noqa: E402


def cases(duration_s: float):
    path = Path(tempfile.mkdtemp()) / "ring4.toml"
    path.write_text(tomli_w.dumps(ring(4, duration_s=duration_s)))
    yield "ring (2 neighbours)", load_scenario(str(path)), 1
    yield "acda_network5 (3 antennas)", load_scenario(
        "acda_network5", (f"run.duration_s={duration_s}",)), 1


def replay_cost(scn, sysid: int, steps, batched: bool) -> tuple[list[float], dict[str, float]]:
    node = CompanionNode(scn, sysid, Keys(PREFIX), batched=batched)
    per_tick = []
    for s in steps:
        t0 = time.thread_time()
        node.step(s.tick, s.phase, s.t_s, s.inputs)
        per_tick.append(time.thread_time() - t0)
    return per_tick, {k: v / len(steps) * 1e3 for k, v in node.stages.cpu_s.items()}


BEFORE_API = "Onboard apps: the companion as a pipeline of apps"  # its parent is the baseline
_REPLAY = """
import gc, os, pickle, sys, time
sys.path.insert(0, sys.argv[1])
from comms.keys import Keys
from controllers.node import CompanionNode
from ground.run.inprocess import PREFIX
from comms.scenario import load_scenario
scn_path, overrides, sysid, steps = pickle.load(open(sys.argv[2], "rb"))
scn = load_scenario(scn_path, overrides)
if sys.argv[3] == "count":  # under cachegrind: build the node, step it through the first K
    node = CompanionNode(scn, sysid, Keys(PREFIX), batched=True)
    for tick, phase, t_s, inputs in steps[:int(sys.argv[4])]:
        node.step(tick, phase, t_s, inputs)
    sys.exit(0)
os.sched_setaffinity(0, {int(sys.argv[3])})
for line in sys.stdin:  # one pass per line: the parent starts both sides' passes together
    node = CompanionNode(scn, sysid, Keys(PREFIX), batched=True)
    gc.collect()
    gc.freeze()  # as the fork server leaves every node: collections do not walk the imports
    cpu = []
    for tick, phase, t_s, inputs in steps:
        t0 = time.thread_time()
        node.step(tick, phase, t_s, inputs)
        cpu.append(time.thread_time() - t0)
    gc.unfreeze()
    print(" ".join(map(repr, cpu)), flush=True)
"""


def instructions(root: Path, blob: Path, k: int) -> int:
    """Instructions (cachegrind's Ir) of building a node and stepping it through K ticks.

    First the same natively: a tree's compiled kernels are cached on first use (a fresh
    worktree has none; some are first used many ticks in), and a compile inside one
    counted run and not the other would be counted as its steps."""
    import subprocess

    # numba keys its cache by the CPU it compiles for, and valgrind's CPU is not this one:
    # a generic CPU for every run, so that the counted runs load what the native one made
    env = {"PATH": "/usr/bin:/bin", "PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1",
           "NUMBA_CPU_NAME": "generic"}
    subprocess.run([sys.executable, "-c", _REPLAY, str(root), str(blob), "count", str(k)],
                   cwd=root, check=True, capture_output=True, env=env)  # some only compile late
    with tempfile.NamedTemporaryFile() as out:
        subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=no",
                        f"--cachegrind-out-file={out.name}", sys.executable, "-c", _REPLAY,
                        str(root), str(blob), "count", str(k)],
                       cwd=root, check=True, capture_output=True, env=env)
        summary = next(line for line in Path(out.name).read_text().splitlines()
                       if line.startswith("summary:"))
    return int(summary.split()[1])


def api_cost(rounds: int, passes: int, duration_s: float, same: bool, count: bool,
             only: str = "", baseline: str = "") -> None:
    """This tree's companion against the pre-API one (or ``baseline``, a revision), same
    inputs, at the same time.

    The two replays run at once, each pinned to one of this machine's two CPUs, a pass at
    a time, and swap CPUs every round: the drift of the machine's speed (up to 2x within
    an hour) hits both sides of a pass alike, and a CPU that is slower than the other
    hits both sides alike over the rounds. ``same``: this tree on both sides (A/A), the
    floor of what the method can resolve.
    """
    import pickle
    import subprocess

    if baseline:
        rev, before = baseline, f"baseline {baseline}"
    else:
        found = subprocess.run(["git", "log", "--format=%H", "-1", f"--grep={BEFORE_API}"],
                               cwd=ROOT, capture_output=True, text=True, check=True)
        rev, before = f"{found.stdout.strip()}^", "before the API"
    after = "this tree" if baseline else "apps"
    tmp = Path(tempfile.mkdtemp())
    base = tmp / "baseline"
    subprocess.run(["git", "worktree", "add", "--detach", str(base), rev], cwd=ROOT,
                   check=True, capture_output=True)
    sides = ((before, ROOT if same else base), (after, ROOT))
    try:
        for label, scn, sysid in cases(duration_s):
            if only and only not in label:
                continue
            steps = record_inputs(scn, [companion_node(sysid)])[companion_node(sysid)]
            blob = tmp / "steps.pkl"  # the scenario as its source: both versions read that
            blob.write_bytes(pickle.dumps((scn.source, (f"run.duration_s={duration_s}",),
                                           sysid, [
                (s.tick, s.phase, s.t_s, s.inputs) for s in steps])))
            passes_of: dict[str, list[list[float]]] = defaultdict(list)  # side -> per pass
            for r in range(0 if count else rounds):
                procs = {impl: subprocess.Popen(
                    [sys.executable, "-c", _REPLAY, str(root), str(blob), str((k + r) % 2)],
                    cwd=root, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
                    for k, (impl, root) in enumerate(sides)}
                try:
                    for _ in range(passes):
                        for p in procs.values():
                            p.stdin.write("go\n")
                            p.stdin.flush()
                        for impl, p in procs.items():
                            passes_of[impl].append([float(x) for x in p.stdout.readline().split()])
                finally:
                    for p in procs.values():
                        p.stdin.close()
                        if p.wait() != 0:
                            raise SystemExit(f"a replay failed with exit {p.returncode}")
            if count:  # the ticks past the first five: the difference of two counted runs
                ir = {impl: (instructions(root, blob, len(steps))
                             - instructions(root, blob, 5)) / (len(steps) - 5)
                      for impl, root in sides}
                print(f"{label}: instructions per tick (cachegrind): " + ", ".join(
                    f"{impl} {v / 1e6:.3f} M" for impl, v in ir.items())
                    + f"; {after} / {before} {ir[after] / ir[before]:.4f}",
                    flush=True)
                continue
            # Noise here only ever adds time (another job, a stolen CPU), so a tick's least
            # cost over the passes is its cost; the first ticks are start-up.
            floor = {impl: statistics.fmean(min(c) for c in list(zip(*v, strict=True))[5:])
                     for impl, v in passes_of.items()}
            pass_ratio = [statistics.fmean(a[5:]) / statistics.fmean(b[5:]) for a, b in
                          zip(passes_of[after], passes_of[before], strict=True)]
            for impl, v in floor.items():
                print(f"{label}, {impl}{' (this tree)' if same else ''}: {v * 1e3:.3f} ms per "
                      f"tick (each tick's least over {len(passes_of[impl])} passes)")
            q = statistics.quantiles(pass_ratio, n=10)
            print(f"{label}: {after} / {before} {floor[after] / floor[before]:.3f}"
                  f" (per paired pass: median {statistics.median(pass_ratio):.3f}, "
                  f"10-90 % {q[0]:.3f}-{q[-1]:.3f})", flush=True)
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT,
                       capture_output=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--api-cost", action="store_true")
    ap.add_argument("--passes", type=int, default=10, help="--api-cost: paired passes a round")
    ap.add_argument("--instructions", action="store_true",
                    help="--api-cost: count instructions per tick under valgrind instead "
                         "of timing (deterministic; 5-10 min a case)")
    ap.add_argument("--case", default="", help="only the cases whose name contains this")
    ap.add_argument("--baseline", default="",
                    help="--api-cost: the revision to compare against (default: the one "
                         "before the API)")
    ap.add_argument("--same", action="store_true",
                    help="--api-cost: this tree on both sides (A/A: the method's floor)")
    args = ap.parse_args()
    if args.instructions and shutil.which("valgrind") is None:
        raise SystemExit("--instructions: expected valgrind on PATH (Debian: apt-get install "
                         "valgrind), found none")
    if args.api_cost:
        api_cost(args.rounds, args.passes, args.duration_s, args.same, args.instructions,
                 args.case, args.baseline)
        return
    results = []
    for label, scn, sysid in cases(args.duration_s):
        steps = record_inputs(scn, [companion_node(sysid)])[companion_node(sysid)]
        ticks: dict[str, list[float]] = defaultdict(list)
        stages: dict[str, list[dict]] = defaultdict(list)
        for _ in range(args.rounds):
            for impl in ("reference", "batched"):
                t, st = replay_cost(scn, sysid, steps, impl == "batched")
                ticks[impl] += t
                stages[impl].append(st)
        row = {"case": label, "ticks": len(steps)}
        for impl in ("reference", "batched"):
            med, mean = statistics.median(ticks[impl]) * 1e3, statistics.mean(ticks[impl]) * 1e3
            st = {k: statistics.mean(s[k] for s in stages[impl]) for k in stages[impl][0]}
            row[impl] = {"median_ms": med, "mean_ms": mean, "stages_ms": st}
            print(f"{label}, {impl}: median {med:.3f} ms, mean {mean:.3f} ms per tick; "
                  + ", ".join(f"{k} {v:.3f}" for k, v in st.items() if v >= 0.005))
        ratio = row["reference"]["median_ms"] / row["batched"]["median_ms"]
        row["ratio"] = ratio
        print(f"{label}: reference / batched median {ratio:.2f}", flush=True)
        results.append(row)
    out = ROOT / "benchmarks" / "results" / "bench_companion.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
