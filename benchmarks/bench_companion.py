"""One companion's CPU per tick, batched against the per-neighbour reference, on the same
recorded inputs in the same run (issue 17).

For each case it records a companion's inputs in process (`ground.run.replay`), then
replays them through a fresh `controllers.node.CompanionNode` of each
implementation, ``--rounds`` times alternating (so drift of this machine's speed
hits both alike), and prints per implementation the median and mean thread CPU
per tick and the CPU per tick of each stage, then the ratio of the medians.

Cases: ``ring`` (UAV 1 of a 4-UAV ring: two neighbours, two antennas, ``mpcm_pi``
+ ``fusion``) and ``acda_network5`` (UAV 1: three neighbours, three antennas).

    python benchmarks/bench_companion.py [--rounds 3] [--duration-s 60]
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--duration-s", type=float, default=60.0)
    args = ap.parse_args()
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
