"""Two network namespaces joined by a veth pair: two "hosts" on one machine (root only).

Addresses inside the namespaces only, from 198.18.0.0/15 (the benchmarking range);
`two_hosts` deletes what it made, also when the body fails. Used by the several-hosts
integration test and `benchmarks/bench_hosts.py`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import uuid
from collections.abc import Iterator
from dataclasses import dataclass

A_ADDR, B_ADDR = "198.18.0.1", "198.18.0.2"


class NetnsUnavailable(RuntimeError):
    """Namespaces cannot be made here (not root, no iproute2, or the kernel refused)."""


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check,
                          stdin=subprocess.DEVNULL, timeout=30)


@dataclass(frozen=True)
class Hosts:
    a: str  # the launcher's namespace (A_ADDR)
    b: str  # the agent's (B_ADDR)
    b_dev: str  # B's end of the veth pair

    def exec(self, ns: str, *argv: str) -> list[str]:
        return ["ip", "netns", "exec", ns, *argv]


def kill_all(ns: str) -> None:
    for pid in ip("netns", "pids", ns, check=False).stdout.split():
        with contextlib.suppress(ProcessLookupError):
            os.kill(int(pid), 9)


@contextlib.contextmanager
def two_hosts() -> Iterator[Hosts]:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        raise NetnsUnavailable("network namespaces need root and iproute2 (`ip`)")
    tag = uuid.uuid4().hex[:6]
    a, b = f"sl-a-{tag}", f"sl-b-{tag}"
    try:
        ip("netns", "add", a)
        ip("netns", "add", b)
        ip("link", "add", f"va{tag}", "type", "veth", "peer", "name", f"vb{tag}")
        for ns, dev, addr in ((a, f"va{tag}", A_ADDR), (b, f"vb{tag}", B_ADDR)):
            ip("link", "set", dev, "netns", ns)
            ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            ip("-n", ns, "link", "set", dev, "up")
            ip("-n", ns, "link", "set", "lo", "up")
    except subprocess.CalledProcessError as exc:
        for ns in (a, b):
            ip("netns", "del", ns, check=False)
        raise NetnsUnavailable(f"could not make network namespaces: {exc.stderr.strip()}") \
            from None
    try:
        yield Hosts(a, b, f"vb{tag}")
    finally:
        for ns in (a, b):
            kill_all(ns)
            ip("netns", "del", ns, check=False)
