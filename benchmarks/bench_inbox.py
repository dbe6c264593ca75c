"""A realtime step's input taking (`comms.lockstep.Inbox.take`) in a companion pod: this
tree against a baseline revision's `Inbox`, in the same run.

The pod is the first companion pod of the 64-UAV ring at pack 32 (32 companions, their
input keys), ``backlog`` ticks behind its producers: before it takes tick t, every key's
payloads up to tick t + backlog have arrived (0: a pod on time). Printed: milliseconds
per take, each side, and their ratio. The baseline (``--baseline``, default 8507e68: one
dict over every key's payloads, which a take scanned once per wanted key) is loaded from
git into a module of its own.

    python benchmarks/bench_inbox.py [--baseline REV] [--backlogs 0,10,50] [--steps 200]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_fullstack import scenario  # noqa: E402

import comms.lockstep as this  # noqa: E402
from comms.keys import Keys  # noqa: E402
from comms.lockstep import InputPlan, Phase, encode_stamp  # noqa: E402
from ground.run.node_specs import node_specs, pods  # noqa: E402


def baseline_module(rev: str) -> types.ModuleType:
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:comms/lockstep.py"],
                         capture_output=True, text=True, check=True).stdout
    mod = types.ModuleType("baseline_lockstep")
    exec(compile(src, f"{rev}:comms/lockstep.py", "exec"), mod.__dict__)  # noqa: S102
    return mod


def pod_inputs() -> dict:
    scn = scenario(64, 5.0, "realtime", 32)
    keys = Keys("bench")
    specs = node_specs(scn)
    pod = next(p for p in pods(scn, specs) if p.members and p.name.startswith("pod-companion"))
    built = {s.name: s for s in specs}
    inputs: dict = {}
    for member in pod.members:
        inputs.update(built[member].build(keys).inputs)
    print(f"{pod.name}: {len(pod.members)} companions, {len(inputs)} input keys")
    return inputs


def ms_per_take(module, inputs: dict, backlog: int, steps: int) -> float:
    """A pod ``backlog`` ticks behind its producers, steadily: before it takes tick t, the
    payloads of ticks up to t + backlog have arrived. The time of the takes alone."""
    box, plan, stop = module.Inbox(), InputPlan(inputs), threading.Event()
    stamped = [(key, phase) for key, (_, phase) in inputs.items() if phase is not None]

    def arrive(tick: int) -> None:
        for key, phase in stamped:
            box.add(key, b"x", encode_stamp(tick, phase))

    for tick in range(backlog + 1):
        arrive(tick)
    took = 0.0
    for tick in range(1, steps + 1):
        arrive(tick + backlog)
        started = time.perf_counter()
        box.take(plan.wanted(tick, Phase.DECIDE), 1.0, False, stop)
        took += time.perf_counter() - started
    return took / steps * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="8507e68")
    ap.add_argument("--backlogs", default="0,10,50")
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    base = baseline_module(args.baseline)
    inputs = pod_inputs()
    for backlog in (int(b) for b in args.backlogs.split(",")):
        old = ms_per_take(base, inputs, backlog, args.steps)
        new = ms_per_take(this, inputs, backlog, args.steps)
        print(f"backlog {backlog:3d} ticks: {args.baseline} {old:.2f} ms a take, this tree "
              f"{new:.2f} ms ({new / old:.2f} x)")


if __name__ == "__main__":
    main()
