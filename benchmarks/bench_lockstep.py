"""Lockstep benchmark: real-time factor of multi-process swarms, and the bare barrier cost.

For N = 1, 4, 16, 32 smooth-turn vehicles at dt 0.1 s it runs ``launch`` (real
processes over Zenoh on loopback; vehicles only, or with ``--companions`` one
companion per vehicle and the channel as well) and reports wall time,
real-time factor and vehicle-ticks per second. Then, in the same run, it measures

* a Zenoh round trip (ping-pong between this process and one child),
* the bare barrier: the same `Master` and `NodeShell` with participants that
  do nothing, so the time per phase is the protocol's own overhead, and
* a raw Zenoh barrier for scale: the same number of worker processes, each
  answering every clock put with a 200-byte put, counted by a minimal loop
  (no stamps, no liveness, no loss detection): the floor any barrier over
  Zenoh with that many Python processes has on this machine,
* the lockstep `Master` with workers that ack bare (no `NodeShell`), which
  splits the protocol's cost between the master and the participants,

and prints the barrier cost per phase in round trips and against the raw barrier. Results also go to
``benchmarks/results/bench_lockstep.json``.

    python benchmarks/bench_lockstep.py [--sizes 1,4,16,32] [--duration-s 30]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.bus import (  # noqa: E402
    BusConfig,
    ZenohBus,
    free_port,  # noqa: E402
)
from comms.keys import Keys  # noqa: E402
from comms.lockstep import ClockMessage, Mode, Phase, encode_ack  # noqa: E402
from comms.scenario import parse_scenario  # noqa: E402
from comms.shell import NodeShell  # noqa: E402
from ground.live.clock import Master  # noqa: E402
from ground.live.launcher import NODE_MODE, endpoint  # noqa: E402
from ground.start import launch  # noqa: E402


def swarm(n: int, duration_s: float, companions: bool = False) -> dict:
    vehicles = [{
        "sysid": i + 1,
        "start": {"x_m": 50.0 * (i % 8), "y_m": 50.0 * (i // 8), "alt_m": 100.0},
        "mobility": {"model": "smooth_turn"},
    } for i in range(n)]
    return {"run": {"name": f"bench{n}", "seed": 1, "dt_s": 0.1, "duration_s": duration_s,
                    "record": False},  # the barrier alone; bench_recorder.py times recording
            "onboard": {"companions": companions}, "vehicle": vehicles}


_STOP_LINE = re.compile(r"after (\d+) steps: ([\d.]+) s in steps, ([\d.]+) s of process CPU")


def node_cpu(log_dir: Path) -> dict:
    """Steps, time in steps and process CPU since the first step, summed over the vehicles'
    logs (each node logs them when it stops)."""
    total = {"steps": 0, "step_s": 0.0, "cpu_s": 0.0}
    for log in sorted(log_dir.glob("vehicle-*.log")):
        m = _STOP_LINE.search(log.read_text(errors="replace"))
        if m is None:
            raise RuntimeError(f"{log}: no stop line with the step and CPU times")
        total["steps"] += int(m.group(1))
        total["step_s"] += float(m.group(2))
        total["cpu_s"] += float(m.group(3))
    if not total["steps"]:
        raise RuntimeError(f"{log_dir}: no vehicle logs")
    return total


class Idle:
    """A participant that only acks: what remains is the barrier itself."""

    phases = frozenset({Phase.SENSE})
    inputs: dict = {}
    outputs: dict = {}

    def __init__(self, name: str) -> None:
        self.name = name

    def step(self, tick, phase, t_s, inputs):
        return {}


def worker(argv: list[str]) -> int:
    kind, name, bus_json = argv
    cfg = BusConfig.from_json(bus_json)
    keys = Keys(cfg.prefix)
    with ZenohBus(cfg) as bus:
        if kind == "raw":  # the issue's reference barrier worker
            pub = bus.publisher(f"{cfg.prefix}/raw/{name}")
            done = threading.Event()
            answer = bytes(200)
            bus.subscribe(f"{cfg.prefix}/rawclock",
                          lambda k, p, a: done.set() if p == b"end" else pub.put(answer))
            bus.declare_token(keys.alive(name))
            done.wait(300)
            return 0
        if kind == "ack":  # acks the lockstep master's clock with no NodeShell around it
            ack = bus.publisher(keys.ack(name))
            done = threading.Event()

            def on_clock(_k, payload, _a):
                msg = ClockMessage.decode(payload)
                if msg.stop:
                    done.set()
                else:
                    ack.put(encode_ack(msg.tick, msg.phase, 0))

            bus.subscribe(keys.clock, on_clock)
            bus.declare_token(keys.alive(name))
            done.wait(300)
            return 0
        if kind == "echo":
            pub = bus.publisher(f"{cfg.prefix}/pong")
            done = threading.Event()
            bus.subscribe(f"{cfg.prefix}/ping",
                          lambda k, p, a: done.set() if p == b"end" else pub.put(p))
            bus.declare_token(keys.alive(name))
            done.wait(120)
            return 0
        shell = NodeShell(bus, keys, Idle(name))
        shell.install_signal_handlers()
        return shell.run()


def spawn(kind: str, name: str, prefix: str, router_port: int) -> subprocess.Popen:
    cfg = BusConfig(prefix, mode=NODE_MODE, connect=(endpoint(router_port),))
    script = os.environ.get("BENCH_WORKER", __file__) if kind == "idle" else __file__
    return subprocess.Popen([sys.executable, script, "--worker", kind, name,
                             cfg.to_args()[1]], stdin=subprocess.DEVNULL)


@contextlib.contextmanager
def router(prefix: str):
    """This process as the router on a free loopback port: (bus, port, keys)."""
    port = free_port()
    with ZenohBus(BusConfig(prefix, mode="router", listen=(endpoint(port),))) as bus:
        yield bus, port, Keys(prefix)


def bare_barrier(n: int, ticks: int) -> dict:
    prefix = f"bench/barrier{n}"
    with router(prefix) as (bus, port, keys):
        # round trip first, with one echo child
        got = threading.Condition()
        pongs: list[bytes] = []

        def on_pong(_k, payload, _a):
            with got:
                pongs.append(payload)
                got.notify_all()

        bus.subscribe(f"{prefix}/pong", on_pong)
        ping = bus.publisher(f"{prefix}/ping")
        names = [f"idle{i}" for i in range(n)]
        master = Master(bus, keys, {nm: frozenset({Phase.SENSE}) for nm in names},
                        dt_s=0.1, ticks=ticks, mode=Mode.LOCKSTEP, ack_timeout_s=10.0)
        echo = spawn("echo", "echo", prefix, port)
        procs = [spawn("idle", nm, prefix, port) for nm in names]
        master.participants["echo"] = frozenset()
        missing = master.wait_joined(60.0, lambda: None)
        del master.participants["echo"]
        if missing:
            raise RuntimeError(f"did not join: {missing}")
        rtts = []
        for i in range(2000):
            payload = i.to_bytes(4, "little") + bytes(196)
            t0 = time.perf_counter()
            with got:
                ping.put(payload)
                got.wait_for(lambda p=payload: p in pongs, timeout=5)
                pongs.clear()
            rtts.append(time.perf_counter() - t0)
        ping.put(b"end")
        t0 = time.perf_counter()
        stats = master.run()
        elapsed = time.perf_counter() - t0
        master.send_stop(stats.ticks)
        for p in [echo, *procs]:
            p.wait(10)
    rtt_ms = 1e3 * statistics.median(rtts[100:])
    phase_ms = 1e3 * elapsed / stats.phases
    return {"participants": n, "ticks": stats.ticks, "ticks_per_s": stats.ticks / elapsed,
            "phase_ms": phase_ms, "zenoh_rtt_ms_median": rtt_ms,
            "round_trips_per_phase": phase_ms / rtt_ms}


def ack_barrier(n: int, ticks: int) -> dict:
    """The lockstep `Master` with workers that ack each clock message bare (no `NodeShell`):
    with `bare_barrier` and `raw_barrier`, it splits the protocol's cost between the
    master's side and the participants' side."""
    prefix = f"bench/ack{n}"
    with router(prefix) as (bus, port, keys):
        names = [f"ack{i}" for i in range(n)]
        master = Master(bus, keys, {nm: frozenset({Phase.SENSE}) for nm in names},
                        dt_s=0.1, ticks=ticks, mode=Mode.LOCKSTEP, ack_timeout_s=10.0)
        procs = [spawn("ack", nm, prefix, port) for nm in names]
        missing = master.wait_joined(60.0, lambda: None)
        if missing:
            raise RuntimeError(f"did not join: {missing}")
        t0 = time.perf_counter()
        stats = master.run()
        elapsed = time.perf_counter() - t0
        master.send_stop(stats.ticks)
        for p in procs:
            p.wait(10)
    return {"participants": n, "ticks": stats.ticks, "phase_ms": 1e3 * elapsed / stats.phases}


def raw_barrier(n: int, ticks: int) -> dict:
    """The floor: n workers that answer each clock put with one 200-byte put."""
    prefix = f"bench/raw{n}"
    with router(prefix) as (bus, port, keys):
        cv = threading.Condition()
        answers = [0]
        alive: set[str] = set()

        def on_answer(_k, _p, _a):
            with cv:
                answers[0] += 1
                if answers[0] >= n:
                    cv.notify_all()

        def on_alive(key, up):
            with cv:
                (alive.add if up else alive.discard)(key)
                cv.notify_all()

        bus.subscribe(f"{prefix}/raw/*", on_answer)
        bus.subscribe_liveliness(keys.alive_all, on_alive)
        clock = bus.publisher(f"{prefix}/rawclock")
        procs = [spawn("raw", f"raw{i}", prefix, port) for i in range(n)]
        with cv:
            if not cv.wait_for(lambda: len(alive) >= n, 60):
                raise RuntimeError(f"raw workers did not join: {len(alive)} of {n}")
        t0 = time.perf_counter()
        for tick in range(ticks):
            with cv:
                answers[0] = 0
                clock.put(tick.to_bytes(4, "little"))
                if not cv.wait_for(lambda: answers[0] >= n, 10):
                    raise RuntimeError(f"raw barrier: tick {tick} incomplete")
        elapsed = time.perf_counter() - t0
        clock.put(b"end")
        for p in procs:
            p.wait(10)
    return {"participants": n, "ticks": ticks, "ticks_per_s": ticks / elapsed,
            "phase_ms": 1e3 * elapsed / ticks}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,4,16,32")
    parser.add_argument("--duration-s", type=float, default=30.0)
    parser.add_argument("--barrier-ticks", type=int, default=1000)
    parser.add_argument("--barrier-n", type=int, help="idle participants (default: largest N)")
    parser.add_argument("--companions", action="store_true",
                        help="also run one companion per vehicle and the channel")
    parser.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker(args.worker)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    rows = []
    print(f"{'N':>3} {'sim_s':>6} {'wall_s':>7} {'RTF':>6} {'veh-ticks/s':>12} "
          f"{'startup_s':>9} {'phase_ms':>8} {'step_us':>8} {'cpu_us':>8}")
    print("    (step_us: wall time in a vehicle's step; cpu_us: a vehicle process's CPU per "
          "tick, all threads; both from the nodes' logs)")
    for n in sizes:
        scn = parse_scenario(swarm(n, args.duration_s, args.companions), f"<bench {n}>")
        with tempfile.TemporaryDirectory() as tmp:
            res = launch(scn, Path(tmp) / "run", show_progress=False)
            cpu = node_cpu(Path(tmp) / "run" / "logs")
        m = res.metrics
        row = {"vehicles": n, "sim_s": m["sim_s"], "wall_s": m["wall_s"],
               "real_time_factor": m["real_time_factor"],
               "vehicle_ticks_per_s": n * m["ticks"] / m["wall_s"],
               "startup_s": m["startup_s"], "phase_ms": m["barrier"]["mean_phase_ms"],
               "vehicle_step_us": 1e6 * cpu["step_s"] / cpu["steps"],
               "vehicle_cpu_us_per_tick": 1e6 * cpu["cpu_s"] / cpu["steps"],
               "lost": res.lost}
        rows.append(row)
        print(f"{n:>3} {row['sim_s']:>6.1f} {row['wall_s']:>7.2f} {row['real_time_factor']:>6.1f} "
              f"{row['vehicle_ticks_per_s']:>12.0f} {row['startup_s']:>9.2f} "
              f"{row['phase_ms']:>8.2f} {row['vehicle_step_us']:>8.0f} "
              f"{row['vehicle_cpu_us_per_tick']:>8.0f}")
    barrier = bare_barrier(args.barrier_n or max(sizes), args.barrier_ticks)
    raw = raw_barrier(barrier["participants"], args.barrier_ticks)
    acks = ack_barrier(barrier["participants"], args.barrier_ticks)
    barrier["raw_zenoh_barrier"] = raw
    barrier["master_with_bare_acks"] = acks
    barrier["raw_barrier_round_trips"] = raw["phase_ms"] / barrier["zenoh_rtt_ms_median"]
    barrier["vs_raw_barrier"] = barrier["phase_ms"] / raw["phase_ms"]
    # what the lockstep protocol adds to the raw barrier, in round trips
    barrier["over_raw_round_trips"] = (barrier["phase_ms"] - raw["phase_ms"]) / \
        barrier["zenoh_rtt_ms_median"]
    print(f"bare barrier, {barrier['participants']} idle participants: "
          f"{barrier['ticks_per_s']:.0f} ticks/s, {barrier['phase_ms']:.3f} ms per phase; "
          f"Zenoh round trip (median) {barrier['zenoh_rtt_ms_median']:.3f} ms; "
          f"barrier = {barrier['round_trips_per_phase']:.2f} round trips per phase")
    print(f"raw Zenoh barrier, {raw['participants']} workers: {raw['ticks_per_s']:.0f} ticks/s, "
          f"{raw['phase_ms']:.3f} ms per phase = {barrier['raw_barrier_round_trips']:.2f} "
          f"round trips; the lockstep barrier costs {barrier['vs_raw_barrier']:.2f} x that, "
          f"{barrier['over_raw_round_trips']:.1f} round trips more")
    print(f"lockstep master with bare-ack workers (no NodeShell): {acks['phase_ms']:.3f} ms "
          f"per phase: the rest of the lockstep barrier's excess is the participants' shell")
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_lockstep.json").write_text(json.dumps(
        {"swarm": rows, "barrier": barrier}, indent=2) + "\n")
    print(f"wrote {out / 'bench_lockstep.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
