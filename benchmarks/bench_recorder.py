"""Recorder benchmark: does the Rerun recorder keep up with 64 UAVs at 10 Hz in realtime?

Runs N vehicles (default 64, vehicles only: no companions, so the barrier is
light) in realtime mode with recording on, then reports: late acks, the
truth samples the recorder logged against those the vehicles sent (its
backlog at the stop is the difference), the time the recorder needed after the
stop message to close the file, `rerun rrd verify`, and the bytes of run.rrd
per UAV-minute. Writes ``benchmarks/results/bench_recorder.json``.

    python benchmarks/bench_recorder.py [--vehicles 64] [--duration-s 30]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.scenario import parse_scenario  # noqa: E402
from ground.live.launcher import LiveRun  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=64)
    parser.add_argument("--duration-s", type=float, default=30.0)
    args = parser.parse_args()
    n = args.vehicles
    raw = {"run": {"name": f"rec{n}", "duration_s": args.duration_s, "mode": "realtime",
                   "record": True},
           "onboard": {"companions": False},
           "vehicle": [{"sysid": i + 1, "mobility": {"model": "smooth_turn"},
                        "start": {"x_m": 60.0 * (i % 8), "y_m": 60.0 * (i // 8)}}
                       for i in range(n)]}
    scn = parse_scenario(raw, "<bench>")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        with LiveRun(scn, out, show_progress=False) as run:
            while run.step():
                pass
            t_stop = time.monotonic()
            res = run.finish()
        finish_s = time.monotonic() - t_stop
        text = (out / "logs" / "recorder.log").read_text()
        logged = int(re.search(r"(\d+) truth samples", text).group(1))
        sent = sum(v["samples"] for v in res.metrics["vehicles"].values())
        rrd = out / "run.rrd"
        size = rrd.stat().st_size
        verify = subprocess.run([str(Path(sys.executable).with_name("rerun")), "rrd", "verify",
                                 str(rrd)], capture_output=True, env={**os.environ,
                                                                      "RERUN_ANALYTICS": "0"})
    minutes = res.metrics["sim_s"] / 60.0
    row = {"vehicles": n, "sim_s": res.metrics["sim_s"], "wall_s": res.metrics["wall_s"],
           "late_acks": sum(res.metrics.get("late_acks", {}).values()),
           "truth_samples_sent": sent, "truth_samples_logged": logged,
           "backlog_at_stop": sent - logged, "finish_s": finish_s,
           "rrd_bytes": size, "bytes_per_uav_minute": size / (n * minutes),
           "verify_ok": verify.returncode == 0}
    for k, v in row.items():
        print(f"{k:>22}: {v:.4g}" if isinstance(v, float) else f"{k:>22}: {v}")
    out_dir = ROOT / "benchmarks" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "bench_recorder.json").write_text(json.dumps(row, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
