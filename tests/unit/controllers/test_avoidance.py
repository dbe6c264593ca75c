"""Sense-and-avoid decisions on hand-made geometries (docs/models.md section 7)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.geometry import torus_delta
from controllers.avoidance import FOLLOW, STEER, STOP, decide

RNG = np.random.default_rng(0)


def fleet(*xy):
    return np.array([xy], dtype=float)


def test_the_left_vehicle_acts_and_the_right_keeps_its_course():
    d = decide("stop", fleet((0.0, 0.0), (1.5, 0.0)), 2.0, None, RNG)
    assert d.action[0].tolist() == [STOP, FOLLOW]
    assert d.intruder[0].tolist() == [1, -1]


def test_nobody_acts_beyond_the_sensing_distance():
    d = decide("stop", fleet((0.0, 0.0), (2.01, 0.0)), 2.0, None, RNG)
    assert d.action[0].tolist() == [FOLLOW, FOLLOW]


def test_turn_flies_90_degrees_left_of_the_bearing_and_reverse_flies_away():
    pos = fleet((0.0, 0.0), (1.0, 1.0))  # intruder to the north-east: bearing 45 deg
    turn = decide("turn", pos, 2.0, None, RNG)
    rev = decide("reverse", pos, 2.0, None, RNG)
    assert turn.action[0].tolist() == [STEER, FOLLOW]
    assert turn.heading_rad[0, 0] == pytest.approx(math.radians(135.0))
    assert rev.heading_rad[0, 0] == pytest.approx(math.radians(-135.0))


def test_pairs_across_the_wrap_around_edge():
    # on a 100 m torus, x = 99 is 2 m to the LEFT of x = 1: the vehicle at 99 gives way
    d = decide("stop", fleet((1.0, 50.0), (99.0, 50.0)), 3.0, 100.0, RNG)
    assert d.action[0].tolist() == [FOLLOW, STOP]
    assert torus_delta(np.array([1.0]) - np.array([99.0]), 100.0)[0] == pytest.approx(2.0)
    # open airspace: the same positions are 98 m apart
    assert decide("stop", fleet((1.0, 50.0), (99.0, 50.0)), 3.0, None, RNG).action.sum() == 0


def test_exact_ties_are_broken_so_exactly_one_of_the_pair_moves():
    for seed in range(20):
        d = decide("stop", fleet((5.0, 0.0), (5.0, 1.0)), 2.0, None,
                   np.random.default_rng(seed))
        assert sorted(d.action[0].tolist()) == [FOLLOW, STOP]


def test_three_vehicle_cluster_each_reacts_to_its_nearest_intruder_on_the_right():
    pos = fleet((0.0, 0.0), (1.0, 0.0), (1.5, 0.5))
    d = decide("reverse", pos, 2.0, None, RNG)
    # 0 sees 1 (1.0 m) and 2 (1.58 m) on its right: reacts to 1; 1 sees 2 on its right;
    # 2 has nobody on its right and keeps its course
    assert d.intruder[0].tolist() == [1, 2, -1]
    assert math.cos(d.heading_rad[0, 0]) == pytest.approx(-1.0)  # due west (+-pi)
    assert d.heading_rad[0, 1] == pytest.approx(math.atan2(0.5, 0.5) - math.pi)


def test_fleets_are_independent_in_a_batch():
    pos = np.array([[(0.0, 0.0), (1.0, 0.0)], [(0.0, 0.0), (5.0, 0.0)]])
    d = decide("stop", pos, 2.0, None, RNG)
    assert d.action.tolist() == [[STOP, FOLLOW], [FOLLOW, FOLLOW]]


def test_unknown_protocol_is_an_error():
    with pytest.raises(ValueError, match="protocol"):
        decide("dodge", fleet((0, 0), (1, 0)), 2.0, None, RNG)
