"""gps_denied_pair (docs/models.md 5.5), in process: through the 20 s denial the fusion
filter keeps the neighbour from RSSI where the GPS filter can only dead-reckon, and
mpcm_pi keeps its antennas on it; the 50-seed figures are benchmarks/bench_gps_denied.py's."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from comms.scenario import load_scenario
from ground.start import run_inprocess

SEEDS = (1, 2, 3)


def _denied_error(out) -> float:
    with (out / "estimates.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["observer"] != r["target"]
                and 30.0 <= float(r["t_s"]) < 50.0]
    return float(np.mean([float(r["position_error_m"]) for r in rows]))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for estimator in ("gps", "fusion"):
        for seed in SEEDS:
            d = tmp_path_factory.mktemp(f"{estimator}{seed}")
            scn = load_scenario("gps_denied_pair", (f'onboard.estimator="{estimator}"',),
                                seed=seed)
            out[estimator, seed] = run_inprocess(scn, d), _denied_error(d)
    return out


def test_fusion_keeps_the_neighbour_through_the_denial(runs):
    """Seeds 1-3, both UAVs' estimates of each other in the denial: fusion's mean error
    below 0.7 of gps's on every seed (measured 3.3 against 1.7 m over three seeds)."""
    for seed in SEEDS:
        assert runs["fusion", seed][1] < 0.7 * runs["gps", seed][1], seed


def test_mpcm_pi_keeps_pointing_through_the_denial(runs):
    """fusion with mpcm_pi: mean |pointing error| over the denied ticks under 0.1 rad on
    every link and seed (measured 0.065 on average over three seeds), no UAV lost."""
    for seed in SEEDS:
        metrics = runs["fusion", seed][0]
        for link in ("1->2", "2->1"):
            assert metrics["links"][link]["gps_denied"]["mean_abs_pointing_error_rad"] < 0.1
        assert all(o["passed"] for o in metrics["expectations"])
