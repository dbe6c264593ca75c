"""The Rerun recorder's cost per tick: columns (send_columns batches) against a log call a row.

It runs a scenario in process for ``--ticks`` ticks, keeps every payload the
Rerun recorder would receive, then replays them through `ground.rerun.node.
RerunRecorder` twice in the same run, into a file each:

* columns: the recorder as it is (rows batched per entity, ``send_columns``
  every 20 s of sim time);
* rows (the baseline): the same rows, each logged at once with ``log`` on the
  tick and sim_time timelines, as the recorder did before.

It prints the milliseconds per tick, the bytes per UAV-minute of each file,
the growth of the process's resident memory over each replay (each replay runs
in a fresh process), and the ratios.

    python benchmarks/bench_rerun_columns.py [--scenario swarm_small] [--ticks 3000]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import rerun as rr  # noqa: E402

from comms.scenario import load_scenario  # noqa: E402
from ground.rerun.scene import RerunRecorder  # noqa: E402
from ground.run.inprocess import InProcessRun  # noqa: E402


def rss_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


class RowLogger:
    """The baseline: `ColumnBatcher`'s interface, every row logged at once."""

    def __init__(self, rr_module, rec, dt_s: float) -> None:
        self.rr, self.rec, self.dt_s = rr_module, rec, dt_s

    def add(self, entity: str, archetype: type, tick: int, primary: str, **components) -> None:
        self.rec.set_time("tick", sequence=tick)
        self.rec.set_time("sim_time", duration=tick * self.dt_s)
        self.rec.log(entity, archetype(**components))

    def tick_done(self, tick: int) -> None:
        return None

    def flush(self) -> None:
        return None


def capture(scenario: str, ticks: int):
    scn = load_scenario(scenario, (f"run.duration_s={ticks * 0.1 + 1}", "run.dt_s=0.1"))
    run = InProcessRun(scn)
    payloads: list[tuple[str, int, bytes]] = []
    run.listen(lambda key, tick, payload: payloads.append((key, tick, payload)))
    run.run_all(ticks)
    return scn, payloads, [n.name for n in run.nodes]


def replay(scn, payloads, node_names, path: Path, rows: bool) -> dict:
    rec = rr.RecordingStream("bench", recording_id=f"bench-{rows}")
    rec.save(str(path))
    recorder = RerunRecorder(rr, rec, scn)
    if rows:
        recorder.columns = RowLogger(rr, rec, scn.run.dt_s)
    mem0, t0 = rss_mb(), time.perf_counter()
    ticks = 0
    for key, tick, payload in payloads:
        if key.endswith("/truth"):
            recorder.truth(int(key.split("/")[-2]), tick, payload)
        elif key.endswith("/links"):
            recorder.link_table(tick, payload)
            for name in node_names:  # one ack a node a tick, as on the bus
                recorder.step_time(name, tick, 100)
            ticks += 1
        elif key.endswith("/onboard"):
            recorder.onboard(int(key.split("/")[-2]), payload)
    recorder.columns.flush()
    rec.flush()
    took = time.perf_counter() - t0
    rec.disconnect()
    minutes = len(scn.sysids) * ticks * scn.run.dt_s / 60.0
    return {"ms_per_tick": 1e3 * took / ticks, "ticks": ticks,
            "bytes_per_uav_minute": path.stat().st_size / minutes,
            "rss_growth_mb": rss_mb() - mem0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="swarm_small")
    parser.add_argument("--ticks", type=int, default=3000)
    args = parser.parse_args()
    scn, payloads, names = capture(args.scenario, args.ticks)
    spawn = multiprocessing.get_context("spawn")  # each replay in a fresh process: own memory
    with tempfile.TemporaryDirectory() as d:
        results = []
        for rows in (False, True):
            with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as pool:
                results.append(pool.submit(replay, scn, payloads, names,
                                           Path(d) / f"rows{rows}.rrd", rows).result())
        col, row = results
    print(f"{args.scenario}: {len(scn.sysids)} UAVs, {col['ticks']} ticks replayed "
          f"({len(payloads)} payloads)")
    for label, r in (("columns", col), ("rows (baseline)", row)):
        print(f"  {label:<16} {r['ms_per_tick']:7.2f} ms/tick  "
              f"{r['bytes_per_uav_minute'] / 1e6:6.2f} MB/UAV-minute  "
              f"RSS +{r['rss_growth_mb']:.0f} MB")
    print(f"  columns against rows: {row['ms_per_tick'] / col['ms_per_tick']:.1f}x faster, "
          f"{row['bytes_per_uav_minute'] / col['bytes_per_uav_minute']:.1f}x smaller")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
