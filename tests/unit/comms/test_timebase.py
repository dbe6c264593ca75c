"""Onboard durations in seconds, turned into ticks in one place: the same seconds at any dt."""

from __future__ import annotations

import math

import pytest

from comms.timebase import per_step, ticks_in
from controllers.pointing import PointingController
from controllers.rssi_learning import RssiLearner
from estimators.intention import IntentionEstimator
from estimators.neighbour import ManeuverPrior
from estimators.rssi_model import RssiModel
from tests.conftest import make_scenario


def test_conversions_are_exact_at_a_tenth_of_a_second():
    assert [ticks_in(d, 0.1) for d in (2.0, 0.3, 15.0, 4.0, 1.0)] == [20, 3, 150, 40, 10]
    assert per_step(0.9, 0.1, 0.1) == 0.9  # bit for bit: the built-ins keep their results
    assert ticks_in(0.01, 1.0) == 1 and ticks_in(0.0, 1.0, minimum=0) == 0


@pytest.mark.parametrize("dt_s", [0.05, 0.1, 0.2, 0.5, 1.0])
def test_windows_horizons_and_discounts_keep_their_seconds(dt_s):
    prior = ManeuverPrior(10.0, 15.0, 0.0, 1e-4, 20.0)
    intent = IntentionEstimator(prior, dt_s)
    assert intent.window * dt_s == pytest.approx(max(1.0, 2 * dt_s))
    learner = RssiLearner(RssiModel.datasheet(make_scenario()), dt_s)
    # 15 s, and at least 150 samples (the fit's precision is its sample count)
    assert learner.samples.maxlen * dt_s == pytest.approx(max(15.0, 150 * dt_s))
    assert learner.refit_every * dt_s == pytest.approx(max(1.0, dt_s))
    ctl = PointingController(dt_s, math.radians(90.0))
    assert ctl.horizon * dt_s == pytest.approx(1.0)
    # the discount over the horizon (one second) is the same at every step size
    assert ctl.discount ** ctl.horizon == pytest.approx(0.9 ** 10)
