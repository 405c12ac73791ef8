"""Per-agent reward callables, coverage distributions of transitions, and least-squares quadratic fits.

A reward callable of player i is ``r_i(x, u, x_next, t) -> (b,)`` called on a batch of b
transitions: x (b, n) = x_t, u (b, M) the *joint* input u_t (players stacked), x_next (b, n) =
x_{t+1}, t (b,) integer times in 0..T-1.  A :class:`QuadraticCosts` is the reward
r_i = -(x_{t+1}'Q^i_t x_{t+1} + l^i_t'x_{t+1} + u^i_t'R^i_t u^i_t) (eq. (2), array index t, no 1/2).

A coverage distribution is a set of full transitions (:class:`Coverage`: states (E, T+1, n),
joint inputs (E, T, M)); :func:`coverage_of` makes one from a :class:`Dataset`: its own
episodes when it observes full states and inputs over the whole horizon, else fresh episodes of
the true equilibrium on the nominal dynamics (``n_episodes`` = max(E, 100), seed = dataset seed +
1), i.e. samples of the same state-action distribution.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.evaluate import simulate
from ..core.game import QuadraticCosts, input_slices_of
from ..errors import GameDimensionError, InvalidGameError

__all__ = [
    "Coverage",
    "coverage_of",
    "quadratic_rewards",
    "as_rewards",
    "evaluate_rewards",
    "fit_quadratic",
]


@dataclass(frozen=True, eq=False)
class Coverage:
    """Transitions (x_t, u_t, x_{t+1}, t): states (E, T+1, n), joint inputs (E, T, M), input_dims."""

    states: np.ndarray
    inputs: np.ndarray
    input_dims: tuple

    def __post_init__(self):
        X, U = np.asarray(self.states, float), np.asarray(self.inputs, float)
        if X.ndim != 3 or U.ndim != 3 or U.shape[:2] != (X.shape[0], X.shape[1] - 1):
            raise GameDimensionError(
                f"coverage: expected states (E, T+1, n) and inputs (E, T, M), found {X.shape} and {U.shape}"
            )
        if sum(self.input_dims) != U.shape[2]:
            raise GameDimensionError(
                f"coverage: expected input sizes summing to M = {U.shape[2]}, found {self.input_dims}"
            )
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            raise InvalidGameError("coverage: expected finite states and inputs, found NaN or inf")
        object.__setattr__(self, "states", X)
        object.__setattr__(self, "inputs", U)
        object.__setattr__(self, "input_dims", tuple(int(m) for m in self.input_dims))

    @property
    def T(self) -> int:
        return self.inputs.shape[1]

    @property
    def n_states(self) -> int:
        return self.states.shape[2]

    def flat(self):
        """(x (E T, n), u (E T, M), x_next (E T, n), t (E T,)), time-major within each episode."""
        E, T = self.inputs.shape[:2]
        t = np.tile(np.arange(T), E)
        return (
            self.states[:, :-1].reshape(E * T, -1),
            self.inputs.reshape(E * T, -1),
            self.states[:, 1:].reshape(E * T, -1),
            t,
        )


def coverage_of(source, n_episodes: int | None = None, seed: int | None = None) -> Coverage:
    """A :class:`Coverage` from a :class:`Coverage` (returned as is) or a :class:`Dataset` (module docstring)."""
    from .datasets import Dataset

    if isinstance(source, Coverage):
        return source
    if not isinstance(source, Dataset):
        raise GameDimensionError(
            f"coverage: expected a Dataset or a Coverage, found {type(source).__name__}"
        )
    if source.full_state and n_episodes is None:
        return Coverage(source.observations, source.inputs, source.input_dims)
    E = max(source.n_episodes, 100) if n_episodes is None else int(n_episodes)
    roll = simulate(
        source.true_game(), source.true_strategy, E, seed=source.seed + 1 if seed is None else seed
    )
    return Coverage(roll.states, np.concatenate(roll.inputs, axis=2), source.input_dims)


def quadratic_rewards(costs: QuadraticCosts) -> list:
    """The N reward callables r_i = -(x'Q^i_t x' + l^i_t'x' + u^i'R^i_t u^i) of ``costs``."""
    slices = input_slices_of(costs.input_dims)

    def make(i):
        Q, l, R, s = costs.Q[i], costs.l[i], costs.R[i], slices[i]

        def reward(x, u, x_next, t):
            ui = u[:, s]
            if Q.shape[0] == 1:  # time-invariant costs without a fixed horizon
                t = np.zeros_like(t)
            return -(
                np.einsum("bn,bnk,bk->b", x_next, Q[t], x_next)
                + np.einsum("bn,bn->b", l[t], x_next)
                + np.einsum("bm,bmk,bk->b", ui, R[t], ui)
            )

        reward.__name__ = f"quadratic_reward_{i}"
        return reward

    return [make(i) for i in range(costs.n_players)]


def as_rewards(rewards, n_players: int, name: str = "rewards") -> list:
    """A :class:`QuadraticCosts` or a sequence of N callables -> list of N callables (validated)."""
    if isinstance(rewards, QuadraticCosts):
        if rewards.n_players != n_players:
            raise GameDimensionError(
                f"{name}: expected costs of {n_players} players, found {rewards.n_players}"
            )
        return quadratic_rewards(rewards)
    if callable(rewards) or not isinstance(rewards, Sequence):
        raise GameDimensionError(
            f"{name}: expected QuadraticCosts or a sequence of {n_players} reward callables, "
            f"found {type(rewards).__name__}"
        )
    items = list(rewards)
    if len(items) != n_players or not all(callable(r) for r in items):
        raise GameDimensionError(
            f"{name}: expected {n_players} reward callables r_i(x, u, x_next, t), found "
            f"{len(items)} items of types {[type(r).__name__ for r in items]}"
        )
    return items


def evaluate_rewards(rewards: list, x, u, x_next, t, name: str = "rewards") -> np.ndarray:
    """(N, b) rewards of a batch of transitions; each callable must return b finite numbers."""
    b = x.shape[0]
    out = np.empty((len(rewards), b))
    for i, r in enumerate(rewards):
        v = np.asarray(r(x, u, x_next, t), dtype=float)
        if v.shape != (b,):
            raise GameDimensionError(
                f"{name}[{i}]: expected the reward callable to return shape ({b},) for a batch of "
                f"{b} transitions, found {v.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise InvalidGameError(f"{name}[{i}]: expected finite rewards, found NaN or inf")
        out[i] = v
    return out


def _quad_features(z: np.ndarray) -> np.ndarray:
    iu = np.triu_indices(z.shape[1])
    scale = np.where(iu[0] == iu[1], 1.0, 2.0)  # z'Sz = sum_{j<=k} scale S_jk z_j z_k
    return z[:, iu[0]] * z[:, iu[1]] * scale


def _unpack_sym(v: np.ndarray, k: int) -> np.ndarray:
    S = np.zeros((k, k))
    S[np.triu_indices(k)] = v
    return S + np.triu(S, 1).T


def _project(S: np.ndarray, floor: float) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    return (V * np.maximum(w, floor)) @ V.T


def fit_quadratic(rewards, coverage: Coverage, input_dims) -> tuple[QuadraticCosts, np.ndarray]:
    """Least-squares quadratic costs closest to reward callables on a coverage distribution.

    Player i's reward is regressed on [x_{t+1} x_{t+1}' (upper), x_{t+1}, u^i u^i' (upper), one-hot(t)]
    (time-invariant Q, l, R; a free constant per t absorbs terms the cost class has no room for);
    the costs are minus the fitted weights, with Q projected onto Q >= 0 and R onto R >= 1e-8 max|R|
    (eigenvalue clipping).  Returns (:class:`QuadraticCosts` of horizon T, R^2 (N,) of the fits).
    """
    x, u, xn, t = coverage.flat()
    rw = evaluate_rewards(as_rewards(rewards, len(input_dims)), x, u, xn, t)
    slices = input_slices_of(input_dims)
    T, n = coverage.T, coverage.n_states
    onehot = np.eye(T)[t]
    Q, l, R, r2 = [], [], [], np.empty(len(input_dims))
    for i, s in enumerate(slices):
        m = s.stop - s.start
        Phi = np.hstack([_quad_features(xn), xn, _quad_features(u[:, s]), onehot])
        coef, *_ = np.linalg.lstsq(Phi, -rw[i], rcond=None)
        res = -rw[i] - Phi @ coef
        tot = np.sum((rw[i] - rw[i].mean()) ** 2)
        r2[i] = 1.0 - np.sum(res**2) / tot if tot > 0 else float(np.sum(res**2) == 0)
        nq = n * (n + 1) // 2
        Qi = _unpack_sym(coef[:nq], n)
        Ri = _unpack_sym(coef[nq + n : nq + n + m * (m + 1) // 2], m)
        Q.append(_project(Qi, 0.0))
        l.append(coef[nq : nq + n])
        R.append(_project(Ri, 1e-8 * max(np.abs(Ri).max(), 1e-12)))
    return QuadraticCosts(Q, l, R, horizon=T), r2
