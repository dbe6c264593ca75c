"""The compiled policy iteration (`controllers.pointing_compiled.step_all`) against the reference
`PointingController.step`, step by step on the same controller states (issue 17).

Three antennas of one UAV at once, each with its own neighbour (a switching
smooth-turn belief, one whose intention prior is learned, a static one: a
different number of MPCM branches each), its own RSSI model (datasheet, and
learned with shifts of opposite sign), its own dither and altitude difference;
plates start up to 150 deg off, so slews, single changes and combined changes
all occur. Before every step the reference runs on a copy of each controller;
headings, kept policies and values agree to 1e-9 and the sweeps exactly (the
same loops on the same numbers; sums in a different order).
"""

from __future__ import annotations

import copy
import math

import numpy as np

from comms.angles import wrap_angle
from comms.radio import Pattern
from controllers.pointing import NeighbourBelief, OwnPath, PointingController
from controllers.pointing_compiled import step_all
from estimators.neighbour import ManeuverPrior
from estimators.rssi_model import RssiModel

TOL = 1e-9
DATASHEET = RssiModel(Pattern(8, 0.1), 20.0, 5.8e9, 13.0, -10.0, 0.0, 13.0, 3.0)
MODELS = (DATASHEET, DATASHEET.learned(11.5, -12.0, math.radians(12.0), 1.5),
          DATASHEET.learned(12.0, -9.0, math.radians(-17.0), 2.0))
PRIORS = (ManeuverPrior(10.0, 15.0, 0.0, 1e-4, 20.0), ManeuverPrior(11.0, 14.0, 0.001, 6e-5, 8.0),
          ManeuverPrior(0.0, 0.0, 0.0, 0.0, math.inf))


def test_the_compiled_iteration_is_the_reference_iteration():
    rng = np.random.default_rng(5)
    ctrls = [PointingController(0.1, math.radians(90.0)) for _ in range(3)]
    neighbours = [np.array([300.0, 100.0, 1.0, 12.0, 0.02]),
                  np.array([-200.0, 250.0, -2.0, 13.0, -0.03]),
                  np.array([50.0, -400.0, 0.0, 0.0, 0.0])]
    headings = [2.5, -1.0, 0.4]  # far off each neighbour
    own = np.array([0.0, 0.0, 0.3])
    sweeps_seen = set()
    for k in range(150):
        path = OwnPath((float(own[0]), float(own[1])), float(own[2]), 12.0, 0.04)
        beliefs = [NeighbourBelief(tuple(float(v) for v in nb), prior, lag_steps=1)
                   for nb, prior in zip(neighbours, PRIORS, strict=True)]
        dithers = [0.0, math.radians(8.0) * math.sin(0.3 * k), 0.0]
        dz = [0.0, 15.0, -30.0]
        reference = [copy.deepcopy(c) for c in ctrls]
        expected = [c.step(h, path, b, m, d, z) for c, h, b, m, d, z
                    in zip(reference, headings, beliefs, MODELS, dithers, dz, strict=True)]
        got = step_all(ctrls, headings, path, beliefs, MODELS, dithers, dz)
        for c, ref, a, b in zip(ctrls, reference, expected, got, strict=True):
            assert abs(wrap_angle(a - b)) <= TOL, k
            assert np.max(np.abs(c.policy - ref.policy)) <= TOL, k
            assert abs(c.value - ref.value) <= TOL, k
            assert (c.sweeps, c.dither) == (ref.sweeps, ref.dither), k
            sweeps_seen.add(c.sweeps)
        headings = got
        own += [12.0 * math.cos(own[2]) * 0.1, 12.0 * math.sin(own[2]) * 0.1, 0.004]
        for nb in neighbours:
            nb[:3] += [nb[3] * math.cos(nb[2]) * 0.1, nb[3] * math.sin(nb[2]) * 0.1,
                       nb[4] * 0.1 + rng.normal(0.0, 0.01)]
    assert {1, 2} <= sweeps_seen  # plans that stopped at once and plans that improved
