"""The LQG game model: dynamics, costs, shared constraints, affine strategies.

Conventions (used everywhere in ilqg-envs; the paper's eq. (1)-(3)):

* Time.  States x_0..x_T, inputs u_0..u_{T-1}.  ``A[t]``, ``B[i][t]``, ``W[t]`` for
  t = 0..T-1 map x_t to x_{t+1} = A_t x_t + sum_i B_t^i u_t^i + w_t, w_t ~ N(0, W_t),
  x_0 ~ N(mu0, Sigma0).
* Costs, eq. (2), with **no 1/2 factors**::

      J^i = E sum_{k=0}^{T-1} ( x_{k+1}' Q^i_{k+1} x_{k+1} + l^i_{k+1}' x_{k+1} + u_k^i' R_k^i u_k^i )

  stored as ``Q[i][k]`` (shape (T, n, n)) and ``l[i][k]`` (shape (T, n)) weighting
  x_{k+1}, i.e. array index k is the paper's Q_{k+1}; and ``R[i][k]`` (shape
  (T, m_i, m_i)) weighting u_k.  There is no cost on x_0.  Libraries that use
  1/2 x'Qx + l'x + 1/2 u'Ru (e.g. iLQGames) describe the same game as ours with
  (Q, 2 l, R).
* Policy: u_t^i = -K_t^i x_t - alpha_t^i (note the minus signs), ``K[i]`` (T, m_i, n),
  ``alpha[i]`` (T, m_i).
* Shared constraints on the expected state: sum_k C[o, k] @ E[x_{k+1}] + d[o] <= 0
  for every row o, with ``C`` (O, T, n) and ``d`` (O,); one dual lambda (O,) >= 0
  shared by all players.

All objects are frozen dataclasses holding read-only float64 arrays, validated
once at construction.  Time-invariant inputs ((n, n) instead of (T, n, n), ...)
are broadcast; when no input fixes T, pass ``horizon=`` or combine the object
into an :class:`LQGame`, which broadcasts it to the dynamics' horizon.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import GameDimensionError, InvalidGameError

SYMMETRY_RTOL = 1e-8
PSD_RTOL = 1e-9
#: Largest number of float64 entries one broadcast array may have (1.6 GB): a guard against
#: absurd horizons (``horizon=10**9``) turning into a MemoryError deep inside numpy.
MAX_ARRAY_ENTRIES = 200_000_000

__all__ = [
    "LinearGaussianDynamics",
    "QuadraticCosts",
    "SharedConstraints",
    "LQGame",
    "AffineStrategy",
]


# ----------------------------------------------------------------------------------------------
# validation helpers (every public constructor goes through them; ``as_float`` is shared with
# the other modules through :mod:`ilqg_envs.core.validation`)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True, order="C")
    a.flags.writeable = False
    return a


def as_float(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidGameError(
            f"{name}: expected an array of real numbers, found {type(value).__name__} ({exc})"
        ) from None
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InvalidGameError(
            f"{name}: expected finite values, found {arr[tuple(bad)]} at index {tuple(int(b) for b in bad)}"
        )
    return arr


def _time_array(value, name: str, inner: tuple, horizon: int | None) -> tuple[np.ndarray, bool]:
    """Return (array with a leading time axis, is_time_varying).

    ``inner`` is the expected per-step shape; ``value`` may have shape ``inner`` (time-invariant,
    returned with a leading axis of 1) or ``(T,) + inner``.
    """
    arr = as_float(value, name)
    if arr.shape == inner:
        return arr[None], False
    if arr.ndim == len(inner) + 1 and arr.shape[1:] == inner:
        if arr.shape[0] < 1:
            raise GameDimensionError(f"{name}: expected a horizon T >= 1, found shape {arr.shape}")
        if horizon is not None and arr.shape[0] != horizon:
            raise GameDimensionError(
                f"{name}: expected shape {(horizon,) + inner} or {inner}, found {arr.shape}"
            )
        return arr, True
    lead = "T" if horizon is None else str(horizon)
    want = f"({', '.join([lead] + [str(v) for v in inner])}) or {inner}"
    raise GameDimensionError(f"{name}: expected shape {want}, found {arr.shape}")


def _broadcast_time(arr: np.ndarray, T: int) -> np.ndarray:
    if T * int(np.prod(arr.shape[1:])) > MAX_ARRAY_ENTRIES:
        raise GameDimensionError(
            f"horizon: expected T * (entries per step) <= {MAX_ARRAY_ENTRIES:.0e}, found T = {T} "
            f"with per-step shape {arr.shape[1:]}"
        )
    return (
        _readonly(np.broadcast_to(arr, (T,) + arr.shape[1:]))
        if arr.shape[0] != T
        else _readonly(arr)
    )


def _check_symmetric(arr: np.ndarray, name: str) -> np.ndarray:
    """Check symmetry of a stack (..., k, k) to a relative tolerance; return the exactly symmetric part."""
    asym = np.abs(arr - np.swapaxes(arr, -1, -2))
    scale = np.maximum(1.0, np.abs(arr).max(axis=(-1, -2), keepdims=True))
    if np.any(asym > SYMMETRY_RTOL * scale):
        idx = np.unravel_index(np.argmax(asym / scale), asym.shape)
        raise InvalidGameError(
            f"{name}: expected a symmetric matrix, found |M - M'| = {asym[idx]:.3g} at index "
            f"{tuple(int(v) for v in idx)}"
        )
    return 0.5 * (arr + np.swapaxes(arr, -1, -2))


def _check_definite(arr: np.ndarray, name: str, strict: bool) -> None:
    if arr.shape[-1] == 0:
        return
    eig = np.linalg.eigvalsh(arr)
    scale = np.maximum(1.0, np.abs(eig).max(axis=-1))
    lo = eig.min(axis=-1)
    bad = lo <= PSD_RTOL * scale if strict else lo < -PSD_RTOL * scale
    if np.any(bad):
        k = int(np.argmax(bad.reshape(-1)))
        where = np.unravel_index(k, bad.shape)
        kind = "positive definite" if strict else "positive semidefinite"
        raise InvalidGameError(
            f"{name}: expected {kind}, found smallest eigenvalue {lo[where]:.3g} at time index "
            f"{tuple(int(v) for v in where)}"
        )


def _player_list(value, name: str) -> list:
    if isinstance(value, np.ndarray):
        if value.ndim < 2:
            raise GameDimensionError(
                f"{name}: expected a sequence of per-player arrays, found an array of shape {value.shape}"
            )
        return list(value)
    try:
        items = list(value)
    except TypeError:
        raise GameDimensionError(
            f"{name}: expected a sequence of per-player arrays, found {type(value).__name__}"
        ) from None
    if len(items) == 0:
        raise GameDimensionError(f"{name}: expected at least one player, found an empty sequence")
    return items


def _resolve_horizon(
    candidates: list[tuple[str, np.ndarray, bool]], horizon: int | None, owner: str
) -> int | None:
    """Pick T from the time-varying arrays (all must agree) or from ``horizon``."""
    T = horizon
    first = None
    for name, arr, varying in candidates:
        if varying:
            if T is None:
                T, first = arr.shape[0], name
            elif arr.shape[0] != T:
                src = first or "horizon"
                raise GameDimensionError(
                    f"{name}: expected horizon T = {T} (from {src}), found {arr.shape[0]}"
                )
    if T is not None and (not isinstance(T, (int, np.integer)) or T < 1):
        raise GameDimensionError(f"{owner}: expected horizon T >= 1, found {T!r}")
    return None if T is None else int(T)


def input_slices_of(input_dims: Sequence[int]) -> tuple[slice, ...]:
    offs = np.concatenate([[0], np.cumsum(input_dims)]).astype(int)
    return tuple(slice(int(offs[i]), int(offs[i + 1])) for i in range(len(input_dims)))


# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LinearGaussianDynamics:
    """x_{t+1} = A_t x_t + sum_i B_t^i u_t^i + w_t,  w_t ~ N(0, W_t),  x_0 ~ N(mu0, Sigma0).

    Args:
        A: (T, n, n) or (n, n) (broadcast to every t).
        B: sequence of N arrays, ``B[i]`` (T, n, m_i) or (n, m_i).
        W: (T, n, n) or (n, n) process-noise covariance, PSD; default zero.
        mu0: (n,) initial mean; default zero.
        Sigma0: (n, n) initial covariance, PSD; default zero.
        horizon: T, needed only when every array above is time-invariant and the object is
            used on its own (an :class:`LQGame` broadcasts to its costs' horizon otherwise).

    After construction every array has its leading time axis (``A`` is (T, n, n), ...), or a
    leading axis of length 1 when T is still unknown (``T`` is then ``None``).
    """

    A: np.ndarray
    B: tuple
    W: np.ndarray | None = None
    mu0: np.ndarray | None = None
    Sigma0: np.ndarray | None = None
    horizon: int | None = field(default=None, repr=False)

    def __post_init__(self):
        A_raw = as_float(self.A, "A")
        if A_raw.ndim not in (2, 3) or A_raw.shape[-1] != A_raw.shape[-2]:
            raise GameDimensionError(f"A: expected shape (T, n, n) or (n, n), found {A_raw.shape}")
        n = A_raw.shape[-1]
        A, a_var = _time_array(A_raw, "A", (n, n), None)
        Bs = _player_list(self.B, "B")
        B_list = []
        for i, b in enumerate(Bs):
            b = as_float(b, f"B[{i}]")
            if b.ndim not in (2, 3) or b.shape[-2] != n:
                raise GameDimensionError(
                    f"B[{i}]: expected shape (T, {n}, m_{i}) or ({n}, m_{i}), found {b.shape}"
                )
            B_list.append(_time_array(b, f"B[{i}]", b.shape[-2:], None))
        W, w_var = (
            (np.zeros((1, n, n)), False)
            if self.W is None
            else _time_array(self.W, "W", (n, n), None)
        )
        mu0 = np.zeros(n) if self.mu0 is None else as_float(self.mu0, "mu0")
        if mu0.shape != (n,):
            raise GameDimensionError(f"mu0: expected shape ({n},), found {mu0.shape}")
        S0 = np.zeros((n, n)) if self.Sigma0 is None else as_float(self.Sigma0, "Sigma0")
        if S0.shape != (n, n):
            raise GameDimensionError(f"Sigma0: expected shape ({n}, {n}), found {S0.shape}")
        T = _resolve_horizon(
            [("A", A, a_var)]
            + [(f"B[{i}]", b, v) for i, (b, v) in enumerate(B_list)]
            + [("W", W, w_var)],
            self.horizon,
            "LinearGaussianDynamics",
        )
        W = _check_symmetric(W, "W")
        _check_definite(W, "W", strict=False)
        S0 = _check_symmetric(S0, "Sigma0")
        _check_definite(S0, "Sigma0", strict=False)
        Tb = 1 if T is None else T
        object.__setattr__(self, "A", _broadcast_time(A, Tb))
        object.__setattr__(self, "B", tuple(_broadcast_time(b, Tb) for b, _ in B_list))
        object.__setattr__(self, "W", _broadcast_time(W, Tb))
        object.__setattr__(self, "mu0", _readonly(mu0))
        object.__setattr__(self, "Sigma0", _readonly(S0))
        object.__setattr__(self, "horizon", T)

    # sizes -------------------------------------------------------------------------------------
    @property
    def T(self) -> int | None:
        """Horizon (number of transitions), or None while it is not yet fixed."""
        return self.horizon

    @property
    def n_states(self) -> int:
        return self.A.shape[-1]

    @property
    def n_players(self) -> int:
        return len(self.B)

    @property
    def input_dims(self) -> tuple[int, ...]:
        return tuple(b.shape[-1] for b in self.B)

    @cached_property
    def B_all(self) -> np.ndarray:
        """(T, n, M) with M = sum_i m_i: the players' B stacked side by side."""
        return _readonly(np.concatenate(self.B, axis=-1))

    @cached_property
    def input_slices(self) -> tuple[slice, ...]:
        """Slices of the stacked input vector (length M) owned by each player."""
        return input_slices_of(self.input_dims)

    def with_horizon(self, T: int) -> LinearGaussianDynamics:
        """Return these dynamics broadcast to horizon T (self when T already matches)."""
        if self.horizon == T:
            return self
        if self.horizon is not None:
            raise GameDimensionError(f"dynamics: expected horizon T = {T}, found {self.horizon}")
        return LinearGaussianDynamics(
            self.A[0], [b[0] for b in self.B], self.W[0], self.mu0, self.Sigma0, horizon=T
        )

    def replace(self, **changes) -> LinearGaussianDynamics:
        """A validated copy with some fields replaced (e.g. ``B=...`` for another surface)."""
        kw = dict(
            A=self.A, B=self.B, W=self.W, mu0=self.mu0, Sigma0=self.Sigma0, horizon=self.horizon
        )
        kw.update(changes)
        return LinearGaussianDynamics(**kw)


@dataclass(frozen=True, eq=False)
class QuadraticCosts:
    """Per-player quadratic costs of eq. (2): x_{k+1}'Q x_{k+1} + l'x_{k+1} + u_k'R u_k (no 1/2).

    Args:
        Q: sequence of N arrays, ``Q[i]`` (T, n, n) or (n, n); index k weights x_{k+1}. PSD.
        l: sequence of N arrays, ``l[i]`` (T, n) or (n,); index k weights x_{k+1}. ``None``: zero.
        R: sequence of N arrays, ``R[i]`` (T, m_i, m_i) or (m_i, m_i); index k weights u_k. PD.
        horizon: T when every array is time-invariant and the object is used on its own.
    """

    Q: tuple
    l: tuple | None
    R: tuple
    horizon: int | None = field(default=None, repr=False)

    def __post_init__(self):
        Qs = _player_list(self.Q, "Q")
        Rs = _player_list(self.R, "R")
        N = len(Qs)
        if len(Rs) != N:
            raise GameDimensionError(f"R: expected {N} players (as in Q), found {len(Rs)}")
        q0 = as_float(Qs[0], "Q[0]")
        if q0.ndim not in (2, 3) or q0.shape[-1] != q0.shape[-2]:
            raise GameDimensionError(f"Q[0]: expected shape (T, n, n) or (n, n), found {q0.shape}")
        n = q0.shape[-1]
        Q_list = [_time_array(q, f"Q[{i}]", (n, n), None) for i, q in enumerate(Qs)]
        if self.l is None:
            l_list = [(np.zeros((1, n)), False) for _ in range(N)]
        else:
            ls = (
                _player_list(self.l, "l")
                if not (isinstance(self.l, np.ndarray) and self.l.ndim == 1)
                else [self.l]
            )
            if len(ls) != N:
                raise GameDimensionError(f"l: expected {N} players (as in Q), found {len(ls)}")
            l_list = [_time_array(v, f"l[{i}]", (n,), None) for i, v in enumerate(ls)]
        R_list = []
        for i, r in enumerate(Rs):
            r = as_float(r, f"R[{i}]")
            if r.ndim not in (2, 3) or r.shape[-1] != r.shape[-2]:
                raise GameDimensionError(
                    f"R[{i}]: expected shape (T, m_{i}, m_{i}) or (m_{i}, m_{i}), found {r.shape}"
                )
            R_list.append(_time_array(r, f"R[{i}]", r.shape[-2:], None))
        cands = (
            [(f"Q[{i}]", a, v) for i, (a, v) in enumerate(Q_list)]
            + [(f"l[{i}]", a, v) for i, (a, v) in enumerate(l_list)]
            + [(f"R[{i}]", a, v) for i, (a, v) in enumerate(R_list)]
        )
        T = _resolve_horizon(cands, self.horizon, "QuadraticCosts")
        Tb = 1 if T is None else T
        Qf, Rf = [], []
        for i, (q, _) in enumerate(Q_list):
            q = _check_symmetric(q, f"Q[{i}]")
            _check_definite(q, f"Q[{i}]", strict=False)
            Qf.append(_broadcast_time(q, Tb))
        for i, (r, _) in enumerate(R_list):
            r = _check_symmetric(r, f"R[{i}]")
            _check_definite(r, f"R[{i}]", strict=True)
            Rf.append(_broadcast_time(r, Tb))
        object.__setattr__(self, "Q", tuple(Qf))
        object.__setattr__(self, "l", tuple(_broadcast_time(v, Tb) for v, _ in l_list))
        object.__setattr__(self, "R", tuple(Rf))
        object.__setattr__(self, "horizon", T)

    @property
    def T(self) -> int | None:
        return self.horizon

    @property
    def n_states(self) -> int:
        return self.Q[0].shape[-1]

    @property
    def n_players(self) -> int:
        return len(self.Q)

    @property
    def input_dims(self) -> tuple[int, ...]:
        return tuple(r.shape[-1] for r in self.R)

    @cached_property
    def R_all(self) -> np.ndarray:
        """(T, M, M) the joint input cost blkdiag(R^1_k, ..., R^N_k): u_k'R_all u_k = sum_i u^i_k'R^i_k u^i_k.

        Rows and columns follow the stacked input vector (``input_slices`` of the dynamics);
        the one place the block-diagonal R is built.  Read-only.
        """
        M = sum(self.input_dims)
        out = np.zeros((self.R[0].shape[0], M, M))
        for r, s in zip(self.R, input_slices_of(self.input_dims)):
            out[:, s, s] = r
        return _readonly(out)

    def with_horizon(self, T: int) -> QuadraticCosts:
        if self.horizon == T:
            return self
        if self.horizon is not None:
            raise GameDimensionError(f"costs: expected horizon T = {T}, found {self.horizon}")
        return QuadraticCosts(
            [q[0] for q in self.Q], [v[0] for v in self.l], [r[0] for r in self.R], horizon=T
        )

    def replace(self, **changes) -> QuadraticCosts:
        kw = dict(Q=self.Q, l=self.l, R=self.R, horizon=self.horizon)
        kw.update(changes)
        return QuadraticCosts(**kw)


@dataclass(frozen=True, eq=False)
class SharedConstraints:
    """Shared affine constraints on the expected state: sum_k C[o, k] @ E[x_{k+1}] + d[o] <= 0.

    Args:
        C: (O, T, n); ``C[o, k]`` multiplies E[x_{k+1}] (k = 0..T-1, so x_1..x_T).
        d: (O,).
    """

    C: np.ndarray
    d: np.ndarray

    def __post_init__(self):
        C = as_float(self.C, "C")
        if C.ndim != 3:
            raise GameDimensionError(f"C: expected shape (O, T, n), found {C.shape}")
        d = as_float(self.d, "d")
        if d.shape != (C.shape[0],):
            raise GameDimensionError(f"d: expected shape ({C.shape[0]},), found {d.shape}")
        if C.shape[1] < 1:
            raise GameDimensionError(f"C: expected a horizon T >= 1, found shape {C.shape}")
        object.__setattr__(self, "C", _readonly(C))
        object.__setattr__(self, "d", _readonly(d))

    @property
    def n_constraints(self) -> int:
        return self.C.shape[0]

    @property
    def T(self) -> int:
        return self.C.shape[1]

    @property
    def n_states(self) -> int:
        return self.C.shape[2]

    def values(self, mean_states: np.ndarray) -> np.ndarray:
        """g = sum_k C[:, k] @ x_{k+1} + d for mean states (T+1, n) (index 0 is x_0, unused); (O,)."""
        return np.einsum("otn,tn->o", self.C, mean_states[1:]) + self.d


@dataclass(frozen=True, eq=False)
class LQGame:
    """An N-player finite-horizon LQG game: dynamics, costs and optional shared constraints.

    Time-invariant dynamics or costs are broadcast to the other's horizon.  Sizes (T, n, N, m_i)
    must agree between the parts; the error names the part and the size that disagrees.
    """

    dynamics: LinearGaussianDynamics
    costs: QuadraticCosts
    constraints: SharedConstraints | None = None

    def __post_init__(self):
        if not isinstance(self.dynamics, LinearGaussianDynamics):
            raise GameDimensionError(
                f"dynamics: expected LinearGaussianDynamics, found {type(self.dynamics).__name__}"
            )
        if not isinstance(self.costs, QuadraticCosts):
            raise GameDimensionError(
                f"costs: expected QuadraticCosts, found {type(self.costs).__name__}"
            )
        if self.constraints is not None and not isinstance(self.constraints, SharedConstraints):
            raise GameDimensionError(
                f"constraints: expected SharedConstraints or None, found {type(self.constraints).__name__}"
            )
        dyn, costs = self.dynamics, self.costs
        T = dyn.T or costs.T or (self.constraints.T if self.constraints is not None else None)
        if T is None:
            raise GameDimensionError(
                "LQGame: the horizon T is not fixed by any part; pass horizon= to the dynamics or costs"
            )
        if dyn.T is not None and costs.T is not None and dyn.T != costs.T:
            raise GameDimensionError(
                f"costs: expected horizon T = {dyn.T} (from dynamics), found {costs.T}"
            )
        if costs.n_players != dyn.n_players:
            raise GameDimensionError(
                f"costs: expected {dyn.n_players} players (from dynamics), found {costs.n_players}"
            )
        if costs.n_states != dyn.n_states:
            raise GameDimensionError(
                f"costs: expected n = {dyn.n_states} states (from dynamics), found {costs.n_states}"
            )
        if costs.input_dims != dyn.input_dims:
            raise GameDimensionError(
                f"costs.R: expected input sizes {dyn.input_dims} (from dynamics.B), found {costs.input_dims}"
            )
        c = self.constraints
        if c is not None:
            if c.T != T:
                raise GameDimensionError(f"constraints.C: expected horizon T = {T}, found {c.T}")
            if c.n_states != dyn.n_states:
                raise GameDimensionError(
                    f"constraints.C: expected n = {dyn.n_states} states, found {c.n_states}"
                )
        object.__setattr__(self, "dynamics", dyn.with_horizon(T))
        object.__setattr__(self, "costs", costs.with_horizon(T))

    @property
    def T(self) -> int:
        return self.dynamics.T

    @property
    def n_states(self) -> int:
        return self.dynamics.n_states

    @property
    def n_players(self) -> int:
        return self.dynamics.n_players

    @property
    def input_dims(self) -> tuple[int, ...]:
        return self.dynamics.input_dims

    @property
    def is_constrained(self) -> bool:
        return self.constraints is not None and self.constraints.n_constraints > 0

    def replace(self, **changes) -> LQGame:
        """A validated copy with ``dynamics``, ``costs`` or ``constraints`` replaced."""
        kw = dict(dynamics=self.dynamics, costs=self.costs, constraints=self.constraints)
        kw.update(changes)
        return LQGame(**kw)


@dataclass(frozen=True, eq=False)
class AffineStrategy:
    """Affine feedback strategies u_t^i = -K_t^i x_t - alpha_t^i (note the minus signs).

    Args:
        K: sequence of N arrays, ``K[i]`` (T, m_i, n).
        alpha: sequence of N arrays, ``alpha[i]`` (T, m_i); ``None`` means zero.
    """

    K: tuple
    alpha: tuple | None = None

    def __post_init__(self):
        Ks = _player_list(self.K, "K")
        K_list = []
        for i, k in enumerate(Ks):
            k = as_float(k, f"K[{i}]")
            if k.ndim != 3:
                raise GameDimensionError(f"K[{i}]: expected shape (T, m_{i}, n), found {k.shape}")
            K_list.append(k)
        T, n = K_list[0].shape[0], K_list[0].shape[2]
        for i, k in enumerate(K_list):
            if k.shape[0] != T or k.shape[2] != n:
                raise GameDimensionError(
                    f"K[{i}]: expected shape ({T}, m_{i}, {n}), found {k.shape}"
                )
        if self.alpha is None:
            a_list = [np.zeros((T, k.shape[1])) for k in K_list]
        else:
            As = (
                _player_list(self.alpha, "alpha")
                if not (
                    isinstance(self.alpha, np.ndarray) and self.alpha.ndim == 2 and len(K_list) == 1
                )
                else [self.alpha]
            )
            if len(As) != len(K_list):
                raise GameDimensionError(
                    f"alpha: expected {len(K_list)} players (as in K), found {len(As)}"
                )
            a_list = []
            for i, a in enumerate(As):
                a = as_float(a, f"alpha[{i}]")
                if a.shape != (T, K_list[i].shape[1]):
                    raise GameDimensionError(
                        f"alpha[{i}]: expected shape {(T, K_list[i].shape[1])}, found {a.shape}"
                    )
                a_list.append(a)
        object.__setattr__(self, "K", tuple(_readonly(k) for k in K_list))
        object.__setattr__(self, "alpha", tuple(_readonly(a) for a in a_list))

    @property
    def T(self) -> int:
        return self.K[0].shape[0]

    @property
    def n_states(self) -> int:
        return self.K[0].shape[2]

    @property
    def n_players(self) -> int:
        return len(self.K)

    @property
    def input_dims(self) -> tuple[int, ...]:
        return tuple(k.shape[1] for k in self.K)

    @cached_property
    def K_all(self) -> np.ndarray:
        """(T, M, n): the players' gains stacked (rows in player order)."""
        return _readonly(np.concatenate(self.K, axis=1))

    @cached_property
    def alpha_all(self) -> np.ndarray:
        """(T, M): the players' offsets stacked."""
        return _readonly(np.concatenate(self.alpha, axis=1))

    @cached_property
    def input_slices(self) -> tuple[slice, ...]:
        return input_slices_of(self.input_dims)

    def act(self, t: int, x) -> list[np.ndarray]:
        """Every player's input at time t for a state x (n,) or a batch of states (b, n).

        Returns a list of N arrays of shape (m_i,) or (b, m_i).
        """
        if not isinstance(t, (int, np.integer)) or not 0 <= t < self.T:
            raise GameDimensionError(f"t: expected an integer in [0, {self.T - 1}], found {t!r}")
        x = as_float(x, "x")
        if x.shape[-1:] != (self.n_states,) or x.ndim > 2:
            raise GameDimensionError(
                f"x: expected shape ({self.n_states},) or (b, {self.n_states}), found {x.shape}"
            )
        u = -(x @ self.K_all[t].T) - self.alpha_all[t]
        return [u[..., s] for s in self.input_slices]

    def check_compatible(
        self, game: LQGame | LinearGaussianDynamics, name: str = "strategy"
    ) -> None:
        """Raise GameDimensionError unless T, n and the input sizes match ``game``."""
        if self.T != game.T:
            raise GameDimensionError(f"{name}: expected horizon T = {game.T}, found {self.T}")
        if self.n_states != game.n_states:
            raise GameDimensionError(
                f"{name}: expected n = {game.n_states} states, found {self.n_states}"
            )
        if self.input_dims != game.input_dims:
            raise GameDimensionError(
                f"{name}: expected input sizes {game.input_dims}, found {self.input_dims}"
            )
