"""Channel benchmark: one computation of every directed link's RSSI and delivery odds.

For N = 8, 32, 64, 128 UAVs (all N (N - 1) directed links, one antenna per
peer) it times `comms.channel.Channel.evaluate` (vectorised RSSI, noise and
delivery probability of every link, from the link geometry arrays) against a
per-link Python loop of the same formulas from the same inputs, measured in
the same run, checks that both agree, and prints the speed-up. It also
prints the time to assemble the geometry arrays from per-vehicle truth
(``assembly_ms``: node overhead, proportional to the number of antennas) and a whole
`Channel.step` (``step_ms``: geometry, evaluation and every frame's delivery draw, three
frames per UAV a tick) and the channel node's framing of what each receiver gets
(``deliver_ms``, `comms.channel_wire.deliveries`: a LINK_RSSI per active link, the
delivered frames, the LINK_REMOTE_RSSI). ``--topology ring`` gives each UAV two
neighbours (2 N links) instead of all N - 1.
Results also go to ``benchmarks/results/bench_channel[_ring].json``.

    python benchmarks/bench_channel.py [--sizes 8,32,64,128] [--repeat 20] [--topology all]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.channel import Channel, VehicleTruth  # noqa: E402
from comms.channel_wire import deliveries  # noqa: E402
from comms.codec import Encoder  # noqa: E402
from comms.dialect import swarmlink as mav  # noqa: E402
from comms.scenario import parse_scenario  # noqa: E402


def scenario(n: int, rng: np.random.Generator, topology: str = "all"):
    vehicles = []
    ring = [(i, i % n + 1) for i in range(1, n + 1)]
    for i in range(n):
        sysid = i + 1
        peers = [p for p in range(1, n + 1) if p != sysid] if topology == "all" else \
            sorted({b for a, b in ring if a == sysid} | {a for a, b in ring if b == sysid})
        vehicles.append({
            "sysid": sysid,
            "start": {"x_m": float(rng.uniform(0, 2000)), "y_m": float(rng.uniform(0, 2000))},
            "antennas": [{"peer": p, "yaw_deg": 0.0} for p in peers],
            "environment": {"gain_max_dbi": 12.0, "gain_min_dbi": -11.0,
                            "shift_deg": float(rng.uniform(-20, 20))},
        })
    radio = {} if topology == "all" else {"topology": [list(p) for p in ring]}
    return parse_scenario({"run": {"name": f"ch{n}"}, "radio": radio, "vehicle": vehicles},
                          "<bench>")


def truths(scn, rng) -> dict[int, VehicleTruth]:
    out = {}
    for v in scn.vehicles:
        plates = {m.peer: float(rng.uniform(-math.pi, math.pi)) for m in v.antennas}
        out[v.sysid] = VehicleTruth(v.sysid, (v.start.x_m, v.start.y_m, v.start.alt_m), 0.0,
                                    plates)
    return out


def loop_channel(scn, tr: dict[int, VehicleTruth], noise: np.ndarray):
    """The same computation link by link, in plain Python."""
    radio, ant = scn.radio, scn.antenna
    lam = 299_792_458.0 / radio.frequency_hz
    n_el, da = ant.elements, ant.spacing_wavelengths

    def af(x):
        psi = 2 * math.pi * da * (math.cos(x) - 1) - math.pi / n_el
        return math.sin(n_el * psi / 2) / (n_el * math.sin(psi / 2))

    af0 = abs(af(0.0))
    env = {v.sysid: v.environment for v in scn.vehicles}

    def gain(delta, e):
        return e.gain_min_dbi + (e.gain_max_dbi - e.gain_min_dbi) * abs(af(delta)) / af0

    def wrap(a):
        return math.atan2(math.sin(a), math.cos(a))

    rssi, prob = [], []
    for k, (a, b) in enumerate(scn.links()):
        ta, tb = tr[a], tr[b]
        (xa, ya, za), (xb, yb, zb) = ta.xyz_m, tb.xyz_m
        d = max(math.sqrt((xb - xa) ** 2 + (yb - ya) ** 2 + (zb - za) ** 2), 0.01)
        g_t = gain(wrap(math.atan2(yb - ya, xb - xa) - math.radians(env[a].shift_deg)
                        - ta.plate_heading_rad[b]), env[a])
        g_r = gain(wrap(math.atan2(ya - yb, xa - xb) - math.radians(env[b].shift_deg)
                        - tb.plate_heading_rad[a]), env[b])
        z = (radio.tx_power_dbm + 20 * math.log10(lam) - 20 * math.log10(4 * math.pi)
             - 20 * math.log10(d) + g_t + g_r + noise[k])
        m = z - radio.sensitivity_dbm
        p = 0.0 if m < 0 else 1 / (1 + math.exp(-(m - radio.per_midpoint_db) / radio.per_slope_db))
        rssi.append(z)
        prob.append(p)
    return np.array(rssi), np.array(prob)


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="8,32,64,128")
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--topology", choices=("all", "ring"), default="all")
    args = parser.parse_args()
    rows = []
    print(f"{'N':>4} {'links':>6} {'vector_ms':>10} {'loop_ms':>9} {'speed-up':>9} "
          f"{'max_diff_db':>11} {'assembly_ms':>11} {'end_to_end':>10} {'step_ms':>8} "
          f"{'deliver_ms':>10}")
    for n in (int(s) for s in args.sizes.split(",")):
        rng = np.random.default_rng(n)
        scn = scenario(n, rng, args.topology)
        ch = Channel(scn)
        tr = truths(scn, rng)

        pos, heading, _active = ch.geometry(tr)

        rssi_v, _mean, _err, p_v = ch.evaluate(pos, heading, np.random.default_rng(0))
        stream = np.random.default_rng(1)

        def vector(ch=ch, pos=pos, heading=heading, stream=stream):
            return ch.evaluate(pos, heading, stream)

        t_geo = best_of(lambda ch=ch, tr=tr: ch.geometry(tr), args.repeat)
        noise = np.random.default_rng(0).standard_normal(ch.n) * scn.radio.noise_sigma_db
        rssi_l, p_l = loop_channel(scn, tr, noise)
        diff = float(np.max(np.abs(rssi_v - rssi_l)))
        assert diff < 1e-9 and np.allclose(p_v, p_l, atol=1e-12), "vector and loop disagree"
        t_vec = best_of(vector, args.repeat)
        t_loop = best_of(lambda s=scn, t=tr, z=noise: loop_channel(s, t, z),
                         max(3, args.repeat // 5))
        frames = {s: 3 for s in scn.sysids}
        t_step = best_of(lambda ch=ch, tr=tr, f=frames, r=stream: ch.step(tr, f, r), args.repeat)
        table, masks = ch.step(tr, frames, stream)
        sent = {s: [bytes(60)] * 3 for s in scn.sysids}  # what a radio forwards, unread
        enc = Encoder(255, mav.MAV_COMP_ID_TELEMETRY_RADIO)
        ids = {(v.sysid, m.peer): i + 1 for v in scn.vehicles for i, m in enumerate(v.antennas)}
        args_ = (table, sent, masks, ch.rev, ids, enc, 0.0, scn.sysids)
        t_deliver = best_of(lambda a=args_: deliveries(*a), max(3, args.repeat // 5))
        row = {"vehicles": n, "links": ch.n, "vector_ms": 1e3 * t_vec, "loop_ms": 1e3 * t_loop,
               "speedup": t_loop / t_vec, "max_abs_diff_db": diff,
               "assembly_ms": 1e3 * t_geo, "end_to_end_speedup": t_loop / (t_vec + t_geo),
               "step_ms": 1e3 * t_step, "deliver_ms": 1e3 * t_deliver,
               "topology": args.topology}
        rows.append(row)
        print(f"{n:>4} {ch.n:>6} {row['vector_ms']:>10.3f} {row['loop_ms']:>9.2f} "
              f"{row['speedup']:>9.1f} {diff:>11.1e} {row['assembly_ms']:>11.3f} "
              f"{row['end_to_end_speedup']:>10.1f} {row['step_ms']:>8.3f} "
              f"{row['deliver_ms']:>10.2f}")
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    name = "bench_channel.json" if args.topology == "all" else "bench_channel_ring.json"
    (out / name).write_text(json.dumps(rows, indent=2) + "\n")
    print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
