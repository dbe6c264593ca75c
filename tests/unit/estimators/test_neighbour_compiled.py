"""The compiled neighbour step (`estimators.neighbour_compiled.step_all`) against the reference
`NeighbourUkf.step`, step by step on the same filter states (issue 17).

Three filters at once, one per measurement mode (GPS, RSSI, fusion), on seeded
smooth-turn paths with dropped GPS fixes and RSSI samples, a learned RSSI model
on one of them, a learned (intention) prior from some step on, and a static
neighbour beside them. Before every step the reference runs on a copy of each
filter; both must agree to 1e-9 on the state, covariance, mode probabilities
and the bank (the same operations; LAPACK's Cholesky, inverse and determinant
in both, sums in a different order).
"""

from __future__ import annotations

import copy
import math

import numpy as np

from comms.radio import Pattern
from estimators.neighbour import ManeuverPrior, NeighbourUkf, RssiMeasurement
from estimators.neighbour_compiled import step_all
from estimators.rssi_model import RssiModel
from tests.helpers.paths import smooth_turn

TOL = 1e-9
PRIOR = ManeuverPrior(10.0, 15.0, 0.0, 0.01**2, 20.0)
LEARNED_PRIOR = ManeuverPrior(11.0, 14.0, 0.001, 0.008**2, 15.0)
MODEL = RssiModel(Pattern(4, 0.25), 20.0, 2.4e9, 9.0, -11.0, 0.0, 9.0, 3.2)
OBSERVER = (0.0, -150.0)


def _rssi(truth, model, rng) -> RssiMeasurement:
    boresight = math.atan2(truth[1] - OBSERVER[1], truth[0] - OBSERVER[0]) + 0.1
    z = float(model.predict(OBSERVER, boresight, truth[None, :2], 5.0)[0])
    return RssiMeasurement(z + rng.normal(0.0, 1.0), OBSERVER, boresight, 5.0)


def test_the_compiled_step_is_the_reference_step():
    steps = 300
    paths = [smooth_turn(seed=40 + i, steps=steps + 1) for i in range(3)]
    learned = MODEL.learned(8.2, -13.0, math.radians(12.0), 2.1)
    filters = [NeighbourUkf(tuple(p.truth[0]), PRIOR, 0.1, mode, 1.0, model)
               for p, mode, model in zip(paths, ("gps", "rssi", "fusion"),
                                         (None, MODEL, learned), strict=True)]
    filters.append(NeighbourUkf((50.0, 50.0, 0.3), ManeuverPrior(0.0, 0.0, 0.0, 0.0, math.inf),
                                0.1, "fusion", 1.0, MODEL))
    rng = np.random.default_rng(11)
    for k in range(steps):
        gps = [tuple(p.gps[k + 1]) if rng.random() > 0.2 else None for p in paths]
        gps.append((50.0 + rng.normal(), 50.0 + rng.normal()) if k % 3 else None)
        truths = [p.truth[k + 1] for p in paths] + [np.array([50.0, 50.0, 0.3])]
        rssi = [_rssi(t, f.rssi_model, rng) if f.rssi_model is not None and rng.random() > 0.3
                else None for t, f in zip(truths, filters, strict=True)]
        priors = [LEARNED_PRIOR if k > 150 and i == 0 else None for i in range(4)]
        reference = [copy.deepcopy(f) for f in filters]
        expected = [f.step(g, r, p) for f, g, r, p in zip(reference, gps, rssi, priors,
                                                        strict=True)]
        got = step_all(filters, gps, rssi, priors)
        for f, ref, a, b in zip(filters, reference, expected, got, strict=True):
            assert (a.used_gps, a.used_rssi) == (b.used_gps, b.used_rssi)
            for x, y in ((a.x, b.x), (a.P, b.P), (a.keep, b.keep), (ref.mu, f.mu),
                         (ref.means, f.means), (ref.covs, f.covs),
                         (a.switch_probability, b.switch_probability)):
                err = float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
                assert err <= TOL, (k, err)


def test_no_filters_is_no_work():
    assert step_all([], [], [], []) == []
