"""One swarm on one host against the same swarm split over two (issue 18): the extra hop.

Two network namespaces on this machine stand in for two hosts (`tests/netns.py`, root
only). A ring of N vehicles (default 64, vehicles only, recording off), lockstep, runs
(1) all in namespace A, then (2) with vehicles N/2+1..N on an agent in namespace B,
over mutual TLS through the launcher's router. Both have the same CPUs, so the ratio is
the cost of the hop: TLS over a veth pair instead of TCP on loopback, and the agent's
nodes reaching the router across it. Prints RTF and start-up of each and their ratio,
and checks that both wrote the same truth.csv.

    sudo .venv/bin/python benchmarks/bench_hosts.py [--vehicles 64] [--duration-s 20]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import tomli_w

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comms.scenario.generate import ring  # noqa: E402
from ground.live.certs import make_certs  # noqa: E402
from tests.helpers.netns import A_ADDR, NetnsUnavailable, two_hosts  # noqa: E402

SWARMLINK = str(Path(sys.executable).with_name("swarmlink"))


def scenario(tmp: Path, n: int, duration_s: float, certs: Path, split: bool,
             companions: bool) -> Path:
    raw = ring(n, duration_s=duration_s, name=f"ring{n}")
    raw["run"].update(record=False, ack_timeout_s=20.0)
    raw["onboard"] = {"companions": companions}
    if split:
        raw["bus"] = {"listen": [f"tls/{A_ADDR}:7447"],
                      "tls": {"ca": str(certs / "ca.pem"), "cert": str(certs / "router.pem"),
                              "key": str(certs / "router.key")}}
        raw["hosts"] = {"b": {"sysids": f"{n // 2 + 1}-{n}"}}
    path = tmp / f"ring{n}{'_split' if split else ''}.toml"
    path.write_text(tomli_w.dumps(raw))
    return path


def run(hosts, path: Path, out: Path, certs: Path, split: bool) -> dict:
    agent = None
    if split:
        agent = subprocess.Popen(hosts.exec(hosts.b, SWARMLINK, "agent", "--connect",
                                            f"tls/{A_ADDR}:7447", "--name", "b", "--certs",
                                            str(certs), "--logs", str(out.parent / "agent")),
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                 stdin=subprocess.DEVNULL)
    code = subprocess.run(hosts.exec(hosts.a, SWARMLINK, "run", str(path), "--out", str(out),
                                     "--quiet"), capture_output=True, text=True,
                          stdin=subprocess.DEVNULL, timeout=1800)
    if agent is not None:
        agent.wait(timeout=60)
    if code.returncode != 0:
        raise SystemExit(f"run failed ({code.returncode}): {code.stderr[-1500:]}")
    return json.loads((out / "metrics.json").read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--vehicles", type=int, default=64)
    parser.add_argument("--duration-s", type=float, default=20.0)
    parser.add_argument("--companions", action="store_true",
                        help="the full stack (a companion per vehicle and the channel; the "
                             "channel stays on the launcher's host)")
    args = parser.parse_args()
    try:
        with two_hosts() as hosts, tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            certs = tmp / "certs"
            make_certs(certs, [A_ADDR], ["b"])
            one = run(hosts, scenario(tmp, args.vehicles, args.duration_s, certs, False,
                                      args.companions), tmp / "one", certs, False)
            two = run(hosts, scenario(tmp, args.vehicles, args.duration_s, certs, True,
                                      args.companions), tmp / "two", certs, True)
            same = (tmp / "one" / "truth.csv").read_bytes() == \
                (tmp / "two" / "truth.csv").read_bytes()
    except NetnsUnavailable as exc:
        print(f"bench_hosts: skipped: {exc}")
        return 0
    n = args.vehicles
    stack = "with companions" if args.companions else "no companions"
    print(f"ring of {n} vehicles ({stack}, no recording), lockstep, "
          f"{args.duration_s:g} s sim; two network namespaces on this machine")
    for label, m in (("one host", one), (f"two hosts ({n // 2} on the agent, TLS)", two)):
        print(f"  {label:<34} RTF {m['real_time_factor']:6.2f}  start-up "
              f"{m['startup_s']:5.2f} s  mean phase {m['barrier']['mean_phase_ms']:.2f} ms")
    print(f"  ratio two/one: RTF {two['real_time_factor'] / one['real_time_factor']:.3f}; "
          f"truth.csv identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
