"""One follower's cooperative law (controllers.formation): the error it builds, the gains it
uses, the perturbation it injects, and which edges it counts as live."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from comms.scenario import load_scenario, parse_scenario
from controllers.cooperative import graphical_game, lqr_gain
from controllers.formation import (
    AgentState,
    DeliveryWindow,
    FollowerControl,
    designed_graph,
    gains,
    live_graph,
    loop_margins,
    sampled_plant,
    weights,
)
from controllers.sampled import sampled_game_gains, sampled_lqr_gain


def scenario(**coop):
    """Leader 1, followers 2 (hears 1) and 3 (hears 1 and 2); GPS reports every tick."""
    vehicles = [{"sysid": s, "mobility": {"model": "smooth_turn"}} for s in (1, 2, 3)]
    section = {"leader": 1, "accel_max_mps2": 100.0, "speed_max_mps": 100.0,
               "follower": [{"sysid": 2, "hears": [1], "offset": {"x_m": -10.0, "y_m": 5.0}},
                            {"sysid": 3, "hears": [1, 2], "offset": {"x_m": -20.0}}]}
    section.update(coop)
    return parse_scenario({"run": {"name": "f"}, "vehicle": vehicles,
                           "cooperative": section}, "<test>")


LEADER = AgentState(100.0, 50.0, 8.0, -1.0)


def in_place(sysid, scn, dx=0.0, dy=0.0, dvx=0.0, dvy=0.0):
    """An agent exactly at its offset from LEADER, moved by (dx, dy) and (dvx, dvy)."""
    f = scn.cooperative.follower(sysid)
    return AgentState(LEADER.x_m + f.offset.x_m + dx, LEADER.y_m + f.offset.y_m + dy,
                      LEADER.vx_mps + dvx, LEADER.vy_mps + dvy)


def test_lqr_design_gives_every_follower_the_riccati_gain_of_its_plant():
    scn = scenario(q_position=4.0, q_velocity=2.0, r=0.5)
    a, b, q, r = weights(scn.cooperative)
    assert np.array_equal(q, np.diag([4.0, 4.0, 2.0, 2.0])) and np.array_equal(r, 0.5 * np.eye(2))
    ad, bd = sampled_plant(0.1)
    k = sampled_lqr_gain(ad, bd, q, r, 0.1)
    assert all(np.array_equal(g, k) for g in gains(scn.cooperative, 0.1).values())
    cont = scenario(q_position=4.0, q_velocity=2.0, r=0.5, plant="continuous").cooperative
    k = lqr_gain(a, b, q, r)[0]
    assert all(np.array_equal(g, k) for g in gains(cont, 0.1).values())


def test_the_sampled_plant_is_the_velocity_setpoint_flown_over_the_step():
    ad, bd = sampled_plant(0.5)
    x, u = np.array([1.0, 2.0, 3.0, -4.0]), np.array([0.4, -2.0])
    v = x[2:] + u * 0.5  # the setpoint v + u dt, flown at once
    assert ad @ x + bd @ u == pytest.approx(np.concatenate([x[:2] + v * 0.5, v]), abs=1e-12)


def test_graphical_game_gains_follow_each_followers_in_degree():
    scn = scenario(design="graphical_game")
    a, b, q, r = weights(scn.cooperative)
    graph = designed_graph(scn.cooperative)
    assert graph.labels == (2, 3)
    assert graph.pinning.tolist() == [1.0, 1.0] and graph.adjacency.tolist() == [[0, 0], [1, 0]]
    ad, bd = sampled_plant(0.1)
    sampled = sampled_game_gains(graph, ad, bd, q, r, 0.1)
    got = gains(scn.cooperative, 0.1)
    assert np.array_equal(got[2], sampled[0]) and np.array_equal(got[3], sampled[1])
    assert not np.allclose(got[2], got[3])  # d_3 + g_3 = 2: a different Riccati equation
    design = graphical_game(graph, a, b, q, r)
    got = gains(scenario(design="graphical_game", plant="continuous").cooperative, 0.1)
    assert np.array_equal(got[2], design.gains[0]) and np.array_equal(got[3], design.gains[1])


def test_live_graph_pins_only_where_the_leaders_edge_is_up():
    coop = scenario().cooperative
    g = live_graph(coop, {(2, 3)})
    assert g.labels == (2, 3) and g.pinning.tolist() == [0.0, 0.0] and not g.spanning_tree()
    assert live_graph(coop, {(1, 2), (2, 3)}).spanning_tree()


def prime(ctl, reports, ticks=10):
    """Feed ``ticks`` ticks of reports with no neighbour states (u = 0 throughout)."""
    for _ in range(ticks):
        ctl.step(AgentState(0.0, 0.0, 0.0, 0.0), reports, {})


def test_in_formation_the_setpoint_is_the_own_velocity():
    scn = scenario()
    ctl = FollowerControl(scn, 3)
    prime(ctl, {1, 2})
    sp = ctl.step(in_place(3, scn), {1, 2}, {1: LEADER, 2: in_place(2, scn)})
    assert sp.used == (1, 2)
    assert (sp.vx_mps, sp.vy_mps) == pytest.approx((LEADER.vx_mps, LEADER.vy_mps), abs=1e-12)


def test_the_error_is_the_sum_over_live_neighbours_times_the_gain():
    scn = scenario()
    ctl = FollowerControl(scn, 3)
    prime(ctl, {1, 2})
    me = in_place(3, scn, dx=2.0, dvy=0.5)  # 2 m east and 0.5 m/s north of its place
    two = in_place(2, scn, dy=-1.0)
    sp = ctl.step(me, {1, 2}, {1: LEADER, 2: two})
    eps = np.array([-2.0, 0.0, 0.0, -0.5]) + np.array([-2.0, -1.0, 0.0, -0.5])
    u = ctl.k @ eps
    dt = scn.run.dt_s
    assert (sp.vx_mps, sp.vy_mps) == pytest.approx((me.vx_mps + u[0] * dt, me.vy_mps + u[1] * dt),
                                                   abs=1e-12)


def one_step_u(scn, sysid=2, me=None):
    ctl = FollowerControl(scn, sysid)
    prime(ctl, {1})
    me = me or in_place(sysid, scn, dx=3.0)
    sp = ctl.step(me, {1}, {1: LEADER})
    return np.array([sp.vx_mps - me.vx_mps, sp.vy_mps - me.vy_mps]) / scn.run.dt_s, ctl


def test_gain_and_phase_perturb_the_command_as_a_complex_factor():
    u, ctl = one_step_u(scenario())
    u_gain, _ = one_step_u(scenario(perturbation={"gain": 0.6}))
    assert u_gain == pytest.approx(0.6 * u, abs=1e-12)
    u_phase, _ = one_step_u(scenario(perturbation={"phase_deg": 90.0}))
    assert u_phase == pytest.approx([-u[1], u[0]], abs=1e-12)  # rotated +90 deg (CCW)
    u_both, _ = one_step_u(scenario(perturbation={"gain": 2.0, "phase_deg": -30.0}))
    z = 2.0 * np.exp(-1j * math.radians(30.0)) * complex(u[0], u[1])
    assert u_both == pytest.approx([z.real, z.imag], abs=1e-12)


def test_a_delay_holds_the_commands_back_by_whole_ticks():
    scn = scenario(perturbation={"delay_s": 0.3})
    ctl = FollowerControl(scn, 2)
    prime(ctl, {1})
    me = in_place(2, scn, dx=3.0)
    dv = []
    for _ in range(5):
        sp = ctl.step(me, {1}, {1: LEADER})
        dv.append(sp.vx_mps - me.vx_mps)
    assert dv[:3] == [0.0, 0.0, 0.0] and dv[3] == pytest.approx(dv[4]) and dv[3] < 0


def test_acceleration_and_speed_limits_keep_the_direction():
    far = {"dx": 300.0, "dy": -400.0, "dvx": 30.0, "dvy": -40.0}  # u far beyond 2 m/s^2
    u, _ = one_step_u(scenario(), me=in_place(2, scenario(), **far))
    for speed_max in (100.0, 7.0):  # the acceleration limit alone, then both
        scn = scenario(accel_max_mps2=2.0, speed_max_mps=speed_max)
        me = in_place(2, scn, **far)
        ctl = FollowerControl(scn, 2)
        prime(ctl, {1})
        sp = ctl.step(me, {1}, {1: LEADER})
        v = np.array([sp.vx_mps, sp.vy_mps])
        accel_only = np.array([me.vx_mps, me.vy_mps]) + u / np.linalg.norm(u) * 2.0 * 0.1
        if speed_max == 100.0:
            assert v == pytest.approx(accel_only, abs=1e-12)
        else:
            assert np.linalg.norm(accel_only) > 7.0
            assert v == pytest.approx(accel_only / np.linalg.norm(accel_only) * 7.0, abs=1e-12)


def test_out_of_place_the_position_error_asks_for_a_share_of_the_limit():
    """Far out and at the right velocity, the position term alone is clipped to
    position_share of the acceleration limit, pointing home; near, the law is linear."""
    scn = scenario(accel_max_mps2=4.0, position_share=0.5)
    share = 0.5
    for dx, dy in ((300.0, -400.0), (-5.0, 2.0), (-1.0, 0.5)):
        u, ctl = one_step_u(scn, me=in_place(2, scn, dx=dx, dy=dy))
        linear = ctl.k @ np.array([-dx, -dy, 0.0, 0.0])
        clipped = math.hypot(dx, dy) * ctl.k[0, 0] > share * 4.0
        assert clipped == (dx != -1.0)
        if clipped:
            assert np.linalg.norm(u) == pytest.approx(share * 4.0, rel=1e-12)
            home = -np.array([dx, dy]) / math.hypot(dx, dy)
            assert u / np.linalg.norm(u) == pytest.approx(home, abs=1e-12)
        else:
            assert u == pytest.approx(linear, abs=1e-12)


def test_an_edge_counts_while_its_reports_arrive_at_the_threshold_ratio():
    scn = scenario(delivery_threshold=0.5, window_s=1.0)  # 10 ticks; one report a tick due
    ctl = FollowerControl(scn, 3)
    far = in_place(3, scn, dx=5.0)
    neighbours = {1: LEADER, 2: in_place(2, scn)}
    for tick in range(10):
        ctl.step(far, {1} | ({2} if tick % 2 else set()), neighbours)  # 2: half of them
    assert ctl.live(1) and ctl.live(2)
    for tick in range(10):
        sp = ctl.step(far, {1} | ({2} if tick % 3 == 0 else set()), neighbours)
    assert ctl.live(1) and not ctl.live(2) and sp.used == (1,)
    for _ in range(10):
        sp = ctl.step(far, set(), neighbours)
    assert sp.used == () and (sp.vx_mps, sp.vy_mps) == (far.vx_mps, far.vy_mps)


def test_delivery_window_ratio():
    w = DeliveryWindow(3)
    assert w.ratio == 0.0
    for got, sent in ((1, 2), (0, 0), (2, 2), (1, 4)):
        w.add(got, sent)
    assert w.ratio == pytest.approx(3 / 6)  # the first tick left the window


def test_only_a_follower_has_a_control_law():
    with pytest.raises(ValueError, match="follower"):
        FollowerControl(load_scenario("formation5"), 1)


def test_a_neighbour_estimate_is_moved_on_along_its_turn():
    s = AgentState.from_estimate([10.0, -5.0, math.pi / 2, 8.0, 0.0], 0.1)
    assert (s.x_m, s.y_m, s.vx_mps, s.vy_mps) == pytest.approx((10.0, -4.2, 0.0, 8.0),
                                                               abs=1e-12)
    s = AgentState.from_estimate([0.0, 0.0, 0.0, 10.0, 0.5], 2 * math.pi)  # half a circle, r 20
    assert (s.x_m, s.y_m, s.vx_mps, s.vy_mps) == pytest.approx((0.0, 40.0, -10.0, 0.0),
                                                               abs=1e-9)
    assert s.accel == pytest.approx((0.0, -5.0), abs=1e-9)  # v^2 / r, towards the centre


def test_the_sampled_design_is_stable_at_every_step_the_continuous_one_not_at_one_second():
    """One follower per tree level, lambda = 1: the radius is the single sampled loop's of
    one axis, written out by hand."""
    scn = load_scenario("formation5")
    coop = scn.cooperative
    graph = designed_graph(coop)
    for plant in ("sampled", "continuous"):
        c = dataclasses.replace(coop, plant=plant)
        for dt in (0.1, 0.5, 1.0):
            k = gains(c, dt)[2]
            kp, kv = k[0, 0], k[0, 2]
            by_hand = np.array([[1 - kp * dt * dt, dt * (1 - kv * dt)], [-kp * dt, 1 - kv * dt]])
            m = loop_margins(c, graph, dt)
            assert m.radius == pytest.approx(np.abs(np.linalg.eigvals(by_hand)).max(), rel=1e-9)
            if plant == "sampled":
                assert m.radius < 1.0 and m.phase_margin_deg > 30.0
    cont = dataclasses.replace(coop, plant="continuous")
    assert loop_margins(cont, graph, 0.1).radius < 1.0 < loop_margins(cont, graph, 1.0).radius
    assert loop_margins(cont, graph, 1.0).phase_margin_deg is None


def test_in_the_leaders_frame_the_offsets_turn_with_its_heading_and_rate():
    """frame = "leader": in place means p_L + R(psi) c with the offset's velocity omega J
    R(psi) c; 2 takes the frame the leader shares over its estimate; 3 hears 2 (not the
    leader) and flies the frame 2 shared, moved on by its age."""
    scn = scenario(frame="leader", follower=[
        {"sysid": 2, "hears": [1], "offset": {"x_m": -10.0, "y_m": 5.0}},
        {"sysid": 3, "hears": [2], "offset": {"x_m": -20.0, "y_m": 10.0}}])
    psi, rate = math.radians(120.0), 0.2
    lead = AgentState(50.0, -20.0, 8.0 * math.cos(psi), 8.0 * math.sin(psi), rate)

    def placed(c, heading):
        cx, cy = math.cos(heading) * c[0] - math.sin(heading) * c[1], \
            math.sin(heading) * c[0] + math.cos(heading) * c[1]
        return AgentState(lead.x_m + cx, lead.y_m + cy, lead.vx_mps - rate * cy,
                          lead.vy_mps + rate * cx, rate)

    two = FollowerControl(scn, 2)
    prime(two, {1})
    me = placed((-10.0, 5.0), psi)
    sp = two.step(me, {1}, {1: lead})
    assert two.frame == pytest.approx((psi, rate), abs=1e-12)
    ff = two._feedforward([1], {1: lead})  # the turn's: omega J v_L - omega^2 R c_2
    assert (sp.vx_mps, sp.vy_mps) == pytest.approx(
        (me.vx_mps + ff[0] * 0.1, me.vy_mps + ff[1] * 0.1), abs=1e-12)
    shared_psi = psi + 0.05  # the leader's own heading, shared: taken over its estimate
    two.step(me, {1}, {1: lead}, {1: (shared_psi - rate * 0.1, rate, 0.1)})
    assert two.frame == pytest.approx((shared_psi, rate), abs=1e-12)
    three = FollowerControl(scn, 3)
    prime(three, {2})
    age = 0.1  # the frame 2 shared one tick ago: its heading moved on by rate * age
    sp = three.step(placed((-20.0, 10.0), psi), {2}, {2: placed((-10.0, 5.0), psi)},
                    {2: (psi - rate * age, rate, age)})
    assert three.frame == pytest.approx((psi, rate), abs=1e-12)
    world = FollowerControl(scenario(follower=[
        {"sysid": 2, "hears": [1], "offset": {"x_m": -10.0, "y_m": 5.0}},
        {"sysid": 3, "hears": [2], "offset": {"x_m": -20.0, "y_m": 10.0}}]), 3)
    prime(world, {2})
    # the same geometry read in the world frame is out of place: a command
    sp_world = world.step(placed((-20.0, 10.0), psi), {2}, {2: placed((-10.0, 5.0), psi)})
    assert math.hypot(sp_world.vx_mps - sp.vx_mps, sp_world.vy_mps - sp.vy_mps) > 0.1
