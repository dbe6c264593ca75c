"""A router of ours takes hundreds of nodes at once.

With Zenoh's shared-memory transport on, a router refused every session past about
351 ("No available SHM counters"), so a 240-UAV swarm at one process per node (482
nodes) never started. Five processes open 100 client sessions each, as fast as they
can, against one router of `comms.bus.zenoh_config`'s (with shared memory on, 358 of the
500 opened here; about 3 s).
"""

from __future__ import annotations

import multiprocessing

from comms.bus import BusConfig, ZenohBus, free_port

PROCESSES, SESSIONS = 5, 100


def open_clients(endpoint: str, n: int, out) -> None:
    opened, refused = [], 0
    for _ in range(n):
        try:
            bus = ZenohBus(BusConfig("t", mode="client", connect=(endpoint,)))
            bus.__enter__()
            opened.append(bus)
        except Exception:  # noqa: BLE001 - counted: the test is about how many open
            refused += 1
    out.put((len(opened), refused))
    for bus in opened:
        bus.close()


def test_a_router_takes_five_hundred_sessions():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ZenohBus(BusConfig("t", mode="router", listen=(endpoint,))):
        ctx = multiprocessing.get_context("spawn")  # no Zenoh session crosses a fork
        out = ctx.Queue()
        procs = [ctx.Process(target=open_clients, args=(endpoint, SESSIONS, out))
                 for _ in range(PROCESSES)]
        for p in procs:
            p.start()
        counts = [out.get(timeout=300) for _ in procs]
        for p in procs:
            p.join(timeout=60)
    assert sum(o for o, _ in counts) == PROCESSES * SESSIONS, counts
