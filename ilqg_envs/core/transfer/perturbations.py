"""Seeded perturbations of the dynamics (A, B) and of the cost parameters theta = (Q, l, R).

* :func:`perturb_dynamics`: every entry of A_t (n, n) and B^i_t (n, m_i) moved by an independent
  U[-epsilon, epsilon] draw (the paper's choice, Section IV.B) or N(0, epsilon^2) draw, or the
  dynamics moved along a given direction scaled to size epsilon in the measure of eq. (15).
* :func:`perturb_costs`: the same for Q^i (symmetric), l^i and R^i, then the Frobenius-nearest
  valid costs (Q >= 0, R >= r_min I), with every correction reported (:class:`CostPerturbation`).

An elementwise perturbation of size epsilon of an (n, m) matrix has spectral norm up to
sqrt(n m) epsilon: measure what you drew with :mod:`ilqg_envs.core.transfer.measures`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import ConfigError, GameDimensionError, InvalidGameError
from ..game import LinearGaussianDynamics, QuadraticCosts
from .checks import as_generator, check_epsilon, check_kind, check_real_above, spectral_norms
from .measures import costs_epsilon

__all__ = [
    "perturb_dynamics",
    "perturb_costs",
    "CostPerturbation",
    "DYNAMICS_KINDS",
    "COST_KINDS",
    "DYNAMICS_PARTS",
    "DEFAULT_R_MIN",
]


DYNAMICS_KINDS = ("uniform", "gaussian", "direction")


COST_KINDS = ("uniform", "gaussian")


DYNAMICS_PARTS = ("A", "B", "AB")


#: Default floor of R's eigenvalues after perturbation (R must stay positive definite).
DEFAULT_R_MIN = 1e-6


def _noise(rng: np.random.Generator, kind: str, shape: tuple) -> np.ndarray:
    """Unit-size noise: uniform in [-1, 1] or standard normal."""
    return rng.uniform(-1.0, 1.0, shape) if kind == "uniform" else rng.standard_normal(shape)


def _step_noise(rng, kind, T_eff: int, inner: tuple, per_step: bool) -> np.ndarray:
    """(T_eff,) + inner unit noise, one independent draw per step or one draw shared by all."""
    if per_step:
        return _noise(rng, kind, (T_eff,) + inner)
    return np.broadcast_to(_noise(rng, kind, (1,) + inner), (T_eff,) + inner)


def _direction_parts(direction, dynamics: LinearGaussianDynamics, parts: str):
    """Validate ``direction = (dA, dB)`` against ``dynamics``; broadcast to (T_eff, ...) arrays."""
    if not isinstance(direction, (tuple, list)) or len(direction) != 2:
        raise ConfigError(
            f"direction: expected a pair (dA, dB) (either may be None when its part is not perturbed), "
            f"found {type(direction).__name__}"
        )
    dA, dB = direction
    T_eff, n = dynamics.A.shape[0], dynamics.n_states
    out_A = out_B = None
    if "A" in parts:
        if dA is None:
            raise ConfigError(
                f"direction: parts={parts!r} perturbs A, so dA must be given, found None"
            )
        arr = np.asarray(dA, dtype=float)
        if arr.shape not in ((n, n), (T_eff, n, n)):
            raise GameDimensionError(
                f"direction[0] (dA): expected shape ({T_eff}, {n}, {n}) or ({n}, {n}), found {arr.shape}"
            )
        out_A = np.broadcast_to(arr, (T_eff, n, n))
    if "B" in parts:
        if dB is None:
            raise ConfigError(
                f"direction: parts={parts!r} perturbs B, so dB must be given, found None"
            )
        dB = list(dB)
        if len(dB) != dynamics.n_players:
            raise GameDimensionError(
                f"direction[1] (dB): expected {dynamics.n_players} players, found {len(dB)}"
            )
        out_B = []
        for i, (b, m) in enumerate(zip(dB, dynamics.input_dims)):
            arr = np.asarray(b, dtype=float)
            if arr.shape not in ((n, m), (T_eff, n, m)):
                raise GameDimensionError(
                    f"direction[1][{i}] (dB[{i}]): expected shape ({T_eff}, {n}, {m}) or ({n}, {m}), found {arr.shape}"
                )
            out_B.append(np.broadcast_to(arr, (T_eff, n, m)))
    for name, arr in [("dA", out_A)] + [(f"dB[{i}]", b) for i, b in enumerate(out_B or [])]:
        if arr is not None and not np.all(np.isfinite(arr)):
            raise InvalidGameError(
                f"direction: expected finite values in {name}, found a non-finite entry"
            )
    return out_A, out_B


def perturb_dynamics(
    dynamics: LinearGaussianDynamics,
    epsilon: float,
    kind: str = "uniform",
    seed=0,
    parts: str = "AB",
    direction=None,
    per_step: bool = True,
) -> LinearGaussianDynamics:
    """Perturbed dynamics (A', B') around ``dynamics`` (W, mu0 and Sigma0 are kept).

    Args:
        dynamics: the nominal :class:`LinearGaussianDynamics` (A (T, n, n), B[i] (T, n, m_i)).
        epsilon: size >= 0 of the perturbation; its meaning depends on ``kind``:

            * ``"uniform"`` (the paper's choice): every entry of A_t and B_t^i gets an independent
              draw from U[-epsilon, epsilon];
            * ``"gaussian"``: every entry gets an independent N(0, epsilon^2) draw;
            * ``"direction"``: A' = A + s dA, B'^i = B^i + s dB^i with the scale s > 0 chosen so that
              ``dynamics_epsilon(result, dynamics) == epsilon`` (eq. (15)).
        seed: int or ``numpy.random.Generator``; the only source of randomness.  The A noise is
            drawn first, then B[0], B[1], ...; all of them are drawn whatever ``parts`` says, so for
            one seed the A-part of ``parts="AB"`` equals the result of ``parts="A"``.
        parts: ``"A"``, ``"B"`` or ``"AB"``: which matrices are perturbed (``"B"`` models a change
            of actuators, e.g. another surface for the robots).
        direction: for ``kind="direction"``, a pair ``(dA, dB)``: dA (T, n, n) or (n, n), dB a
            sequence of per-player (T, n, m_i) or (n, m_i); an entry may be None if its part is not
            perturbed.  Ignored by the other kinds.
        per_step: True draws an independent perturbation for every t; False draws one and applies
            it at every t (a time-invariant change of the system).

    Returns:
        A new validated :class:`LinearGaussianDynamics`.  With ``epsilon == 0`` it equals
        ``dynamics`` exactly.

    Raises:
        ConfigError: bad ``epsilon``, ``kind``, ``parts``, ``seed`` or a missing direction part.
        GameDimensionError: a direction of the wrong shape.  InvalidGameError: a zero or
            non-finite direction with ``epsilon > 0``.
    """
    if not isinstance(dynamics, LinearGaussianDynamics):
        raise GameDimensionError(
            f"dynamics: expected LinearGaussianDynamics, found {type(dynamics).__name__}"
        )
    eps = check_epsilon(epsilon)
    check_kind(kind, DYNAMICS_KINDS)
    if parts not in DYNAMICS_PARTS:
        raise ConfigError(f"parts: expected one of {list(DYNAMICS_PARTS)}, found {parts!r}")
    T_eff, n = dynamics.A.shape[0], dynamics.n_states  # T_eff = 1 while the horizon is not fixed

    if kind == "direction":
        if direction is None:
            raise ConfigError("direction: kind='direction' needs direction=(dA, dB), found None")
        dA, dB = _direction_parts(direction, dynamics, parts)
        norms = ([spectral_norms(dA).max()] if dA is not None else []) + [
            spectral_norms(b).max() for b in dB or []
        ]
        size = max(norms)
        if eps > 0 and size == 0:
            raise InvalidGameError(
                f"direction: expected a nonzero direction on parts {parts!r}, found all zeros"
            )
        scale = eps / size if eps > 0 else 0.0
        dA = None if dA is None else scale * dA
        dB = None if dB is None else [scale * b for b in dB]
    else:
        rng = as_generator(seed)
        dA = eps * _step_noise(rng, kind, T_eff, (n, n), per_step)
        dB = [eps * _step_noise(rng, kind, T_eff, (n, m), per_step) for m in dynamics.input_dims]
        if "A" not in parts:
            dA = None
        if "B" not in parts:
            dB = None

    A = dynamics.A if dA is None else dynamics.A + dA
    B = list(dynamics.B) if dB is None else [b + d for b, d in zip(dynamics.B, dB)]
    if dynamics.T is None:  # keep it time-invariant with an open horizon
        return LinearGaussianDynamics(
            A[0], [b[0] for b in B], dynamics.W[0], dynamics.mu0, dynamics.Sigma0
        )
    return dynamics.replace(A=A, B=B)


@dataclass(frozen=True, eq=False)
class CostPerturbation:
    """Result of :func:`perturb_costs`.

    Attributes:
        costs: the perturbed, valid :class:`QuadraticCosts`.
        epsilon, kind: as requested.
        raw_Q, raw_R: tuples of N arrays (T, n, n) / (T, m_i, m_i): the symmetric perturbed
            matrices *before* validity was restored (l needs no correction).
        correction_Q: (N, T) Frobenius norm ||Q_valid - Q_raw||_F of the projection onto the PSD
            cone at each (player, time index); zero where Q_raw was already PSD.
        correction_R: (N, T) the same for the projection of R onto {R >= r_min I}.
        theta_epsilon: eq. (13) of the result against the nominal costs
            (:func:`costs_epsilon`), i.e. after the correction.
    """

    costs: QuadraticCosts
    epsilon: float
    kind: str
    raw_Q: tuple
    raw_R: tuple
    correction_Q: np.ndarray
    correction_R: np.ndarray
    theta_epsilon: float

    @property
    def max_correction(self) -> float:
        """Largest Frobenius correction over every Q and R."""
        return float(max(self.correction_Q.max(initial=0.0), self.correction_R.max(initial=0.0)))

    @property
    def n_projected(self) -> int:
        """How many matrices (Q's and R's) had to be corrected."""
        return int(np.count_nonzero(self.correction_Q) + np.count_nonzero(self.correction_R))


def _sym_noise(rng, kind, T_eff, k, per_step) -> np.ndarray:
    """Symmetric (T_eff, k, k) unit noise: the upper triangle drawn entrywise, then mirrored."""
    iu = np.triu_indices(k)
    tri = _step_noise(rng, kind, T_eff, (len(iu[0]),), per_step)
    out = np.zeros((T_eff, k, k))
    out[:, iu[0], iu[1]] = tri
    out[:, iu[1], iu[0]] = tri
    return out


def _project_eigs(M: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Frobenius-nearest matrices with eigenvalues >= floor, for a stack of symmetric (T, k, k).

    Returns (projected stack, (T,) Frobenius corrections); matrices already feasible are returned
    bit-for-bit unchanged with a zero correction.
    """
    w, V = np.linalg.eigh(M)
    bad = w.min(axis=-1) < floor
    out = np.array(M, copy=True)
    corr = np.zeros(M.shape[0])
    if np.any(bad):
        wc = np.maximum(w[bad], floor)
        P = (V[bad] * wc[:, None, :]) @ np.swapaxes(V[bad], -1, -2)
        P = 0.5 * (P + np.swapaxes(P, -1, -2))
        out[bad] = P
        corr[bad] = np.linalg.norm(P - M[bad], axis=(-2, -1))
    return out, corr


def perturb_costs(
    costs: QuadraticCosts,
    epsilon: float,
    seed=0,
    kind: str = "uniform",
    parts: str = "QlR",
    r_min: float = DEFAULT_R_MIN,
    per_step: bool = True,
) -> CostPerturbation:
    """Perturb cost parameters theta = (Q, l, R) and restore their validity.

    Every perturbed entry gets an independent U[-epsilon, epsilon] draw (``kind="uniform"``, the
    paper's Section IV.B) or N(0, epsilon^2) draw (``"gaussian"``).  Q and R are perturbed
    symmetrically: the upper triangle is drawn entrywise and mirrored, so each entry, diagonal and
    off-diagonal alike, moves by one draw of the stated law and no symmetrisation is needed.

    Validity is then restored by the Frobenius-nearest projection (eigen-decomposition, clip the
    eigenvalues): each Q onto the PSD cone (eigenvalues < 0 set to 0), each R onto
    {R >= r_min I} (eigenvalues < r_min set to r_min).  Identified Q are often singular, so
    elementwise noise makes them indefinite; the size of every correction is reported in the
    result (``correction_Q``, ``correction_R``; ``theta_epsilon`` measures the final perturbation).
    Matrices that are already valid are left untouched.

    Args:
        costs: the nominal :class:`QuadraticCosts`.
        epsilon: size >= 0 (half-width of the uniform law, or the standard deviation).
            ``epsilon == 0`` returns ``costs`` unchanged (no projection, zero corrections).
        seed: int or ``numpy.random.Generator``.  Draw order, per player i: Q[i], l[i], R[i]; all
            are drawn whatever ``parts`` says (so one seed gives common random numbers across parts).
        kind: ``"uniform"`` or ``"gaussian"``.
        parts: which of Q, l, R to perturb: any non-empty combination of the letters ``"Q"``,
            ``"l"``, ``"R"`` (default all).
        r_min: the floor > 0 of R's eigenvalues after the correction (it must exceed
            1e-9 max(1, ||R||) to pass the game model's positive-definiteness check).
        per_step: True draws independently at every time index; False draws once for all t.

    Returns:
        :class:`CostPerturbation` (the valid costs and the report).

    Raises:
        ConfigError: bad ``epsilon``, ``kind``, ``parts``, ``r_min`` or ``seed``.
    """
    if not isinstance(costs, QuadraticCosts):
        raise GameDimensionError(f"costs: expected QuadraticCosts, found {type(costs).__name__}")
    eps = check_epsilon(epsilon)
    check_kind(kind, COST_KINDS)
    if (
        not isinstance(parts, str)
        or not parts
        or set(parts) - set("QlR")
        or len(set(parts)) != len(parts)
    ):
        raise ConfigError(
            f"parts: expected a non-empty combination of the letters 'Q', 'l', 'R', found {parts!r}"
        )
    r_min = check_real_above(r_min, "r_min", 0.0, show_converted=True)
    rng = as_generator(seed)
    N, T_eff, n = costs.n_players, costs.Q[0].shape[0], costs.n_states

    Qs, ls, Rs = [], [], []
    for i, m in enumerate(costs.input_dims):
        dQ = _sym_noise(rng, kind, T_eff, n, per_step)
        dl = _step_noise(rng, kind, T_eff, (n,), per_step)
        dR = _sym_noise(rng, kind, T_eff, m, per_step)
        Qs.append(costs.Q[i] + eps * dQ if "Q" in parts else np.array(costs.Q[i]))
        ls.append(costs.l[i] + eps * dl if "l" in parts else np.array(costs.l[i]))
        Rs.append(costs.R[i] + eps * dR if "R" in parts else np.array(costs.R[i]))
    corr_Q = np.zeros((N, T_eff))
    corr_R = np.zeros((N, T_eff))
    if eps == 0:
        return CostPerturbation(
            costs, eps, kind, tuple(costs.Q), tuple(costs.R), corr_Q, corr_R, 0.0
        )
    Qv, Rv = [], []
    for i in range(N):
        q, corr_Q[i] = _project_eigs(Qs[i], 0.0) if "Q" in parts else (Qs[i], 0.0)
        r, corr_R[i] = _project_eigs(Rs[i], r_min) if "R" in parts else (Rs[i], 0.0)
        Qv.append(q)
        Rv.append(r)
    if costs.T is None:
        new = QuadraticCosts([q[0] for q in Qv], [v[0] for v in ls], [r[0] for r in Rv])
    else:
        new = QuadraticCosts(Qv, ls, Rv, horizon=costs.T)
    return CostPerturbation(
        new, eps, kind, tuple(Qs), tuple(Rs), corr_Q, corr_R, costs_epsilon(new, costs)
    )
