"""The ground's view of a [game]: capture, distances and the cost, from truth."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from comms.scenario import load_scenario
from ground.record.game_monitor import GameMonitor


def body(x, y, speed, heading, ax=0.0, ay=0.0):
    return SimpleNamespace(x_m=x, y_m=y, speed_mps=speed, heading_rad=heading,
                           accel_east_mps2=ax, accel_north_mps2=ay)


def test_capture_distances_and_the_cost_of_each_step():
    scn = load_scenario("pursuit_pair")
    g, dt = scn.game, scn.run.dt_s
    mon = GameMonitor(scn)
    # tick 0: 30 m apart on the east axis, both at rest
    assert mon.step(0, {1: body(0, 0, 0, 0), 2: body(30, 0, 0, 0)}) == []
    # tick 1: the pursuer flew 3 m/s^2 east, the evader 1 m/s^2 north, over tick 0 -> 1
    assert mon.step(1, {1: body(10, 0, 3, 0, 3.0, 0.0), 2: body(30, 1, 1, math.pi / 2,
                                                                0.0, 1.0)}) == []
    stage0 = g.q_position * 30.0**2 + g.r * 9.0 - g.gamma**2 * 1.0
    assert mon.cost == pytest.approx(stage0 * dt)
    events = mon.step(2, {1: body(27, 0, 3, 0, 1.0, 0.0), 2: body(30, 1, 0, 0)})
    assert [e["kind"] for e in events] == ["capture"] and events[0]["t_s"] == 0.2
    cost_at_capture = mon.cost
    mon.step(3, {1: body(0, 0, 0, 0, 5.0, 5.0), 2: body(300, 0, 0, 0)})
    assert mon.cost == cost_at_capture  # the game ended at the capture
    m = mon.metrics()
    assert m["capture_time_s"] == 0.2 and m["cost_evader"] == -m["cost_pursuer"]
    assert m["miss_distance_m"] == pytest.approx(math.hypot(3, 1))
    assert m["final_distance_m"] == 300
    assert mon.step(4, {1: body(0, 0, 0, 0)}) == []  # a player without truth: nothing
