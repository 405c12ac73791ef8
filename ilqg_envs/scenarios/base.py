"""The scenario protocol: what every scenario of the suite offers, whatever its world.

A *scenario* is an LQ game together with the world it approximates.  The game's state and inputs
are deviations from a reference trajectory (x_bar_t, u_bar_t) of the world:

    dx_t = x_t - x_bar_t  (t = 0..T),      du_t = u_t - u_bar_t  (t = 0..T-1),

and the world's one-step map x_{t+1} = f_t(x_t, u_t) (+ noise) is what the game's dynamics
dx_{t+1} = A_t dx_t + sum_i B_t^i du_t^i (eq. (1)) linearise.  For a linear scenario (the paper's
Section IV.A game, random games) the reference is zero and f_t is the game's own dynamics.  See
``docs/scenarios.md``.

:class:`Scenario` is the structural protocol (a ``typing.Protocol``, checkable with
``isinstance``); :class:`ReferenceScenario` is a base class implementing the coordinate maps from
the reference arrays, so a scenario writes only its data and :meth:`~Scenario.nonlinear_step`;
:class:`LinearScenario` wraps any :class:`~ilqg_envs.core.game.LQGame` as a scenario.

Shapes: n = ``game.n_states``, M = sum_i m_i (inputs stacked player-major, as
``game.dynamics.input_slices``).  Every map accepts leading batch axes.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..core.game import AffineStrategy, LQGame
from ..errors import ConfigError, GameDimensionError

__all__ = ["Scenario", "ReferenceScenario", "LinearScenario", "is_scenario"]


@runtime_checkable
class Scenario(Protocol):
    """What the envs, wrappers and experiments use of a scenario.

    Attributes:
        game: the :class:`~ilqg_envs.core.game.LQGame` in deviation coordinates.
        reference_states: (T+1, n) absolute reference states x_bar_0..x_bar_T.
        reference_inputs: (T, M) absolute reference inputs u_bar_0..u_bar_{T-1}.
        is_linear: True when the world is the game's linear dynamics (then the reference is zero
            and every map below is the identity).
    """

    game: LQGame
    reference_states: np.ndarray
    reference_inputs: np.ndarray
    is_linear: bool

    def to_deviation(self, t: int, x) -> np.ndarray:
        """Absolute state(s) x (..., n) at time t -> game state dx (..., n)."""

    def to_absolute(self, t: int, dx) -> np.ndarray:
        """Game state(s) dx (..., n) at time t -> absolute state (..., n)."""

    def to_input_deviation(self, t: int, u) -> np.ndarray:
        """Absolute inputs u (..., M) at time t -> game inputs du (..., M)."""

    def to_absolute_inputs(self, t: int, du) -> np.ndarray:
        """Game inputs du (..., M) at time t -> absolute inputs (..., M)."""

    def absolute_inputs(self, strategy: AffineStrategy, t: int, x) -> np.ndarray:
        """Absolute inputs (..., M) of a game strategy at absolute state(s) x (..., n):
        u_t = u_bar_t - K_t dx_t - alpha_t."""

    def linearisation_point(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """(x (n,), u (M,)) at which A_t, B_t are the world's Jacobians (the reference unless the
        scenario re-centres its coordinates)."""

    def nonlinear_step(self, t: int, x, u, rng: np.random.Generator | None = None) -> np.ndarray:
        """The world: x_{t+1} (..., n) from absolute x_t (..., n) and absolute u_t (..., M); with
        ``rng``, the process noise w_t ~ N(0, W_t) of the game is added (drawn from ``rng``)."""


def is_scenario(obj) -> bool:
    """True when ``obj`` offers the :class:`Scenario` protocol (attributes and methods)."""
    return isinstance(obj, Scenario)


def _noise(game: LQGame, t: int, shape: tuple, rng: np.random.Generator) -> np.ndarray:
    """w_t ~ N(0, W_t) of shape (..., n) drawn from ``rng`` (zero when W_t = 0)."""
    W = game.dynamics.W[t]
    vals, vecs = np.linalg.eigh(W)
    L = vecs * np.sqrt(np.clip(vals, 0.0, None))
    return rng.standard_normal(shape) @ L.T


class ReferenceScenario:
    """Base class: the coordinate maps of :class:`Scenario` from ``reference_states`` (T+1, n)
    and ``reference_inputs`` (T, M).

    Subclasses provide ``game``, ``reference_states``, ``reference_inputs`` (attributes or
    properties) and :meth:`nonlinear_step`; they override :meth:`to_deviation` when a coordinate
    is an angle (the robots wrap heading differences).  ``is_linear`` is False unless set.
    """

    is_linear: bool = False

    # --- sizes ------------------------------------------------------------------------------
    @property
    def T(self) -> int:
        return self.game.T

    @property
    def n_states(self) -> int:
        return self.game.n_states

    # --- coordinates ------------------------------------------------------------------------
    def to_deviation(self, t: int, x) -> np.ndarray:
        return np.asarray(x, dtype=np.float64) - self.reference_states[t]

    def to_absolute(self, t: int, dx) -> np.ndarray:
        return np.asarray(dx, dtype=np.float64) + self.reference_states[t]

    def to_input_deviation(self, t: int, u) -> np.ndarray:
        return np.asarray(u, dtype=np.float64) - self.reference_inputs[t]

    def to_absolute_inputs(self, t: int, du) -> np.ndarray:
        return np.asarray(du, dtype=np.float64) + self.reference_inputs[t]

    def linearisation_point(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """(x (n,), u (M,)) at which the game's A_t, B_t are the world's Jacobians: the reference,
        unless a scenario re-centres its coordinates (the intersection)."""
        return self.reference_states[t], self.reference_inputs[min(t, self.T - 1)]

    def absolute_inputs(self, strategy: AffineStrategy, t: int, x) -> np.ndarray:
        dx = self.to_deviation(t, x)
        du = -(dx @ strategy.K_all[t].T) - strategy.alpha_all[t]
        return self.to_absolute_inputs(t, du)

    def nonlinear_step(self, t: int, x, u, rng: np.random.Generator | None = None) -> np.ndarray:
        raise NotImplementedError

    def _add_noise(self, t: int, x1: np.ndarray, rng) -> np.ndarray:
        if rng is None:
            return x1
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(
                f"rng: expected a numpy.random.Generator or None, found {type(rng).__name__}"
            )
        return x1 + _noise(self.game, t, x1.shape, rng)


class LinearScenario(ReferenceScenario):
    """A linear LQ game as a scenario: zero reference, identity coordinates, the world is eq. (1).

    Args:
        game: any :class:`~ilqg_envs.core.game.LQGame`.
    """

    is_linear = True

    def __init__(self, game: LQGame):
        if not isinstance(game, LQGame):
            raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
        self.game = game
        self.reference_states = np.zeros((game.T + 1, game.n_states))
        self.reference_inputs = np.zeros((game.T, sum(game.input_dims)))
        for a in (self.reference_states, self.reference_inputs):
            a.flags.writeable = False

    def nonlinear_step(self, t: int, x, u, rng: np.random.Generator | None = None) -> np.ndarray:
        """x_{t+1} = A_t x_t + B_t u_t (+ w_t): the game's own dynamics (eq. (1))."""
        d = self.game.dynamics
        x1 = (
            np.asarray(x, dtype=np.float64) @ d.A[t].T
            + np.asarray(u, dtype=np.float64) @ d.B_all[t].T
        )
        return self._add_noise(t, x1, rng)
