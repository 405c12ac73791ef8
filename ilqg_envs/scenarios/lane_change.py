"""Three cars changing lanes on a straight road: the authors' lane-change game as a scenario.

The world: three unicycle cars (state (p_x, p_y, theta, v), input (theta_dot, v_dot), joint state
car-major, n = 12), inputs held for dt = 0.2 s and stepped with one classical RK4 step
(:func:`~ilqg_envs.scenarios.intersection.rk4_step`), T = 49 steps, plus process noise.  The
authors' configuration: car 0 from (-3, -2) to (2, 2) and car 1 from (-3.1, 2) to (2, -2) swap the
outer lanes (y = -2 and y = 2) while car 2 drives straight along the middle lane from (-3, 0) to
(3, 0); their collision distance is 0.8 m.

The reference: the authors' published lane-change trajectory
(:func:`~ilqg_envs.scenarios.authors.authors_game`, ``"lane_change"``): an exact RK4 rollout of
their inputs (checked to 1e-12 at construction), so it is a trajectory of this world.

The LQ game (deviation coordinates dx_t = x_t - x_bar_t, du_t = u_t - u_bar_t): the authors'
costs (Q, 2 l, R in our convention, l projected onto the range of Q so that every stage cost is
bounded below; see ``docs/authors-games.md``) with

* ``linearisation="rk4"`` (default): A_t, B_t are *our* re-linearisation, the exact Jacobians of
  the RK4 step at (x_bar_t, u_bar_t) (:func:`~ilqg_envs.scenarios.intersection.rk4_jacobians`).
  The authors' A_t, B_t are the forward-Euler Jacobians I + dt df/dx, dt df/du, which do not
  linearise the RK4 model their own reference was rolled out with (they differ from the RK4
  Jacobians by up to 0.044 per entry): the game would then not be the linearisation of its world.
* ``linearisation="authors"``: their A_t, B_t as published.

Noise (our choice, as :func:`~ilqg_envs.scenarios.authors.authors_game`): x_0 ~ N(x_bar_0, Sigma0)
with Sigma0 = their initial covariance 0.1 I unless ``initial_std`` is given, and
w_t ~ N(0, ``noise_std``^2 I), ``noise_std`` = 0.01.

Every scenario built here is checked with
:func:`~ilqg_envs.scenarios.checks.check_bounded_below` at construction.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..core.game import AffineStrategy, LQGame
from ..core.nash import solve_nash
from ..errors import ConfigError, GameDimensionError
from .authors import DEFAULT_NOISE_STD, AuthorsGame, authors_game
from .base import ReferenceScenario
from .checks import check_bounded_below
from .intersection import NU, NX, IntersectionScenario, rk4_jacobians, rk4_step

__all__ = [
    "LaneChangeConfig",
    "LaneChangeScenario",
    "lane_change_scenario",
    "LINEARISATIONS",
    "LANE_CENTRES",
]

LINEARISATIONS = ("rk4", "authors")
#: Lane centre lines (m) of the road the renderer draws: three lanes of width 2 m.
LANE_CENTRES = (-2.0, 0.0, 2.0)
LANE_WIDTH = 2.0


@dataclass(frozen=True)
class LaneChangeConfig:
    """The lane-change scenario's choices (module docstring).

    Attributes:
        noise_std: process-noise standard deviation on every state (0.01).
        initial_std: None (Sigma0 = the authors' 0.1 I) or the standard deviation of every initial
            state coordinate.
        linearisation: ``"rk4"`` (default, ours) or ``"authors"``.
        dt: 0.2 s; collision_distance: 0.8 m (the authors'); starts, goals: theirs, (3, 4) each.
    """

    noise_std: float = DEFAULT_NOISE_STD
    initial_std: float | None = None
    linearisation: str = "rk4"
    dt: float = 0.2
    collision_distance: float = 0.8
    starts: tuple = field(default=(), compare=False)
    goals: tuple = field(default=(), compare=False)

    def __post_init__(self):
        if self.linearisation not in LINEARISATIONS:
            raise ConfigError(
                f"linearisation: expected one of {LINEARISATIONS}, found {self.linearisation!r}"
            )

    @property
    def n_cars(self) -> int:
        return 3


@dataclass(frozen=True, eq=False)
class LaneChangeScenario(ReferenceScenario):
    """The lane change: the game, its reference and world (a :class:`~ilqg_envs.scenarios.base.Scenario`).

    Attributes:
        config: the :class:`LaneChangeConfig`.
        game: the :class:`~ilqg_envs.core.game.LQGame` in deviation coordinates (T = 49, n = 12).
        reference_states: (T+1, 12) absolute reference, car-major (p_x, p_y, theta, v).
        reference_inputs: (T, 6) absolute reference inputs, car-major (theta_dot, v_dot).
        authors: the :class:`~ilqg_envs.scenarios.authors.AuthorsGame` it was built from.
    """

    config: LaneChangeConfig
    game: LQGame
    reference_states: np.ndarray
    reference_inputs: np.ndarray
    authors: AuthorsGame
    _nash: list = field(default_factory=list, repr=False)

    is_linear = False

    @property
    def dt(self) -> float:
        return self.config.dt

    @property
    def n_cars(self) -> int:
        return 3

    @property
    def reference_car_states(self) -> np.ndarray:
        """(T+1, 3, 4) view of :attr:`reference_states`."""
        return self.reference_states.reshape(self.T + 1, 3, NX)

    def nash_strategy(self) -> AffineStrategy:
        """The feedback Nash strategy of :attr:`game` (deviation coordinates), computed once."""
        if not self._nash:
            self._nash.append(solve_nash(self.game).strategy)
        return self._nash[0]

    #: Absolute car states x (..., 3, 4) or (..., 12) at time t -> deviation dx (..., 12).
    to_deviation = IntersectionScenario.to_deviation

    def nonlinear_step(self, t: int, x, u, rng: np.random.Generator | None = None) -> np.ndarray:
        """One RK4 step of the cars: x (..., 12), u (..., 6) absolute -> (..., 12); with ``rng`` the
        game's process noise N(0, W_t) is added."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        x1 = rk4_step(x.reshape(x.shape[:-1] + (3, NX)), u.reshape(u.shape[:-1] + (3, NU)), self.dt)
        return self._add_noise(t, x1.reshape(x.shape), rng)


def lane_change_scenario(
    noise_std: float = DEFAULT_NOISE_STD,
    initial_std: float | None = None,
    linearisation: str = "rk4",
) -> LaneChangeScenario:
    """Three cars changing lanes along the authors' reference (cached per argument set).

    Raises:
        ConfigError: a bad noise value or an unknown ``linearisation``.
    """
    for name, v, none_ok in (("noise_std", noise_std, False), ("initial_std", initial_std, True)):
        if v is None and none_ok:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            raise ConfigError(f"{name}: expected a finite number >= 0, found {v!r}")
    if linearisation not in LINEARISATIONS:
        raise ConfigError(
            f"linearisation: expected one of {LINEARISATIONS}, found {linearisation!r}"
        )
    return _build(
        float(noise_std), None if initial_std is None else float(initial_std), linearisation
    )


@functools.lru_cache(maxsize=16)
def _build(noise_std, initial_std, linearisation) -> LaneChangeScenario:
    ag = authors_game("lane_change", noise_std=noise_std, initial_std=initial_std, bounded=True)
    xs, us = ag.ref_states, ag.ref_inputs
    T = ag.T
    X, U = xs.reshape(T + 1, 3, NX), us.reshape(T, 3, NU)
    drift = np.abs(rk4_step(X[:-1], U, ag.dt) - X[1:]).max()
    if drift > 1e-9:
        raise GameDimensionError(
            f"lane_change: the authors' reference is not an RK4 trajectory (max residual {drift:.3g})"
        )
    game = ag.game
    if linearisation == "rk4":
        A_c, B_c = rk4_jacobians(X[:-1], U, ag.dt)  # (T, 3, 4, 4), (T, 3, 4, 2)
        A = np.zeros((T, 12, 12))
        Bs = [np.zeros((T, 12, NU)) for _ in range(3)]
        for i in range(3):
            s = slice(NX * i, NX * (i + 1))
            A[:, s, s] = A_c[:, i]
            Bs[i][:, s] = B_c[:, i]
        game = game.replace(dynamics=game.dynamics.replace(A=A, B=Bs))
    check_bounded_below(game)
    cfg = LaneChangeConfig(
        noise_std=noise_std,
        initial_std=initial_std,
        linearisation=linearisation,
        dt=ag.dt,
        collision_distance=ag.collision_distance,
        starts=tuple(map(tuple, ag.starts)),
        goals=tuple(map(tuple, ag.goals)),
    )
    return LaneChangeScenario(
        config=cfg, game=game, reference_states=xs, reference_inputs=us, authors=ag
    )
