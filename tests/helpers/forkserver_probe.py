"""A node module for the fork-server tests: ``main(argv)`` does what argv[0] says."""

from __future__ import annotations

import signal
import sys


def main(argv: list[str]) -> int:
    what = argv[0]
    print(f"probe {what}; zenoh imported before the fork: {'zenoh' in sys.modules}")
    if what == "exit":
        return int(argv[1])
    if what == "raise":
        raise RuntimeError("the probe failed on purpose")
    if what == "wait":  # until a signal ends it
        print("waiting", flush=True)
        signal.pause()
    if what == "zenoh":  # open a session after the fork and hear its own put
        from comms.bus import BusConfig, ZenohBus

        with ZenohBus(BusConfig("probe", listen=("tcp/127.0.0.1:0",))) as bus:
            q = bus.subscribe_queue("probe/x")
            bus.publisher("probe/x").put(b"hello")
            got = []
            while not got:  # local delivery is synchronous in practice; bounded by the test
                got = q.drain()
            print(f"heard {got[0][1].decode()}")
        return 0
    return 0
