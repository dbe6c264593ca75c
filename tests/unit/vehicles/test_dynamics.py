"""vehicles.dynamics: the vehicle whose velocity is a state under a randomly switching drag
(docs/models.md 9), its acceleration setpoints, and its truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from comms.codec import Encoder, decode
from comms.commands import ACCELERATION_ONLY, VELOCITY_ONLY
from comms.dialect import swarmlink as mav
from comms.random_streams import DYNAMICS, GPS, MOBILITY, stream
from comms.scenario import Dynamics, Pdf, RandomParameter, ScenarioError
from tests.conftest import make_scenario
from vehicles import dynamics, fc_wire, sim

SWITCHING = {"model": "switching", "pdf": {"uniform": [0.5, 1.5]}, "mean_hold_s": 2.0}


def scenario(drag=None, **dyn):
    vehicle = {"sysid": 1, "mobility": {"model": "hold"}}
    if drag is not None:
        vehicle["dynamics"] = {"drag": drag, **dyn}
    return make_scenario(vehicle=[vehicle], run={"dt_s": 0.1, "duration_s": 60.0})


def state(scn, seed=1):
    return sim.initial_state(scn, 1, sim.Streams(stream(seed, 1, MOBILITY),
                                                 stream(seed, 1, GPS), None,
                                                 stream(seed, 1, DYNAMICS)))


def streams(seed=1):
    return sim.Streams(stream(seed, 1, MOBILITY), stream(seed, 1, GPS), None,
                       stream(seed, 1, DYNAMICS))


def test_the_step_is_exact_for_a_held_drag_and_acceleration():
    for k in (0.0, 1e-12, 0.3, 2.0):
        x, y, v = dynamics.fly(1.0, -2.0, (3.0, -1.0), (0.5, 2.0), k, 0.7)

        def f(_t, z, k=k):
            return [z[2], z[3], -k * z[2] + 0.5, -k * z[3] + 2.0]
        ref = solve_ivp(f, (0, 0.7), [1.0, -2.0, 3.0, -1.0], rtol=1e-12, atol=1e-12).y[:, -1]
        assert (x, y, *v) == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_the_switching_drag_switches_at_its_rate_and_draws_from_its_pdf():
    """20000 steps of dt / mean_hold = 0.05: switches ~ Binomial(20000, 1 - e^-0.05), so
    within 4 standard deviations (4 sqrt(n p (1 - p)) ~ 120); the draws' mean within
    4 sigma / sqrt(switches) of the pdf's mean 1.0 (sigma = 1 / sqrt(12))."""
    cfg = Dynamics(RandomParameter("switching", pdf=Pdf("uniform", (0.5, 1.5)),
                                   mean_hold_s=2.0))
    rng = np.random.default_rng(3)
    s = dynamics.initial(cfg, rng)
    values = []
    for _ in range(20000):
        nxt = dynamics.step(cfg, s, rng, 0.1)
        if nxt.switches != s.switches:
            values.append(nxt.value_per_s)
        s = nxt
    p = 1 - math.exp(-0.05)
    assert abs(s.switches - 20000 * p) <= 4 * math.sqrt(20000 * p * (1 - p))
    assert all(0.5 <= v <= 1.5 for v in values)
    assert abs(np.mean(values) - 1.0) <= 4 / math.sqrt(12 * len(values))
    const = Dynamics(RandomParameter("constant", value=0.7))
    c = dynamics.initial(const, rng)
    assert [dynamics.step(const, c, rng, 0.1) for _ in range(5)] == [c] * 5


