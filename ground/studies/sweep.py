"""Where a sweep's independent runs go: this process, a local process pool, or a Dask cluster.

`run_map(fn, items, jobs=..., scheduler=...)` returns ``[fn(x) for x in items]`` in
order, whichever executes them, so a batch is the same locally and on a cluster (each
run is seeded by its item, never by where or when it ran). With ``scheduler`` the runs
go to a Dask distributed scheduler (``tcp://HOST:PORT`` or ``tls://HOST:PORT``); its
workers must have swarmlink installed (``fn`` is sent by reference). A worker lost
mid-sweep costs only its runs in flight: the scheduler gives them to another worker
(Dask's ``distributed.scheduler.allowed-failures`` bounds how often). ``progress``
is called with (done, total) after each finished run.
"""

from __future__ import annotations

import multiprocessing
import re
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from ground.cli.inputs import BadInput

SCHEDULER = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.-]*):(\d{1,5})")
CONNECT_TIMEOUT_S = 15.0

Progress = Callable[[int, int], None]


def check_scheduler(address: str) -> str:
    m = SCHEDULER.fullmatch(address)
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise BadInput(f"--scheduler: expected a Dask scheduler address tcp://HOST:PORT or "
                       f"tls://HOST:PORT, found {address!r}")
    return address


def run_map(fn: Callable[[Any], Any], items: Sequence[Any], *, jobs: int = 1,
            scheduler: str | None = None, progress: Progress | None = None) -> list[Any]:
    """``[fn(x) for x in items]``, here, on ``jobs`` local processes, or on a cluster."""
    items = list(items)
    tick = progress or (lambda _done, _total: None)
    if scheduler is not None:
        return _on_cluster(fn, items, check_scheduler(scheduler), tick)
    if jobs <= 1 or len(items) <= 1:
        out = []
        for x in items:
            out.append(fn(x))
            tick(len(out), len(items))
        return out
    ctx = multiprocessing.get_context("spawn")
    results: dict[int, Any] = {}
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = {pool.submit(fn, x): k for k, x in enumerate(items)}
        for f in as_completed(futures):
            results[futures[f]] = f.result()
            tick(len(results), len(items))
    return [results[k] for k in range(len(items))]


def _on_cluster(fn, items: list, address: str, tick: Progress) -> list[Any]:
    from distributed import Client
    from distributed import as_completed as finished

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise BadInput(f"--scheduler: expected a Dask scheduler answering at {address}, "
                       f"found none within {CONNECT_TIMEOUT_S:g} s ({exc})") from None
    with client:
        # pure=False: two equal items are still two runs (and never cached across sweeps)
        futures = client.map(fn, items, pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        results: dict[int, Any] = {}
        for f in finished(futures):
            results[index[f.key]] = f.result()
            tick(len(results), len(items))
        return [results[k] for k in range(len(items))]


def stderr_progress(label: str) -> Progress:
    """A progress callback that prints ``label: done/total runs`` to stderr."""
    import sys

    def show(done: int, total: int) -> None:
        print(f"{label}: {done}/{total} runs done", file=sys.stderr, flush=True)
    return show
