"""The pursuit-evasion game of a scenario's ``[game]`` section (docs/models.md 9), per axis:
the plant, the state from what a companion knows, and the learned policy. Pure.

Each UAV flies v' = -K v + a (``[[vehicle]] dynamics``), the east and north axes alike and
apart, so one axis's game is the whole game's: with x = (p_E - p_P, v_P, v_E),

    x' = [[0, -1, 1], [0, -K_P, 0], [0, 0, -K_E]] x + [0, 1, 0]^T u + [0, 0, 1]^T d,

Q = diag(q_position, q_velocity, q_velocity), R = r, and the attenuation level gamma. A
drag that switches at random is a random parameter of the game (its pdf, as the scenario
declares it: the companions know the pdf, never the drawn value); a constant drag sits
in A_0. The pursuer flies u = -K_u x and the evader d = -K_d x on each axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comms.scenario import Dynamics, GameConfig
from controllers import game_expectation, games
from controllers.game_learning import Learned, learn, learned_gains
from controllers.game_spec import mpcm_input

PURSUER, EVADER = 0, 1  # the roles, as SWARM_GAME carries them
REFERENCE_POINTS = 20  # per drag, for the reference a companion reports beside its policy


def axis_game(cfg: GameConfig, pursuer: Dynamics, evader: Dynamics) -> games.Game:
    """One axis's zero-sum game (the module docstring)."""
    a = np.array([[0.0, -1.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    terms, params = [], []
    for index, dyn in ((1, pursuer), (2, evader)):
        drag = dyn.drag
        if drag.model == "constant":
            a[index, index] = -drag.value
        else:
            term = np.zeros((3, 3))
            term[index, index] = -1.0
            terms.append(term)
            params.append(mpcm_input(drag.pdf))
    q = np.diag([cfg.q_position, cfg.q_velocity, cfg.q_velocity])
    return games.zero_sum(a, [[0.0], [1.0], [0.0]], [[0.0], [0.0], [1.0]], q, [[cfg.r]],
                          cfg.gamma, a_terms=terms, parameters=params)


def axis_states(pursuer: tuple[float, float, float, float],
                evader: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """x per axis (east, north) from each player's (x, y, vx, vy)."""
    return (np.array([evader[0] - pursuer[0], pursuer[2], evader[2]]),
            np.array([evader[1] - pursuer[1], pursuer[3], evader[3]]))


@dataclass(frozen=True)
class Policy:
    """What a companion learned for its role, with the reference beside it."""

    role: int
    gain: np.ndarray  # (3,): this player's acceleration on an axis is -gain . x
    learned: Learned
    reference: game_expectation.Solution

    @property
    def relative_error(self) -> float:
        p, ref = self.learned.values[0], self.reference.values[0]
        return float(np.abs(p - ref).max() / np.abs(ref).max())

    def accel(self, x_east: np.ndarray, x_north: np.ndarray,
              limit: float) -> tuple[float, float]:
        """(east, north) acceleration, clipped in norm to ``limit`` as the vehicle would."""
        ax = -sum(float(k) * float(v) for k, v in zip(self.gain, x_east, strict=True))
        ay = -sum(float(k) * float(v) for k, v in zip(self.gain, x_north, strict=True))
        norm = math.hypot(ax, ay)
        if norm > limit:
            ax, ay = ax * limit / norm, ay * limit / norm
        return ax, ay


def learn_policy(cfg: GameConfig, pursuer: Dynamics, evader: Dynamics, role: int,
                 seed: int) -> Policy:
    """Learn the game by integral RL with the drags' expectation at ``cfg.points`` MPCM
    points each (`controllers.game_learning.learn`), and solve the expected-value reference
    (`controllers.game_expectation.expected_solution`, 20 points per drag)."""
    game = axis_game(cfg, pursuer, evader)
    learned = learn(game, cfg.horizon_s, points=cfg.points, seed=seed)
    reference = game_expectation.expected_solution(game, cfg.horizon_s, points=REFERENCE_POINTS)
    gain = learned_gains(game, learned)[role][0]
    return Policy(role, gain, learned, reference)


def upper(p: np.ndarray) -> list[float]:
    """The upper triangle of a 3 x 3 matrix, row by row (SWARM_GAME's layout)."""
    return [float(p[i, j]) for i in range(3) for j in range(i, 3)]


def from_upper(values) -> np.ndarray:
    p = np.zeros((3, 3))
    it = iter(values)
    for i in range(3):
        for j in range(i, 3):
            p[i, j] = p[j, i] = next(it)
    return p