def test_a_dynamics_vehicle_flies_acceleration_setpoints_and_reports_its_truth():
    scn = scenario(SWITCHING, accel_max_mps2=4.0)
    st, sm = state(scn), streams()
    st = sim.advance(scn, st, sm)  # tick 1: at rest, holding
    k = st.flight.drag.value_per_s
    ask = mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, ACCELERATION_ONLY, 0, 0, 0, 0, 0, 0,
        2.0, 1.0, 0, 0, 0)  # NED: 2 north, 1 east
    st = sim.refresh(fc_wire.handle(scn, st, [ask]).state)
    assert st.control_mode == sim.MODE_VELOCITY
    before = st
    st = sim.advance(scn, st, sm)
    x, y, v = dynamics.fly(before.pose.x_m, before.pose.y_m,
                           (before.flight.vx_mps, before.flight.vy_mps), (1.0, 2.0), k, 0.1)
    assert (st.pose.x_m, st.pose.y_m, st.flight.vx_mps, st.flight.vy_mps) == (x, y, *v)
    assert st.pose.heading_rad == pytest.approx(math.atan2(v[1], v[0]))
    assert (st.nav.vx_mps, st.nav.vy_mps) == v  # the nav solution's velocity is the state's
    truth, *_ = decode(fc_wire.truth(st, Encoder(1, 1)))
    assert (truth.drag_per_s, truth.accel_east_mps2, truth.accel_north_mps2) == (k, 1.0, 2.0)
    assert truth.speed_mps == pytest.approx(math.hypot(*v))
    # an acceleration beyond accel_max is flown clipped, in its direction
    big = mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, ACCELERATION_ONLY, 0, 0, 0, 0, 0, 0, 0.0, 30.0, 0, 0,
        0)
    st = sim.advance(scn, sim.refresh(fc_wire.handle(scn, st, [big]).state), sm)
    assert st.flight.accel == pytest.approx((4.0, 0.0))
    # the setpoint expires: the mobility intent (hold) resumes, braking toward rest
    for _ in range(40):
        st = sim.refresh(st)
        st = sim.advance(scn, st, sm)
    assert st.accel is None and st.control_mode == sim.MODE_MOBILITY
    assert math.hypot(st.flight.vx_mps, st.flight.vy_mps) < 0.2


def test_the_velocity_hold_reaches_a_commanded_velocity_at_the_nominal_drag():
    scn = scenario({"model": "constant", "value": 0.8}, track_s=0.5)
    st, sm = state(scn), streams()
    ask = mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, 0, 0, 0, 3.0, -2.0, 0, 0, 0, 0, 0, 0)
    for _ in range(100):
        st = sim.advance(scn, sim.refresh(fc_wire.handle(scn, st, [ask]).state), sm)
    assert (st.flight.vx_mps, st.flight.vy_mps) == pytest.approx((-2.0, 3.0), abs=1e-3)


def test_a_kinematic_vehicle_refuses_acceleration_and_its_truth_bytes_are_unchanged():
    scn = scenario()
    st = state(scn)
    ask = mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, ACCELERATION_ONLY, 0, 0, 0, 0, 0, 0, 1.0, 1.0, 0, 0, 0)
    res = fc_wire.handle(scn, st, [ask])
    assert res.state is st
    assert [r.text for r in res.replies] == ["acceleration setpoints need dynamics"]
    assert st.flight is None
    frame = fc_wire.truth(st, Encoder(1, 1))
    # MAVLink 2 trims the zero extension fields: the payload is at most the base message's
    base = 8 + 6 * 8 + 4
    assert frame[1] <= base


def test_bad_dynamics_are_refused_with_their_path():
    with pytest.raises(ScenarioError) as err:
        scenario({"model": "switching", "pdf": {"normal": [0.3, 0.2]}})
    assert "vehicle[0].dynamics.drag.pdf: expected values >= 0" in "\n".join(err.value.errors)
    with pytest.raises(ScenarioError) as err:
        scenario({"model": "switching", "pdf": {"uniform": [2.0, 1.0]}})
    assert "vehicle[0].dynamics.drag.pdf.uniform: expected [low, high] with low < high" \
        in "\n".join(err.value.errors)
    with pytest.raises(ScenarioError) as err:
        scenario({"model": "switching", "pdf": {"beta": [1, 2]}})
    assert "vehicle[0].dynamics.drag.pdf: expected one of" in "\n".join(err.value.errors)
    with pytest.raises(ScenarioError) as err:
        scenario({"model": "switching"})
    assert "vehicle[0].dynamics.drag.pdf: expected a value" in "\n".join(err.value.errors)
