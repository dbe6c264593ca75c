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
out into a git worktree), on the same recorded inputs, in the same run, rounds
alternating; each replays in a fresh process (the baseline's modules are its own), with
the garbage collector's view frozen after start-up as the fork server leaves a node.

    python benchmarks/bench_companion.py [--rounds 3] [--duration-s 60] [--api-cost]
"""

from __future__ import annotations

import argparse
import json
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
import pickle, sys, time
sys.path.insert(0, sys.argv[1])
from comms.keys import Keys
from controllers.node import CompanionNode
from ground.run.inprocess import PREFIX
scn_path, overrides, sysid, steps = pickle.load(open(sys.argv[2], "rb"))
from comms.scenario import load_scenario
node = CompanionNode(load_scenario(scn_path, overrides), sysid, Keys(PREFIX), batched=True)
import gc
gc.collect()
gc.freeze()  # as the fork server leaves every node: collections do not walk the imports
out = []
for tick, phase, t_s, inputs in steps:
    t0 = time.thread_time()
    node.step(tick, phase, t_s, inputs)
    out.append(time.thread_time() - t0)
pickle.dump(out, open(sys.argv[3], "wb"))
"""


def api_cost(rounds: int, duration_s: float) -> None:
    """This tree's companion against the pre-API one, same inputs, alternating processes."""
    import pickle
    import subprocess

    rev = subprocess.run(["git", "log", "--format=%H", "-1", f"--grep={BEFORE_API}"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout.strip()
    tmp = Path(tempfile.mkdtemp())
    base = tmp / "baseline"
    subprocess.run(["git", "worktree", "add", "--detach", str(base), f"{rev}^"], cwd=ROOT,
                   check=True, capture_output=True)
    try:
        for label, scn, sysid in cases(duration_s):
            steps = record_inputs(scn, [companion_node(sysid)])[companion_node(sysid)]
            blob = tmp / "steps.pkl"  # the scenario as its source: both versions read that
            blob.write_bytes(pickle.dumps((scn.source, (f"run.duration_s={duration_s}",),
                                           sysid, [
                (s.tick, s.phase, s.t_s, s.inputs) for s in steps])))
            ticks: dict[str, list[float]] = defaultdict(list)
            ratios = []  # per round: this machine's speed drifts, a round's pair shares it
            for i in range(rounds):
                order = (("before the API", base), ("apps", ROOT))
                medians = {}
                for impl, root in order if i % 2 == 0 else order[::-1]:
                    res = tmp / "ticks.pkl"
                    subprocess.run([sys.executable, "-c", _REPLAY, str(root), str(blob),
                                    str(res)], check=True, cwd=root)
                    t = pickle.loads(res.read_bytes())[5:]  # past the first
                    ticks[impl] += t
                    medians[impl] = statistics.median(t)
                ratios.append(medians["apps"] / medians["before the API"])
            med = {k: statistics.median(v) * 1e3 for k, v in ticks.items()}
            for impl in ticks:
                print(f"{label}, {impl}: median {med[impl]:.3f} ms per tick")
            print(f"{label}: apps / before the API per round: "
                  + ", ".join(f"{r:.3f}" for r in ratios)
                  + f"; median {statistics.median(ratios):.3f}", flush=True)
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT,
                       capture_output=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--api-cost", action="store_true")
    args = ap.parse_args()
    if args.api_cost:
        api_cost(args.rounds, args.duration_s)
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
