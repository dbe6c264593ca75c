"""acda_network5 (docs/models.md 6.1), in process, one seed: the learning issue's
acceptance in miniature (`benchmarks/bench_learning.py` runs ten seeds of it). Every
antenna's learned shift within 5 deg of the truth and at least 90 % within 3, none on a
bound, G_max within 1 dB, the 95 % interval holding the truth on at least 90 %; every
link's pointing error from 10 s within 0.2 rad on at least 95 % of ticks and 0.08 rad on
average. Measured on seed 1: shifts within 1.2 deg, 14 of 14 intervals, pointing at most
0.18 rad at the 95th percentile and 0.05 rad on average."""

from __future__ import annotations

import dataclasses
import math

from comms.scenario import load_scenario
from comms.scenario.actions import SeriesExpect
from ground.start import open_run
from ground.studies.learning import true_side


def test_every_antenna_learns_its_shift_and_points_within_the_band():
    scn = load_scenario("acda_network5", ("run.seed=1",))
    end = scn.run.duration_s
    expect = tuple(SeriesExpect(f"links.{a}->{b}.pointing_error_rad", (10.0, end), "<", value,
                                stat) for a, b in scn.links()
                   for stat, value in (("abs_p95", 0.2), ("abs_mean", 0.08)))
    with open_run(dataclasses.replace(scn, expect=expect), None, "inprocess") as run:
        result = run.run_all()
    failed = [(o.expect, o.found) for o in result.outcomes if not o.passed]
    assert not failed, failed
    learning = result.metrics["learning"]
    assert len(learning) == 14
    errors, covered = [], 0
    for key, got in learning.items():
        gmax, _, shift = true_side(scn, int(key.split("/")[0]))
        err = -got["shift_deg"] - math.degrees(shift)  # the metric's shift is clockwise
        errors.append(abs(err))
        covered += got["shift_sd_deg"] is not None and abs(err) <= 1.96 * got["shift_sd_deg"]
        assert not got["at_bound"] and abs(got["gain_max_dbi"] - gmax) < 1.0, (key, got)
    assert max(errors) < 5.0 and sum(e <= 3.0 for e in errors) >= 0.9 * len(errors), errors
    assert covered >= 0.9 * len(errors), covered
