"""The Rerun recorder's column batches: packed strips and array times are the same data
rerun makes of the per-row lists they replace."""

from __future__ import annotations

import numpy as np
import rerun as rr

from ground.rerun_columns import packed, sim_time


def test_sim_times_round_as_reruns_own_conversion_of_float_seconds():
    ticks = list(range(0, 40_000, 7))
    for dt in (0.1, 0.05, 0.2, 1.0 / 3.0):
        ours = rr.TimeColumn("sim_time", duration=sim_time(ticks, dt)).times
        theirs = rr.TimeColumn("sim_time", duration=[t * dt for t in ticks]).times
        assert ours.equals(theirs), dt


def test_equal_strips_are_packed_into_one_array_of_the_same_data():
    rng = np.random.default_rng(2)
    strips = [rng.normal(size=(33, 3)) for _ in range(12)]
    block = packed(strips)
    assert isinstance(block, np.ndarray) and block.shape == (12, 33, 3)
    lengths = [2, 1, 3, 6]  # rows of 2, 1, 3 and 6 strips
    as_list = rr.LineStrips3D.columns(strips=strips).partition(lengths)
    as_block = rr.LineStrips3D.columns(strips=block).partition(lengths)
    for a, b in zip(as_list, as_block, strict=True):
        assert a.as_arrow_array().equals(b.as_arrow_array())


def test_strips_of_different_lengths_and_other_instances_stay_as_they_are():
    ragged = [np.zeros((4, 3)), np.zeros((5, 3))]
    assert packed(ragged) is ragged
    points = [(1.0, 2.0, 3.0), (4.0, 5.0, 6.0)]
    assert packed(points) is points
    assert packed([]) == []
