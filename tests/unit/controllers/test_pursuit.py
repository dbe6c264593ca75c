"""controllers.pursuit and the ``game`` app: the per-axis game of a [game] section, the
states a companion forms, and the policy it flies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.scenario import Dynamics, GameConfig, Pdf, RandomParameter, load_scenario
from controllers import game_expectation, pursuit
from controllers.apps import AppContext, AppError
from controllers.builtin_apps import GamePlayer

SWITCH = Dynamics(RandomParameter("switching", pdf=Pdf("uniform", (0.3, 0.9))))
CONST = Dynamics(RandomParameter("constant", value=0.5))


def test_the_axis_game_puts_switching_drags_in_its_parameters_and_constants_in_a0():
    cfg = GameConfig(pursuer=1, evader=2)
    g = pursuit.axis_game(cfg, SWITCH, CONST)
    assert len(g.parameters) == 1 and g.a[2, 2] == -0.5 and g.a[1, 1] == 0.0
    assert g.a_at(np.array([[0.7]]))[0][1, 1] == pytest.approx(-0.7)
    assert g.a[0].tolist() == [0.0, -1.0, 1.0]  # (p_E - p_P)' = v_E - v_P
    assert g.b[0][:, 0].tolist() == [0.0, 1.0, 0.0] and g.b[1][:, 0].tolist() == [0, 0, 1]
    both = pursuit.axis_game(cfg, SWITCH, SWITCH)
    assert len(both.parameters) == 2


def test_states_policy_and_clip():
    xe, xn = pursuit.axis_states((0.0, 1.0, 2.0, 3.0), (10.0, -4.0, -1.0, 0.5))
    assert xe.tolist() == [10.0, 2.0, -1.0] and xn.tolist() == [-5.0, 3.0, 0.5]
    cfg = GameConfig(pursuer=1, evader=2)
    pol = pursuit.learn_policy(cfg, SWITCH, SWITCH, pursuit.PURSUER, seed=3)
    assert pol.relative_error <= 1e-4 and pol.learned.converged
    k = pol.gain
    ax, ay = pol.accel(np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, 0.0]), 100.0)
    assert (ax, ay) == pytest.approx((-k[0] * 0.1, 0.0))
    assert ax > 0  # the evader is east: the pursuer accelerates east
    ax, ay = pol.accel(np.array([300.0, 0, 0]), np.array([400.0, 0, 0]), 5.0)
    assert math.hypot(ax, ay) == pytest.approx(5.0) and ay / ax == pytest.approx(4 / 3)
    evader = pursuit.learn_policy(cfg, SWITCH, SWITCH, pursuit.EVADER, seed=3)
    ex, _ = evader.accel(np.array([10.0, 0, 0]), np.array([0.0, 0, 0]), 100.0)
    assert ex > 0  # the evader east of the pursuer runs further east
    ref = game_expectation.expected_solution(pursuit.axis_game(cfg, SWITCH, SWITCH), cfg.horizon_s)
    assert np.abs(pol.reference.values[0] - ref.values[0]).max() <= 1e-9 * np.abs(
        ref.values[0]).max()  # 20 points per drag are as good as 40
    assert pursuit.from_upper(pursuit.upper(ref.values[0])) == pytest.approx(ref.values[0])


def test_the_game_app_is_only_for_the_players():
    scn = load_scenario("pursuit_pair")
    ctx = AppContext(1, scn.run.dt_s, scn, None, np.random.default_rng(0), {1: 2})
    app = GamePlayer(ctx)
    assert app.role == pursuit.PURSUER and app.opponent == 2
    with pytest.raises(AppError, match="expected the sysid of \\[game\\]'s pursuer or evader"):
        GamePlayer(AppContext(3, 0.1, scn, None, np.random.default_rng(0), {}))
