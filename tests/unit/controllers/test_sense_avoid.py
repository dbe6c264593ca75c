"""Onboard sense-and-avoid: commands on transitions, and the loop through MAVLink in-process."""

from __future__ import annotations

import csv

import numpy as np

from controllers.sense_avoid import SenseAndAvoid
from ground.run.inprocess import InProcessRun
from tests.conftest import make_scenario

RNG = np.random.default_rng(0)


def test_stop_holds_once_and_resumes_when_the_intruder_is_gone():
    sa = SenseAndAvoid("stop", 10.0, 5.0, None)
    cmd, ev = sa.update((0.0, 0.0), {2: (5.0, 0.0)}, RNG)
    assert cmd.kind == "hold" and ev == "start" and sa.intruder == 2
    cmd, ev = sa.update((0.0, 0.0), {2: (6.0, 0.0)}, RNG)
    assert cmd is None and ev is None  # still holding: nothing new to say
    cmd, ev = sa.update((0.0, 0.0), {2: (20.0, 0.0)}, RNG)
    assert cmd.kind == "resume" and ev == "end"
    assert sa.update((0.0, 0.0), {}, RNG) == (None, None)


def test_reverse_sends_a_velocity_away_from_the_intruder_every_tick():
    sa = SenseAndAvoid("reverse", 10.0, 5.0, None)
    for _ in range(3):
        cmd, _ = sa.update((0.0, 0.0), {7: (-0.5, 5.0)}, RNG)  # intruder on the left...
    assert sa.intruder is None and cmd is None  # ...is not to the right: keep course
    cmd, _ = sa.update((0.0, 0.0), {7: (3.0, 0.0)}, RNG)
    assert cmd.kind == "velocity"
    assert np.allclose([cmd.vx_east_mps, cmd.vy_north_mps], [-5.0, 0.0])


def test_the_left_vehicle_holds_through_its_flight_controller_and_then_resumes(tmp_path):
    # two UAVs flying at each other along the x axis; UAV 1 is on the left and must yield
    scn = make_scenario(
        run={"duration_s": 25.0},
        onboard={"avoidance": "stop", "sense_m": 10.0, "collide_m": 1.0},
        gps={"sigma_m": 0.0},
        vehicle=[
            {"sysid": 1, "start": {"x_m": 0.0, "y_m": 0.0, "heading_deg": 90.0},
             "mobility": {"model": "smooth_turn", "speed_min_mps": 2.0, "speed_max_mps": 2.0,
                          "curvature_sigma_per_m": 0.0, "mean_hold_s": 1e6}},
            {"sysid": 2, "start": {"x_m": 30.0, "y_m": 2.0, "heading_deg": 270.0},
             "mobility": {"model": "smooth_turn", "speed_min_mps": 2.0, "speed_max_mps": 2.0,
                          "curvature_sigma_per_m": 0.0, "mean_hold_s": 1e6}},
        ])
    run = InProcessRun(scn, tmp_path)
    run.run_all()
    with (tmp_path / "truth.csv").open() as f:
        rows = list(csv.DictReader(f))
    modes = {s: [int(r["control_mode"]) for r in rows if int(r["sysid"]) == s] for s in (1, 2)}
    first_hold = {s: modes[s].index(1) for s in (1, 2)}
    # UAV 1 yields first (UAV 2 closes in on its right) while UAV 2 keeps flying; once UAV 2
    # has passed, it is the one on the left and yields in turn
    assert first_hold[1] < first_hold[2]
    assert set(modes[2][: first_hold[1] + 5]) == {0}
    assert modes[1][-1] == 0 and modes[2][-1] == 0  # apart again: both fly their intent
    for s in (1, 2):
        kinds = [e["kind"] for e in run.recorder.events if e.get("sysid") == s]
        assert kinds.count("avoidance_start") == kinds.count("avoidance_end") >= 1
    assert run.recorder.collision_ticks == 0
