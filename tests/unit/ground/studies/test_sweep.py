"""ground.studies.sweep: the same results in order here and on local processes; scheduler
addresses checked before anything connects."""

from __future__ import annotations

import pytest

from ground.cli.inputs import BadInput
from ground.studies.sweep import check_scheduler, run_map


def square(x: int) -> int:
    return x * x


def test_in_order_here_and_on_two_processes_with_progress():
    seen = []
    assert run_map(square, range(5), progress=lambda d, n: seen.append((d, n))) == [
        0, 1, 4, 9, 16]
    assert seen == [(1, 5), (2, 5), (3, 5), (4, 5), (5, 5)]
    assert run_map(square, range(5), jobs=2) == [0, 1, 4, 9, 16]


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", "tls://sched.example:443",
                                     "tcp://[::1]:8786"])
def test_scheduler_addresses_accepted(address):
    assert check_scheduler(address) == address


@pytest.mark.parametrize("address", ["127.0.0.1:8786", "tcp://host:0", "tcp://host:70000",
                                     "http://host:80", "tcp://-bad:1"])
def test_scheduler_addresses_refused_in_one_line(address):
    with pytest.raises(BadInput, match="expected a Dask scheduler address"):
        check_scheduler(address)
