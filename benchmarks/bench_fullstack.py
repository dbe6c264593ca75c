"""Full-stack swarms on this machine: a ring of N UAVs, each with its companion (issue 17).

The swarm of ``comms.scenario.generate.ring(N)``: every UAV linked to its two ring
neighbours, one antenna per neighbour, the defaults ``mpcm_pi`` + ``fusion``,
lockstep, recording on, 30 s of sim (``--duration-s``). For each N (``--sizes``)
it runs ``swarmlink run``'s launcher in this process and prints

* the real-time factor and the start-up (launch to the first tick);
* CPU per tick by node kind (vehicle, companion, comms, recorder, launcher: this
  process), mean over the nodes of a kind, over the run's middle half (from /proc:
  every thread, Zenoh's too), the sum over all and how many cores that kept busy;
* the companion's CPU per tick by stage (its ``stage CPU per step`` line);
* memory: each process's proportional set size (PSS: shared pages split between
  the processes sharing them, so the total is what the swarm costs), sampled
  half-way through the run, per node kind (max) and in total; and each process's peak
  RSS (VmHWM, three quarters through), per kind (max) and summed.

``--reference-baseline N`` (32) runs that size again right after with the
per-neighbour reference companion (``SWARMLINK_COMPANION=reference``), and prints
the ratio of the RTFs. ``--spawn-baseline N`` runs that size again right after,
with one fresh interpreter per node (the way before the fork server).
``--realtime N`` then runs N UAVs (at the last ``--pack``) in realtime mode for
``--realtime-s`` (120 s) and prints the late acks (a node that answered a phase's clock
after its deadline) and the late ticks (those with any late ack); that run samples no
PSS (the walk of
every process's mappings held the master up for some 400 ms: four late ticks).
Results also go to
``benchmarks/results/bench_fullstack.json``.

``--pack 1,4,16`` runs each size once per pack (UAVs per process, ``[run] pack``;
``half``: N / 2, two pods of each kind, the best on two cores at every N measured) and
prints each RTF as a multiple of the first's; ``--inprocess`` also runs each size in the
in-process runner and prints the multi-process CPU per UAV-tick as a multiple of its.

    python benchmarks/bench_fullstack.py [--sizes 8,16,32,64] [--duration-s 30]
        [--realtime 32] [--realtime-s 120] [--pack 1,4,16] [--inprocess]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import psutil
import tomli_w

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.scenario import load_scenario  # noqa: E402
from comms.scenario.generate import ring  # noqa: E402
from controllers.variant import IMPLEMENTATION_ENV  # noqa: E402
from ground.live import processes as children  # noqa: E402
from ground.live.pods import PodMember  # noqa: E402
from ground.start import launch, run_inprocess  # noqa: E402

STAGE_LINE = re.compile(r"stage CPU per step: (.*)$")


def kind_of(node: str) -> str:
    """vehicle, companion, comms, recorder, launcher (a pod: its members' kind)."""
    node = node.removeprefix("pod-")
    return node.split("-")[0] if "-" in node else node


def scenario(n: int, duration_s: float, mode: str = "lockstep", pack: int = 1):
    doc = ring(n, duration_s=duration_s)
    doc["run"]["mode"] = mode
    doc["run"]["pack"] = pack
    path = Path(tempfile.mkdtemp()) / f"ring{n}.toml"
    path.write_text(tomli_w.dumps(doc))
    return load_scenario(str(path))


def read_stages(log_dir: Path) -> dict:
    """The companions' stage CPU per step (ms), median over the companions."""
    stages = defaultdict(list)
    for log in sorted(log_dir.glob("*.log")):
        s = STAGE_LINE.search(log.read_text(errors="replace"))
        if s:
            for part in s.group(1).split(", "):
                name, ms, _ = part.rsplit(" ", 2)
                stages[name].append(float(ms))
    return {k: statistics.median(v) for k, v in stages.items()}


def _cpu_s(pid: int) -> float | None:
    try:
        t = psutil.Process(pid).cpu_times()
    except psutil.Error:
        return None
    return t.user + t.system


def _peak_rss_mb(pid: int) -> float | None:
    """VmHWM: the process's peak resident set so far (pages it shares with the fork
    server count in full, as they do in any RSS)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def threads_cpu(pid: int | None = None) -> dict[str, float]:
    """CPU seconds so far of each thread of a process (None: this one), by group. In this
    process Python's threads by their names (the clock master runs on the main thread, the
    run recorder on "recorder"); elsewhere the main thread as "MainThread" and the other
    Python threads as "python"; Zenoh's runtime threads by their OS names up to a digit
    ("rx-1" -> "zenoh rx")."""
    python = {t.native_id: t.name for t in threading.enumerate()} if pid is None else {}
    ticks = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = defaultdict(float)
    tasks = Path(f"/proc/{'self' if pid is None else pid}/task")
    try:
        listing = list(tasks.iterdir())
    except OSError:
        return {}
    for task in listing:
        try:
            stat = (task / "stat").read_text()
        except OSError:
            continue
        name = python.get(int(task.name))
        if name is None:
            comm = stat[stat.index("(") + 1:stat.rindex(")")]
            if pid is not None and int(task.name) == pid:
                name = "MainThread"
            elif comm.startswith("python") or comm.startswith("swarmlink"):
                name = "python"
            else:
                name = "zenoh " + re.sub(r"[-_]?\d+$", "", comm)
        fields = stat[stat.rindex(")") + 2:].split()
        out[name] += (int(fields[11]) + int(fields[12])) / ticks  # utime, stime
    return dict(out)


def inprocess_cpu(n: int, duration_s: float) -> float:
    """The in-process runner's CPU per UAV-tick (ms) on the same scenario, recording on
    (every thread of this process, over the whole run: start-up included, which makes
    it a little high)."""
    scn = scenario(n, duration_s)
    t0 = time.process_time()
    run_inprocess(scn, Path(tempfile.mkdtemp()))
    return (time.process_time() - t0) * 1e3 / (n * scn.run.ticks)


def run_one(n: int, duration_s: float, mode: str = "lockstep", start: str = "fork",
            companion: str = "batched", pack: int = 1) -> dict:
    """One run; CPU per tick per node kind over its middle half (ticks N/4 to 3N/4, from
    /proc: every thread of every process, Zenoh's included), PSS at its middle, peak RSS
    at 3N/4."""
    children.START_METHOD = start
    os.environ[IMPLEMENTATION_ENV] = companion  # the nodes inherit it
    scn = scenario(n, duration_s, mode, pack)
    out = Path(tempfile.mkdtemp())
    ticks = int(round(duration_s / scn.run.dt_s))
    window = (ticks // 4, 3 * ticks // 4)
    memory: dict[str, list[float]] = defaultdict(list)
    peak: dict[str, list[float]] = defaultdict(list)
    cpu_at: dict[int, dict[str, float]] = {}
    wall_at: dict[int, float] = {}
    threads_at: dict[int, dict[str, float]] = {}
    pod_threads_at: dict[int, dict[str, float]] = {}  # the first companion pod's

    def pids(children) -> dict[str, int]:  # per OS process: a pod once
        return {**{name: proc.pid for name, proc in children.procs.items()
                   if not isinstance(proc, PodMember)},
                **{name: proc.pid for name, proc in children.pods.items()},
                "launcher": os.getpid()}

    def on_tick(tick, children):
        if tick in window:
            wall_at[tick] = time.monotonic()
            cpu_at[tick] = {name: c for name, pid in pids(children).items()
                            if (c := _cpu_s(pid)) is not None}
            threads_at[tick] = threads_cpu()
            pod = next((pid for name, pid in pids(children).items()
                        if name.startswith("pod-companion")), None)
            pod_threads_at[tick] = threads_cpu(pod) if pod is not None else {}
        if tick == window[1]:
            for name, pid in pids(children).items():
                if (mb := _peak_rss_mb(pid)) is not None:
                    peak[kind_of(name)].append(mb)
        # PSS walks every mapping of 66 processes: some 400 ms on the master's thread, which
        # in realtime made four ticks late; the lockstep runs give the memory figures
        if tick == ticks // 2 and mode != "realtime":
            for name, pid in pids(children).items():
                try:
                    memory[kind_of(name)].append(psutil.Process(pid).memory_full_info().pss)
                except psutil.Error:
                    pass

    t0 = time.monotonic()
    res = launch(scn, out, show_progress=False, on_tick=on_tick)
    wall = time.monotonic() - t0
    m = res.metrics
    stages = read_stages(out / "logs")
    cpu: dict[str, list[float]] = defaultdict(list)  # per kind: each process's ms a tick
    if len(cpu_at) == 2:
        a, b = cpu_at[window[0]], cpu_at[window[1]]
        for name in a.keys() & b.keys():
            cpu[kind_of(name)].append((b[name] - a[name]) / (window[1] - window[0]) * 1e3)
    late = m.get("late_acks", {})

    def per_tick(at: dict[int, dict[str, float]]) -> dict[str, float]:
        if len(at) != 2:
            return {}
        a, b = at[window[0]], at[window[1]]
        return {k: (b[k] - a.get(k, 0.0)) / (window[1] - window[0]) * 1e3 for k in b
                if b[k] - a.get(k, 0.0) > 0}
    return {"n": n, "mode": mode, "start": start, "companion": companion, "pack": pack,
            "exit_code": res.exit_code, "ticks": m["ticks"],
            "real_time_factor": m["real_time_factor"], "startup_s": m["startup_s"],
            "wall_s": wall, "cpu_ms_per_tick": {k: statistics.mean(v) for k, v in cpu.items()},
            "cpu_us_per_uav_tick": {k: sum(v) * 1e3 / n for k, v in cpu.items()},
            "cpu_ms_per_tick_total": sum(sum(v) for v in cpu.values()),
            "cpu_cores_busy": (sum(sum(v) for v in cpu.values()) * (window[1] - window[0])
                               / 1e3 / (wall_at[window[1]] - wall_at[window[0]])
                               if len(wall_at) == 2 else None),
            "companion_stages_ms": stages, "launcher_threads_ms": per_tick(threads_at),
            "companion_pod_threads_ms": per_tick(pod_threads_at),
            "pss_mb_max": {k: max(v) / 2**20 for k, v in memory.items()},
            "pss_mb_total": sum(sum(v) for v in memory.values()) / 2**20,
            "peak_rss_mb_max": {k: max(v) for k, v in peak.items()},
            "peak_rss_mb_total": sum(sum(v) for v in peak.values()),
            "late_acks": late, "late_ticks": m.get("late_ticks", 0)}


def show(row: dict) -> None:
    cpu = ", ".join(f"{k} {v:.2f}" for k, v in sorted(row["cpu_ms_per_tick"].items()))
    mem = ", ".join(f"{k} {v:.0f}" for k, v in sorted(row["pss_mb_max"].items()))
    print(f"N={row['n']:3d} pack {row['pack']} {row['mode']} ({row['start']}, "
          f"{row['companion']} companion): RTF "
          f"{row['real_time_factor']:.2f}, start-up {row['startup_s']:.1f} s, "
          f"exit {row['exit_code']}, late acks "
          f"{sum(row['late_acks'].values())} (most of one node: "
          f"{max(row['late_acks'].values(), default=0)}) in {row['late_ticks']} of "
          f"{row['ticks']} ticks")
    busy = row["cpu_cores_busy"]
    print(f"      CPU ms/tick (mean per node of a kind): {cpu}; all nodes "
          f"{row['cpu_ms_per_tick_total']:.1f}"
          + ("" if busy is None else f", {busy:.2f} of this machine's cores busy"))
    per_uav = row["cpu_us_per_uav_tick"]
    print("      CPU us per UAV-tick (all processes of a kind / N): " + ", ".join(
        f"{k} {v:.0f}" for k, v in sorted(per_uav.items()))
        + f"; all {sum(per_uav.values()):.0f}")
    if row["companion_stages_ms"]:
        print("      companion stages ms/tick: " + ", ".join(
            f"{k} {v:.3f}" for k, v in row["companion_stages_ms"].items()))
    for what in ("launcher", "companion_pod"):
        if row.get(f"{what}_threads_ms"):
            print(f"      {what.replace('_', ' ')} threads ms/tick: " + ", ".join(
                f"{k} {v:.2f}" for k, v in sorted(row[f"{what}_threads_ms"].items(),
                                                 key=lambda kv: -kv[1])))
    rss = ", ".join(f"{k} {v:.0f}" for k, v in sorted(row["peak_rss_mb_max"].items()))
    print(f"      PSS MB (max per kind): {mem}; total {row['pss_mb_total']:.0f}")
    print(f"      peak RSS MB (max per kind): {rss}; sum {row['peak_rss_mb_total']:.0f} "
          "(shared pages counted in every process)", flush=True)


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
    ap.add_argument("--pack", default="1",
                    help="pack values to run each size with, e.g. 1,4,16 ([run] pack); "
                    "half: N / 2")
    ap.add_argument("--inprocess", action="store_true",
                    help="also the in-process runner's CPU per UAV-tick at each size")
    args = ap.parse_args()
    rows = []
    def packs_for(n: int) -> list[int]:  # in the order given, each once (16 and half at 32)
        return list(dict.fromkeys(max(1, n // 2) if x == "half" else int(x)
                                  for x in args.pack.split(",")))

    for n in (int(x) for x in args.sizes.split(",")):
        packs = packs_for(n)
        by_pack = {}
        for pack in packs:
            rows.append(run_one(n, args.duration_s, pack=pack))
            show(rows[-1])
            by_pack[pack] = rows[-1]
        if len(packs) > 1:
            base = by_pack[packs[0]]
            print(f"      RTF against pack {packs[0]}: " + ", ".join(
                f"pack {k} {r['real_time_factor'] / base['real_time_factor']:.2f}x"
                for k, r in by_pack.items() if k != packs[0]))
        if args.inprocess:
            ms = inprocess_cpu(n, args.duration_s)
            rows.append({"n": n, "mode": "inprocess", "cpu_ms_per_uav_tick": ms})
            print(f"      in-process runner: {ms * 1e3:.0f} us per UAV-tick; multi-process "
                  "/ in-process: " + ", ".join(
                      f"pack {k} {sum(r['cpu_us_per_uav_tick'].values()) / (ms * 1e3):.2f}"
                      for k, r in by_pack.items()), flush=True)
        if n == args.reference_baseline:  # back to back: what batching the companion saves
            rows.append(run_one(n, args.duration_s, companion="reference"))
            show(rows[-1])
            print(f"      RTF batched / reference: "
                  f"{rows[-2]['real_time_factor'] / rows[-1]['real_time_factor']:.2f}")
        if n == args.spawn_baseline:  # back to back: the start-up the fork server saves
            rows.append(run_one(n, args.duration_s, start="spawn"))
            show(rows[-1])
    if args.realtime:
        rows.append(run_one(args.realtime, args.realtime_s, "realtime",
                            pack=packs_for(args.realtime)[-1]))
        show(rows[-1])
        rt = rows[-1]
        # how fast the machine was: the late ticks follow its speed, which drifts 2x an hour
        same = [r for r in rows[:-1] if r["mode"] == "lockstep" and r["n"] == rt["n"]
                and r["pack"] == rt["pack"] and r["companion"] == "batched"]
        print(f"      realtime: late in {rt['late_ticks'] / max(rt['ticks'], 1):.1%} of ticks"
              + (f"; lockstep RTF at this N and pack earlier in this run "
                 f"{same[-1]['real_time_factor']:.2f}" if same else ""), flush=True)
    out = ROOT / "benchmarks" / "results" / "bench_fullstack.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
