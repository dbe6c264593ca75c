"""Sensed traffic as one array computation, against the per-pair loop it replaced."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.traffic import sensed_pairs


def loop(xy, sense_m, box_m):
    out = []
    for r in range(len(xy)):
        for s in range(len(xy)):
            if s == r:
                continue
            dx, dy = xy[s][0] - xy[r][0], xy[s][1] - xy[r][1]
            if box_m is not None:
                dx, dy = math.remainder(dx, box_m), math.remainder(dy, box_m)
            if math.hypot(dx, dy) <= sense_m:
                out.append((r, s))
    return out


@pytest.mark.parametrize("box_m", [None, 100.0])
def test_sensed_pairs_match_the_loop_in_order(box_m):
    rng = np.random.default_rng(7)
    for n in (1, 2, 8, 40):
        xy = rng.uniform(0.0, 100.0, size=(n, 2))
        r, s = sensed_pairs(xy, 25.0, box_m)
        assert list(zip(r.tolist(), s.tolist(), strict=True)) == loop(xy.tolist(), 25.0, box_m)


def test_a_torus_senses_across_the_edge():
    xy = np.array([[1.0, 50.0], [99.0, 50.0]])
    assert sensed_pairs(xy, 5.0, None)[0].size == 0
    assert sensed_pairs(xy, 5.0, 100.0)[0].tolist() == [0, 1]
