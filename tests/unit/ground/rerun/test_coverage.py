"""The recorder's own check of a recording: which ticks are missing, as ranges."""

from __future__ import annotations

import numpy as np

from ground.rerun.coverage import Coverage, ranges


def test_ranges_compress_runs():
    assert ranges(np.array([3, 4, 5, 7, 9, 10])) == "3-5, 7, 9-10"
    assert ranges(np.array([], dtype=int)) == ""


def test_gaps_of_vehicles_and_link_tables_up_to_the_stop():
    cov = Coverage((1, 2, 3), ticks=100, links=True)
    for t in range(60):
        cov.mark_links(t)
        for s in (1, 2, 3):
            if not (s == 2 and 20 <= t < 25):
                cov.mark_truth(s, t)
    assert cov.missing(60, set()) == ["vehicle 2's truth at ticks 20-24"]
    # stopped at tick 62: two ticks of everything are missing; a lost vehicle is not judged
    assert cov.missing(62, {"vehicle-2"}) == ["vehicle 1's truth at ticks 60-61",
                                              "vehicle 3's truth at ticks 60-61",
                                              "the link table at ticks 60-61"]
    assert cov.missing(62, {"vehicle-1", "vehicle-2", "vehicle-3", "comms"}) == []
    cov.mark_truth(9, 5)  # an unknown sysid or a tick past the end is ignored, not an error
    cov.mark_links(500)
    assert Coverage((1,), ticks=10, links=False).missing(0, set()) == []


def test_a_tick_is_had_once_every_vehicles_truth_and_its_link_table_are_in():
    cov = Coverage((1, 2), ticks=10, links=True)
    cov.mark_truth(1, 9)
    cov.mark_truth(2, 9)
    assert not cov.has_tick(9, set())  # the link table, on another key, is not in yet
    assert cov.has_tick(9, {"comms"})  # ... unless the channel is lost
    cov.mark_links(9)
    assert cov.has_tick(9, set())
    assert not cov.has_tick(8, set()) and cov.has_tick(8, {"vehicle-1", "vehicle-2", "comms"})
    assert Coverage((1,), ticks=10, links=False).has_tick(3, {"vehicle-1"})
