"""CPU time per named stage of a node's step (thread CPU time), for its stop log and the
full-stack benchmark: where a companion's milliseconds go."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager


class Stages:
    def __init__(self) -> None:
        self.cpu_s: dict[str, float] = defaultdict(float)
        self.steps = 0

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t0 = time.thread_time()
        try:
            yield
        finally:
            self.cpu_s[name] += time.thread_time() - t0

    def summary(self) -> str:
        """``stage CPU per step: decode 0.120 ms, ...`` (the benchmark parses this line)."""
        n = max(self.steps, 1)
        return "stage CPU per step: " + ", ".join(
            f"{name} {total / n * 1e3:.3f} ms" for name, total in self.cpu_s.items())
