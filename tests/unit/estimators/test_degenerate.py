"""Values a model cannot take as a distribution: known exactly, handled exactly.

A straight-flying neighbour (curvature variance 0) or a fixed speed is a point
mass in the MPCM grid; a vehicle that signs with its heartbeat stream off still
reports refused frames. Each value goes through `swarmlink check` and a run.
"""

from __future__ import annotations

import pytest

from comms.scenario import load_scenario
from estimators.mpcm import Uniform, collocate
from estimators.neighbour import ManeuverPrior, maneuver_grid
from ground.cli.main import main
from ground.run.inprocess import InProcessRun

KEY = "ab" * 32


def test_a_known_curvature_is_a_point_mass_and_expectations_stay_exact():
    prior = ManeuverPrior(10.0, 15.0, 0.02, 0.0, 20.0)
    grid = maneuver_grid(prior)
    assert set(grid.points[:, 1]) == {0.02} and grid.weights.sum() == pytest.approx(1.0)
    speed_only = collocate([Uniform(10.0, 15.0)], [2])
    f = lambda a: a[:, 0] ** 3 * a[:, 1]  # noqa: E731 - cubic in v: exact with 2 points
    assert grid.expect(f).mean == pytest.approx(0.02 * speed_only.expect(
        lambda a: a[:, 0] ** 3).mean, rel=1e-12)
    assert grid.expect(f).mean == pytest.approx(0.02 * (15.0**4 - 10.0**4) / (4 * 5.0))


def test_a_fully_known_maneuver_is_one_point():
    grid = maneuver_grid(ManeuverPrior(12.0, 12.0, -0.01, 0.0, 20.0))
    assert grid.points.tolist() == [[12.0, -0.01]] and grid.weights.tolist() == [1.0]


@pytest.mark.parametrize("overrides", [
    ("vehicle.1.mobility.curvature_sigma_per_m=0",),
    ("vehicle.1.mobility.curvature_sigma_per_m=0", "vehicle.1.mobility.speed_min_mps=12",
     "vehicle.1.mobility.speed_max_mps=12"),
    (f"gcs.signing_key='{KEY}'", "telemetry.rates_hz.HEARTBEAT=0"),
])
def test_degenerate_values_pass_check_and_run(overrides):
    argv = ["check", "acda_pair"]
    for o in overrides:
        argv += ["--set", o]
    assert main(argv) == 0
    res = InProcessRun(load_scenario("acda_pair", ("run.duration_s=3",) + overrides)).run_all()
    assert res.exit_code == 0 and not res.metrics.get("crashed")
    assert res.metrics["estimation"]["2/1"]["mean_position_error_m"] < 3.0  # GPS sigma 1 m
