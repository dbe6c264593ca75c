"""Full-stack swarms on this machine: a ring of N UAVs, each with its companion (issue 17).

The swarm of ``comms.scenario.generate.ring(N)``: every UAV linked to its two ring
neighbours, one antenna per neighbour, the defaults ``mpcm_pi`` + ``fusion``,
lockstep, recording on, 30 s of sim (``--duration-s``). For each N (``--sizes``)
it runs ``swarmlink run``'s launcher in this process and prints

* the real-time factor and the start-up (launch to the first tick);
* CPU per tick by node kind (vehicle, companion, comms, recorder: from each node's
  stop line in its log; launcher: this process), mean over the nodes of a kind;
* the companion's CPU per tick by stage (its ``stage CPU per step`` line);
* memory: each process's proportional set size (PSS: shared pages split between
  the processes sharing them, so the total is what the swarm costs), sampled
  half-way through the run, per node kind (max) and in total.

``--reference-baseline N`` (32) runs that size again right after with the
per-neighbour reference companion (``SWARMLINK_COMPANION=reference``), and prints
the ratio of the RTFs. ``--spawn-baseline N`` runs that size again right after,
with one fresh interpreter per node (the way before the fork server).
``--realtime N`` then runs N UAVs in realtime mode for ``--realtime-s`` (120 s)
and prints the late acks (a node that answered a tick's clock after its deadline).
Results also go to
``benchmarks/results/bench_fullstack.json``.

    python benchmarks/bench_fullstack.py [--sizes 8,16,32,64] [--duration-s 30]
        [--realtime 32] [--realtime-s 120]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import psutil
import tomli_w

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.scenario import load_scenario  # noqa: E402
from comms.scenario.generate import ring  # noqa: E402
from controllers.implementation import IMPLEMENTATION_ENV  # noqa: E402
from ground import children  # noqa: E402
from ground.launcher import launch  # noqa: E402

STOP_LINE = re.compile(r"after (\d+) steps: [\d.]+ s in steps, ([\d.]+) s of process CPU")
STAGE_LINE = re.compile(r"stage CPU per step: (.*)$")


def kind_of(node: str) -> str:
    return node.split("-")[0] if "-" in node else node


def scenario(n: int, duration_s: float, mode: str = "lockstep"):
    doc = ring(n, duration_s=duration_s)
    doc["run"]["mode"] = mode
    path = Path(tempfile.mkdtemp()) / f"ring{n}.toml"
    path.write_text(tomli_w.dumps(doc))
    return load_scenario(str(path))


def read_logs(log_dir: Path) -> tuple[dict, dict]:
    """CPU per tick per node kind (ms), and the companions' stage CPU per step (ms)."""
    cpu, stages = defaultdict(list), defaultdict(list)
    for log in sorted(log_dir.glob("*.log")):
        text = log.read_text(errors="replace")
        m = STOP_LINE.search(text)
        if m and int(m.group(1)) > 0:
            cpu[kind_of(log.stem)].append(float(m.group(2)) / int(m.group(1)) * 1e3)
        s = STAGE_LINE.search(text)
        if s:
            for part in s.group(1).split(", "):
                name, ms, _ = part.rsplit(" ", 2)
                stages[name].append(float(ms))
    return ({k: statistics.mean(v) for k, v in cpu.items()},
            {k: statistics.median(v) for k, v in stages.items()})


def run_one(n: int, duration_s: float, mode: str = "lockstep", start: str = "fork",
            companion: str = "batched") -> dict:
    children.START_METHOD = start
    os.environ[IMPLEMENTATION_ENV] = companion  # the nodes inherit it
    scn = scenario(n, duration_s, mode)
    out = Path(tempfile.mkdtemp())
    ticks = int(round(duration_s / scn.run.dt_s))
    memory: dict[str, list[float]] = defaultdict(list)

    def on_tick(tick, children):
        if tick != ticks // 2:
            return
        for name, proc in children.procs.items():
            try:
                memory[kind_of(name)].append(psutil.Process(proc.pid).memory_full_info().pss)
            except psutil.Error:
                pass
        memory["launcher"].append(psutil.Process().memory_full_info().pss)

    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.monotonic()
    res = launch(scn, out, show_progress=False, on_tick=on_tick)
    wall = time.monotonic() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    m = res.metrics
    cpu, stages = read_logs(out / "logs")
    launcher_s = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    cpu["launcher"] = launcher_s / max(m["ticks"], 1) * 1e3
    late = m.get("late_acks", {})
    return {"n": n, "mode": mode, "start": start, "companion": companion,
            "exit_code": res.exit_code, "ticks": m["ticks"],
            "real_time_factor": m["real_time_factor"], "startup_s": m["startup_s"],
            "wall_s": wall, "cpu_ms_per_tick": cpu, "companion_stages_ms": stages,
            "pss_mb_max": {k: max(v) / 2**20 for k, v in memory.items()},
            "pss_mb_total": sum(sum(v) for v in memory.values()) / 2**20,
            "late_acks": late}


def show(row: dict) -> None:
    cpu = ", ".join(f"{k} {v:.2f}" for k, v in sorted(row["cpu_ms_per_tick"].items()))
    mem = ", ".join(f"{k} {v:.0f}" for k, v in sorted(row["pss_mb_max"].items()))
    print(f"N={row['n']:3d} {row['mode']} ({row['start']}, {row['companion']} companion): RTF "
          f"{row['real_time_factor']:.2f}, start-up {row['startup_s']:.1f} s, "
          f"exit {row['exit_code']}, late acks "
          f"{sum(row['late_acks'].values())} (most of one node: "
          f"{max(row['late_acks'].values(), default=0)})")
    print(f"      CPU ms/tick: {cpu}")
    if row["companion_stages_ms"]:
        print("      companion stages ms/tick: " + ", ".join(
            f"{k} {v:.3f}" for k, v in row["companion_stages_ms"].items()))
    print(f"      PSS MB (max per kind): {mem}; total {row['pss_mb_total']:.0f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="8,16,32,64")
    ap.add_argument("--duration-s", type=float, default=30.0)
    ap.add_argument("--realtime", type=int, default=32, help="N for the realtime run (0: none)")
    ap.add_argument("--realtime-s", type=float, default=120.0)
    ap.add_argument("--spawn-baseline", type=int, default=32,
                    help="also run this N with one fresh interpreter per node (0: none)")
    ap.add_argument("--reference-baseline", type=int, default=32,
                    help="also run this N with the per-neighbour reference companion (0: none)")
    args = ap.parse_args()
    rows = []
    for n in (int(x) for x in args.sizes.split(",")):
        rows.append(run_one(n, args.duration_s))
        show(rows[-1])
        if n == args.reference_baseline:  # back to back: what batching the companion saves
            rows.append(run_one(n, args.duration_s, companion="reference"))
            show(rows[-1])
            print(f"      RTF batched / reference: "
                  f"{rows[-2]['real_time_factor'] / rows[-1]['real_time_factor']:.2f}")
        if n == args.spawn_baseline:  # back to back: the start-up the fork server saves
            rows.append(run_one(n, args.duration_s, start="spawn"))
            show(rows[-1])
    if args.realtime:
        rows.append(run_one(args.realtime, args.realtime_s, "realtime"))
        show(rows[-1])
    out = ROOT / "benchmarks" / "results" / "bench_fullstack.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
