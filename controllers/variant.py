"""Which implementation a companion runs: the batched one (compiled kernels, the default) or the
per-neighbour reference, from ``SWARMLINK_COMPANION`` (stdlib only, so the CLI can check it
before it starts anything).

``SWARMLINK_COMPANION=reference`` runs every companion of a run (in process, or the
launcher's nodes: they inherit it) with the reference code: the baseline of
``benchmarks/bench_fullstack.py``. The results agree (tested); only the cost differs.
"""

from __future__ import annotations

import os

IMPLEMENTATION_ENV = "SWARMLINK_COMPANION"
IMPLEMENTATIONS = ("batched", "reference")


def batched_by_default() -> bool:
    """True unless ``SWARMLINK_COMPANION=reference``; ValueError on any other value."""
    value = os.environ.get(IMPLEMENTATION_ENV, "batched")
    if value not in IMPLEMENTATIONS:
        raise ValueError(f"{IMPLEMENTATION_ENV}: expected one of {', '.join(IMPLEMENTATIONS)}, "
                         f"found {value!r} (in the environment)")
    return value == "batched"
