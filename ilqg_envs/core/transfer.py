"""Transferability (the paper's Section III): perturbations, their size, the cost value perturbation,
and the explicit bound of Theorem 1.

* :func:`perturb_dynamics` / :func:`perturb_costs`: seeded perturbations of (A, B) and of the cost
  parameters theta = (Q, l, R), elementwise uniform in [-epsilon, epsilon] (the paper's choice,
  Section IV.B), Gaussian, or (dynamics only) along a given direction.
* :func:`dynamics_epsilon`: the size of a dynamics perturbation as eq. (dynamicNeighbour) measures
  it, max over t and i of the spectral norms ||A'_t - A_t||, ||B'^i_t - B^i_t||.
  :func:`costs_epsilon`: eq. (costParamBound), max over t and i of the Euclidean norm of
  theta^i_{t+1} = [vec Q^i_{t+1}; l^i_{t+1}; vec R^i_t].
  Note: an elementwise perturbation of size epsilon of an (n, m) matrix has spectral norm up to
  sqrt(n m) epsilon, so measure the perturbation you drew with these two functions.
* :func:`cost_value_perturbation`: Definition 2 / eq. (accumCostPerturbation), exactly, from the
  expected-cost formulas; :func:`cost_value_perturbation_mc` the same from sampled costs.
* :func:`uniform_norm_bound` (xi of eq. (uniformNormB)) and :func:`transfer_bound` /
  :func:`transfer_bound_log10` (the appendix "Derivation of the transferability cost bound" with
  every O-constant set to one), in log10 because the bound overflows a float for T >~ 10.

Array conventions are those of :mod:`ilqg_envs.core.game` (index k of Q and l weights x_{k+1},
index k of R weights u_k; so theta^i_{k+1} is (Q[i][k], l[i][k], R[i][k])).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, GameDimensionError, InsufficientDataError, InvalidGameError
from .evaluate import expected_costs
from .game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts
from .nash import solve_nash
from .validation import check_game_strategy, require_unconstrained

__all__ = [
    "perturb_dynamics",
    "perturb_costs",
    "CostPerturbation",
    "dynamics_epsilon",
    "costs_epsilon",
    "cost_value_perturbation",
    "CostValuePerturbation",
    "cost_value_perturbation_mc",
    "MonteCarloPerturbation",
    "uniform_norm_bound",
    "NormBound",
    "transfer_bound",
    "transfer_bound_log10",
    "TransferBound",
]

DYNAMICS_KINDS = ("uniform", "gaussian", "direction")
COST_KINDS = ("uniform", "gaussian")
DYNAMICS_PARTS = ("A", "B", "AB")

#: Default floor of R's eigenvalues after perturbation (R must stay positive definite).
DEFAULT_R_MIN = 1e-6


# ----------------------------------------------------------------------------------------------
# argument checks


def _require_unconstrained(game, name: str) -> None:
    require_unconstrained(game, name, "the transferability analysis (Section III) is for unconstrained games, "
                                "drop them with game.replace(constraints=None)")


def _check_epsilon(epsilon, name="epsilon") -> float:
    try:
        eps = float(epsilon)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a real number >= 0, found {epsilon!r}") from None
    if not np.isfinite(eps) or eps < 0:
        raise ConfigError(f"{name}: expected a finite real number >= 0, found {epsilon!r}")
    return eps


def _rng(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer, np.random.SeedSequence)):
        raise ConfigError(f"seed: expected an int >= 0 or a numpy Generator, found {seed!r}")
    if isinstance(seed, (int, np.integer)) and seed < 0:
        raise ConfigError(f"seed: expected an int >= 0 or a numpy Generator, found {seed!r}")
    return np.random.default_rng(seed)


def _check_kind(kind, allowed) -> str:
    if kind not in allowed:
        raise ConfigError(f"kind: expected one of {list(allowed)}, found {kind!r}")
    return kind


def _noise(rng: np.random.Generator, kind: str, shape: tuple) -> np.ndarray:
    """Unit-size noise: uniform in [-1, 1] or standard normal."""
    return rng.uniform(-1.0, 1.0, shape) if kind == "uniform" else rng.standard_normal(shape)


def _step_noise(rng, kind, T_eff: int, inner: tuple, per_step: bool) -> np.ndarray:
    """(T_eff,) + inner unit noise, one independent draw per step or one draw shared by all."""
    if per_step:
        return _noise(rng, kind, (T_eff,) + inner)
    return np.broadcast_to(_noise(rng, kind, (1,) + inner), (T_eff,) + inner)


def _spectral(stack: np.ndarray) -> np.ndarray:
    """Spectral norms of a stack (..., p, q) -> (...)."""
    if stack.shape[-1] == 0 or stack.shape[-2] == 0:
        return np.zeros(stack.shape[:-2])
    return np.linalg.norm(stack, ord=2, axis=(-2, -1))


# ----------------------------------------------------------------------------------------------
# perturbations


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
            raise ConfigError(f"direction: parts={parts!r} perturbs A, so dA must be given, found None")
        arr = np.asarray(dA, dtype=float)
        if arr.shape not in ((n, n), (T_eff, n, n)):
            raise GameDimensionError(
                f"direction[0] (dA): expected shape ({T_eff}, {n}, {n}) or ({n}, {n}), found {arr.shape}"
            )
        out_A = np.broadcast_to(arr, (T_eff, n, n))
    if "B" in parts:
        if dB is None:
            raise ConfigError(f"direction: parts={parts!r} perturbs B, so dB must be given, found None")
        dB = list(dB)
        if len(dB) != dynamics.n_players:
            raise GameDimensionError(f"direction[1] (dB): expected {dynamics.n_players} players, found {len(dB)}")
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
            raise InvalidGameError(f"direction: expected finite values in {name}, found a non-finite entry")
    return out_A, out_B


def perturb_dynamics(dynamics: LinearGaussianDynamics, epsilon: float, kind: str = "uniform", seed=0,
                     parts: str = "AB", direction=None, per_step: bool = True) -> LinearGaussianDynamics:
    """Perturbed dynamics (A', B') around ``dynamics`` (W, mu0 and Sigma0 are kept).

    Args:
        dynamics: the nominal :class:`LinearGaussianDynamics` (A (T, n, n), B[i] (T, n, m_i)).
        epsilon: size >= 0 of the perturbation; its meaning depends on ``kind``:

            * ``"uniform"`` (the paper's choice): every entry of A_t and B_t^i gets an independent
              draw from U[-epsilon, epsilon];
            * ``"gaussian"``: every entry gets an independent N(0, epsilon^2) draw;
            * ``"direction"``: A' = A + s dA, B'^i = B^i + s dB^i with the scale s > 0 chosen so that
              ``dynamics_epsilon(result, dynamics) == epsilon`` (eq. (dynamicNeighbour)).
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
        raise GameDimensionError(f"dynamics: expected LinearGaussianDynamics, found {type(dynamics).__name__}")
    eps = _check_epsilon(epsilon)
    _check_kind(kind, DYNAMICS_KINDS)
    if parts not in DYNAMICS_PARTS:
        raise ConfigError(f"parts: expected one of {list(DYNAMICS_PARTS)}, found {parts!r}")
    T_eff, n = dynamics.A.shape[0], dynamics.n_states  # T_eff = 1 while the horizon is not fixed

    if kind == "direction":
        if direction is None:
            raise ConfigError("direction: kind='direction' needs direction=(dA, dB), found None")
        dA, dB = _direction_parts(direction, dynamics, parts)
        norms = ([_spectral(dA).max()] if dA is not None else []) + [_spectral(b).max() for b in dB or []]
        size = max(norms)
        if eps > 0 and size == 0:
            raise InvalidGameError(f"direction: expected a nonzero direction on parts {parts!r}, found all zeros")
        scale = eps / size if eps > 0 else 0.0
        dA = None if dA is None else scale * dA
        dB = None if dB is None else [scale * b for b in dB]
    else:
        rng = _rng(seed)
        dA = eps * _step_noise(rng, kind, T_eff, (n, n), per_step)
        dB = [eps * _step_noise(rng, kind, T_eff, (n, m), per_step) for m in dynamics.input_dims]
        if "A" not in parts:
            dA = None
        if "B" not in parts:
            dB = None

    A = dynamics.A if dA is None else dynamics.A + dA
    B = list(dynamics.B) if dB is None else [b + d for b, d in zip(dynamics.B, dB)]
    if dynamics.T is None:  # keep it time-invariant with an open horizon
        return LinearGaussianDynamics(A[0], [b[0] for b in B], dynamics.W[0], dynamics.mu0, dynamics.Sigma0)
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
        theta_epsilon: eq. (costParamBound) of the result against the nominal costs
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


def perturb_costs(costs: QuadraticCosts, epsilon: float, seed=0, kind: str = "uniform", parts: str = "QlR",
                  r_min: float = DEFAULT_R_MIN, per_step: bool = True) -> CostPerturbation:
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
    eps = _check_epsilon(epsilon)
    _check_kind(kind, COST_KINDS)
    if not isinstance(parts, str) or not parts or set(parts) - set("QlR") or len(set(parts)) != len(parts):
        raise ConfigError(f"parts: expected a non-empty combination of the letters 'Q', 'l', 'R', found {parts!r}")
    try:
        r_min = float(r_min)
    except (TypeError, ValueError):
        r_min = float("nan")
    if not np.isfinite(r_min) or r_min <= 0:
        raise ConfigError(f"r_min: expected a finite real number > 0, found {r_min!r}")
    rng = _rng(seed)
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
        return CostPerturbation(costs, eps, kind, tuple(costs.Q), tuple(costs.R), corr_Q, corr_R, 0.0)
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
    return CostPerturbation(new, eps, kind, tuple(Qs), tuple(Rs), corr_Q, corr_R, costs_epsilon(new, costs))


# ----------------------------------------------------------------------------------------------
# sizes of perturbations


def _same_dynamics_shape(a, b):
    for name, d in (("dynamics_a", a), ("dynamics_b", b)):
        if not isinstance(d, LinearGaussianDynamics):
            raise GameDimensionError(f"{name}: expected LinearGaussianDynamics, found {type(d).__name__}")
    if a.n_states != b.n_states:
        raise GameDimensionError(f"dynamics_b: expected n = {a.n_states} states (as dynamics_a), found {b.n_states}")
    if a.input_dims != b.input_dims:
        raise GameDimensionError(
            f"dynamics_b: expected input sizes {a.input_dims} (as dynamics_a), found {b.input_dims}"
        )
    if a.T is not None and b.T is not None and a.T != b.T:
        raise GameDimensionError(f"dynamics_b: expected horizon T = {a.T} (as dynamics_a), found {b.T}")


def dynamics_epsilon(dynamics_a: LinearGaussianDynamics, dynamics_b: LinearGaussianDynamics) -> float:
    """eq. (dynamicNeighbour): max over t and i of ||A^a_t - A^b_t||_2 and ||B^{a,i}_t - B^{b,i}_t||_2.

    Spectral norms (largest singular value).  A time-invariant object with an open horizon is
    compared at every t of the other.
    """
    _same_dynamics_shape(dynamics_a, dynamics_b)
    eps = float(_spectral(dynamics_a.A - dynamics_b.A).max())
    for ba, bb in zip(dynamics_a.B, dynamics_b.B):
        eps = max(eps, float(_spectral(ba - bb).max()))
    return eps


def costs_epsilon(costs_a: QuadraticCosts, costs_b: QuadraticCosts) -> float:
    """eq. (costParamBound): max over t and i of ||theta^{a,i}_t - theta^{b,i}_t||_2.

    theta^i_{k+1} = [vec Q^i_{k+1}; l^i_{k+1}; vec R^i_k] (array index k of Q, l and R), so the norm
    is sqrt(||dQ||_F^2 + ||dl||^2 + ||dR||_F^2) at each index k.
    """
    for name, c in (("costs_a", costs_a), ("costs_b", costs_b)):
        if not isinstance(c, QuadraticCosts):
            raise GameDimensionError(f"{name}: expected QuadraticCosts, found {type(c).__name__}")
    _check_costs_like(costs_b, costs_a.n_players, costs_a.n_states, costs_a.input_dims, costs_a.T, "costs_b")
    out = 0.0
    for qa, la, ra, qb, lb, rb in zip(costs_a.Q, costs_a.l, costs_a.R, costs_b.Q, costs_b.l, costs_b.R):
        sq = (np.sum((qa - qb) ** 2, axis=(-2, -1)) + np.sum((la - lb) ** 2, axis=-1)
              + np.sum((ra - rb) ** 2, axis=(-2, -1)))
        out = max(out, float(np.sqrt(sq.max())))
    return out


def _check_costs_like(costs, N, n, input_dims, T, name):
    if costs.n_players != N:
        raise GameDimensionError(f"{name}: expected {N} players, found {costs.n_players}")
    if costs.n_states != n:
        raise GameDimensionError(f"{name}: expected n = {n} states, found {costs.n_states}")
    if costs.input_dims != input_dims:
        raise GameDimensionError(f"{name}: expected input sizes {input_dims}, found {costs.input_dims}")
    if T is not None and costs.T is not None and costs.T != T:
        raise GameDimensionError(f"{name}: expected horizon T = {T}, found {costs.T}")


# ----------------------------------------------------------------------------------------------
# the cost value perturbation (Definition 2, eq. (accumCostPerturbation))


@dataclass(frozen=True, eq=False)
class CostValuePerturbation:
    """Result of :func:`cost_value_perturbation` (Definition 2 on one perturbed dynamics).

    Attributes:
        per_player: (N,) J^i(theta_E, NE(A', B', theta_E)) - J^i(theta_E, NE(A', B', theta_hat)),
            the paper's sign (Definition 2).
        total: their sum, eq. (accumCostPerturbation).
        expert_costs: (N,) J^i(theta_E, NE(A', B', theta_E)).
        identified_costs: (N,) J^i(theta_E, NE(A', B', theta_hat)): the expert's cost when every
            player follows the Nash policy of the identified costs.
        expert_strategy, identified_strategy: the two equilibria on (A', B').
        policy_gap_K: max_t ||K_t^E - K_t^id||_2 of the stacked gains (Proposition 2's left side).
        policy_gap_alpha: max_t ||alpha_t^E - alpha_t^id||_2 of the stacked offsets.

    Sign: for one player the expert's policy is optimal for theta_E, so ``per_player <= 0`` (and
    it is second order in the policy error).  In a game a Nash policy minimises nothing jointly:
    each player's difference is first order in the policy error and either sign is possible, so
    the printed quantity is not single-signed; use ``abs_per_player`` / ``abs_total`` /
    ``sum_abs`` for magnitudes.
    """

    per_player: np.ndarray
    total: float
    expert_costs: np.ndarray
    identified_costs: np.ndarray
    expert_strategy: AffineStrategy
    identified_strategy: AffineStrategy
    policy_gap_K: float
    policy_gap_alpha: float

    @property
    def abs_per_player(self) -> np.ndarray:
        return np.abs(self.per_player)

    @property
    def abs_total(self) -> float:
        """|sum_i (J^i_E - J^i_id)|: the magnitude of eq. (accumCostPerturbation)."""
        return float(abs(self.total))

    @property
    def sum_abs(self) -> float:
        """sum_i |J^i_E - J^i_id| (>= abs_total; no cancellation between players)."""
        return float(np.abs(self.per_player).sum())


def cost_value_perturbation(expert_game: LQGame, identified_costs: QuadraticCosts,
                            perturbed_dynamics: LinearGaussianDynamics | None = None) -> CostValuePerturbation:
    """Definition 2 / eq. (accumCostPerturbation), exact from the expected-cost formulas.

    On the perturbed dynamics (A', B') (with its W, mu0, Sigma0), solve the feedback Nash
    equilibrium of the expert costs theta_E and of the identified costs theta_hat, and evaluate
    both with the expert costs:

        per_player[i] = J^i(theta_E, NE(A', B', theta_E)) - J^i(theta_E, NE(A', B', theta_hat)).

    Args:
        expert_game: the unconstrained expert :class:`LQGame` (its costs are theta_E; its
            dynamics are used when ``perturbed_dynamics`` is None).
        identified_costs: :class:`QuadraticCosts` theta_hat of the same sizes.
        perturbed_dynamics: (A', B'); None means the expert's dynamics.

    Returns:
        :class:`CostValuePerturbation`.

    Raises:
        ConstrainedGameError: the expert game has shared constraints (the paper's Section III
            treats the unconstrained game only).
        GameDimensionError: sizes disagree (the message names the argument).
        SingularSystemError: a Nash equilibrium does not exist on (A', B') (singular Phi_t).
    """
    _require_unconstrained(expert_game, "expert_game")
    if not isinstance(identified_costs, QuadraticCosts):
        raise GameDimensionError(f"identified_costs: expected QuadraticCosts, found {type(identified_costs).__name__}")
    dyn = expert_game.dynamics if perturbed_dynamics is None else perturbed_dynamics
    if not isinstance(dyn, LinearGaussianDynamics):
        raise GameDimensionError(
            f"perturbed_dynamics: expected LinearGaussianDynamics or None, found {type(dyn).__name__}"
        )
    N, n, dims, T = expert_game.n_players, expert_game.n_states, expert_game.input_dims, expert_game.T
    _check_costs_like(identified_costs, N, n, dims, T, "identified_costs")
    if dyn.n_players != N or dyn.n_states != n or dyn.input_dims != dims or (dyn.T is not None and dyn.T != T):
        raise GameDimensionError(
            f"perturbed_dynamics: expected T = {T}, n = {n}, input sizes {dims} (as expert_game), found "
            f"T = {dyn.T}, n = {dyn.n_states}, input sizes {dyn.input_dims}"
        )
    g_expert = LQGame(dyn.with_horizon(T), expert_game.costs)
    g_ident = LQGame(g_expert.dynamics, identified_costs.with_horizon(T))
    s_expert = solve_nash(g_expert).strategy
    s_ident = solve_nash(g_ident).strategy
    J_e = expected_costs(g_expert, s_expert)
    J_id = expected_costs(g_expert, s_ident)
    diff = J_e - J_id
    return CostValuePerturbation(
        per_player=diff,
        total=float(diff.sum()),
        expert_costs=J_e,
        identified_costs=J_id,
        expert_strategy=s_expert,
        identified_strategy=s_ident,
        policy_gap_K=float(_spectral(s_expert.K_all - s_ident.K_all).max()),
        policy_gap_alpha=float(np.linalg.norm(s_expert.alpha_all - s_ident.alpha_all, axis=-1).max()),
    )


@dataclass(frozen=True, eq=False)
class MonteCarloPerturbation:
    """Result of :func:`cost_value_perturbation_mc`: mean differences with their standard errors.

    Attributes:
        per_player, per_player_se: (N,) mean of (expert - identified) per player, and its standard error.
        total, total_se: the same for the per-sample sum over players (eq. (accumCostPerturbation)).
        n_expert, n_identified: sample counts.  paired: whether the samples were paired.
    """

    per_player: np.ndarray
    per_player_se: np.ndarray
    total: float
    total_se: float
    n_expert: int
    n_identified: int
    paired: bool


def _cost_samples(x, name) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise GameDimensionError(f"{name}: expected per-sample costs of shape (R, N) or (R,), found {arr.shape}")
    if arr.shape[0] < 2:
        raise InsufficientDataError(f"{name}: expected at least 2 samples for a standard error, found {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise InvalidGameError(f"{name}: expected finite costs, found a non-finite entry")
    return arr


def _mean_se(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return x.mean(axis=0), x.std(axis=0, ddof=1) / np.sqrt(x.shape[0])


def cost_value_perturbation_mc(expert_samples, identified_samples, paired: bool = False) -> MonteCarloPerturbation:
    """Monte-Carlo estimate of Definition 2 from sampled realised costs (any world, envs included).

    Args:
        expert_samples: (R_e, N) realised costs of theta_E (or negated rewards), every player on
            the expert's Nash policy of the (perturbed) world; (R_e,) is read as one player.
        identified_samples: (R_id, N) realised costs of theta_E, every player on the identified
            costs' Nash policy in the same world.
        paired: True when sample r of both arrays shares its randomness (same seeds: common
            random numbers); the standard error is then that of the per-sample differences, which
            is much smaller.  Needs R_e == R_id.  False treats the two sets as independent.

    Returns:
        :class:`MonteCarloPerturbation` (mean expert minus mean identified, with standard errors).
    """
    E = _cost_samples(expert_samples, "expert_samples")
    I = _cost_samples(identified_samples, "identified_samples")
    if E.shape[1] != I.shape[1]:
        raise GameDimensionError(
            f"identified_samples: expected {E.shape[1]} players (as expert_samples), found {I.shape[1]}"
        )
    if paired:
        if E.shape[0] != I.shape[0]:
            raise GameDimensionError(
                f"identified_samples: paired=True needs {E.shape[0]} samples (as expert_samples), found {I.shape[0]}"
            )
        m, se = _mean_se(E - I)
        mt, st = _mean_se((E - I).sum(axis=1))
    else:
        (me, se_e), (mi, se_i) = _mean_se(E), _mean_se(I)
        m, se = me - mi, np.sqrt(se_e**2 + se_i**2)
        (mte, ste), (mti, sti) = _mean_se(E.sum(axis=1)), _mean_se(I.sum(axis=1))
        mt, st = mte - mti, np.sqrt(ste**2 + sti**2)
    return MonteCarloPerturbation(m, se, float(mt), float(st), E.shape[0], I.shape[0], bool(paired))


# ----------------------------------------------------------------------------------------------
# Theorem 1's bound


@dataclass(frozen=True, eq=False)
class NormBound:
    """xi of eq. (uniformNormB).

    Attributes:
        xi: the value used in the bound: ``max(raw, nextafter(1, 2))``, the smallest float > 1
            when every norm is <= 1 (the lemma needs xi > 1; any larger xi is also valid but looser).
        raw: the largest of the norms below.
        terms: {name: max over t (and i) of that norm} for A, B, W, Q, l, R, K, alpha, mu0,
            Sigma0 (spectral norms of matrices, Euclidean of vectors; K_t and alpha_t stacked
            over players).
    """

    xi: float
    raw: float
    terms: dict


def uniform_norm_bound(game: LQGame, strategy: AffineStrategy) -> NormBound:
    """xi of eq. (uniformNormB) for a game and a strategy (normally its Nash equilibrium).

    max over i and t of ||A_t||, ||B_t^i||, ||W_t||, ||Q_{t+1}^i||, ||l_{t+1}^i||, ||R_t^i||,
    ||K_t||, ||alpha_t||, ||mu0||, ||Sigma0||, then forced strictly above 1.  The paper's xi must
    also bound the perturbed games' quantities; this evaluates it at the nominal pair given.
    """
    check_game_strategy(game, strategy)
    d, c = game.dynamics, game.costs
    terms = {
        "A": float(_spectral(d.A).max()),
        "B": max(float(_spectral(b).max()) for b in d.B),
        "W": float(_spectral(d.W).max()),
        "Q": max(float(_spectral(q).max()) for q in c.Q),
        "l": max(float(np.linalg.norm(v, axis=-1).max()) for v in c.l),
        "R": max(float(_spectral(r).max()) for r in c.R),
        "K": float(_spectral(strategy.K_all).max()),
        "alpha": float(np.linalg.norm(strategy.alpha_all, axis=-1).max()),
        "mu0": float(np.linalg.norm(d.mu0)),
        "Sigma0": float(_spectral(d.Sigma0[None])[0]),
    }
    raw = max(terms.values())
    return NormBound(max(raw, float(np.nextafter(1.0, 2.0))), raw, terms)


@dataclass(frozen=True, eq=False)
class TransferBound:
    """Theorem 1's bound with every O-constant set to one, in log10 (see :func:`transfer_bound_log10`).

    All ``log10_*`` fields have the shape of ``epsilon`` (a float for a scalar epsilon); -inf at
    epsilon = 0.

    Attributes:
        epsilon, T, N, xi: the inputs.
        log10_nu: per-player bound nu, the appendix's chain with constants one (see
            :func:`transfer_bound_log10`); Definition 2 holds with this nu for every player.
        log10_nu_printed: the appendix's last display as printed,
            eps T^6 N^(T^2+5T+11/2) xi^(2T^2+12T+16) (smaller than ``log10_nu`` by 4^T and the trace term).
        log10_total: N nu, the bound on eq. (accumCostPerturbation)'s sum over players.
        log10_delta_K, log10_delta_alpha: eq. (barDK), the worst-case policy perturbations
            N^((T+2)^2) xi^(2(T+2)^2) eps and N^((T+2)^2/2) xi^(2(T+2)^2) eps (Proposition 2 at t = 0).
        log10_trace: eq. (cov-trace-bound), T^3 4^T N^(T^2+5T+9/2) xi^(2T^2+12T+13) eps.
        log10_F_bar: the closed-loop norm bound F_bar = 2 sqrt(N) xi^2.
        xi_report: the :class:`NormBound` when xi was computed from a game, else None.
    """

    epsilon: object
    T: int
    N: int
    xi: float
    log10_nu: object
    log10_nu_printed: object
    log10_total: object
    log10_delta_K: object
    log10_delta_alpha: object
    log10_trace: object
    log10_F_bar: float
    xi_report: NormBound | None = None

    @property
    def nu(self):
        """10 ** log10_nu as a float (inf when it overflows)."""
        with np.errstate(over="ignore"):
            v = np.power(10.0, np.asarray(self.log10_nu, dtype=float))
        return float(v) if v.ndim == 0 else v

    @property
    def total(self):
        """10 ** log10_total as a float (inf when it overflows)."""
        with np.errstate(over="ignore"):
            v = np.power(10.0, np.asarray(self.log10_total, dtype=float))
        return float(v) if v.ndim == 0 else v


def _as_eps_array(epsilon):
    try:
        e = np.asarray(epsilon, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"epsilon: expected a real number >= 0 or an array of them, found {epsilon!r}") from None
    if not np.all(np.isfinite(e)) or np.any(e < 0):
        raise ConfigError(f"epsilon: expected finite real numbers >= 0, found {epsilon!r}")
    return e


def transfer_bound_log10(epsilon, T: int, N: int, xi: float) -> TransferBound:
    """Theorem 1 / appendix "Derivation of the transferability cost bound", constants set to one.

    The appendix chains, with every O(.) read as "<= 1 times":

        dK = N^((T+2)^2) xi^(2(T+2)^2) eps,   dalpha = N^((T+2)^2/2) xi^(2(T+2)^2) eps     (barDK)
        F_bar = 2 sqrt(N) xi^2                                                   (closed-loop norm)
        E_trace = T^3 4^T N^(T^2+5T+9/2) xi^(2T^2+12T+13) eps                   (cov-trace-bound)
        nu = T^6 N F_bar^(2T) xi^7 (sqrt(N) xi dK + dalpha) + E_trace     (display before the last)

    and ``log10_nu`` is this nu.  The last display prints its leading term without the 4^T of
    F_bar^(2T) and without E_trace, nu_printed = eps T^6 N^(T^2+5T+11/2) xi^(2T^2+12T+16)
    (``log10_nu_printed``); with constants one, nu_printed / E_trace = T^3 N xi^3 / 4^T, so for
    T >~ 10 the printed expression is below one of its own terms.  We therefore report the chain
    as the bound and the printed expression beside it.  Theorem 1
    summarises both as O(eps T^6 (N xi^2)^(O(T^2))).  Everything is in log10 because the bound
    overflows float64 already for moderate T (T = 20, N = 3, xi = 1.44 gives about 10^420 eps).

    Args:
        epsilon: float or array >= 0, the common size of the dynamics and cost perturbations
            (eq. (dynamicNeighbour) and eq. (costParamBound)).
        T: horizon >= 1.  N: number of players >= 1.  xi: the uniform norm bound, > 1.
    """
    e = _as_eps_array(epsilon)
    if isinstance(T, (bool, np.bool_)) or not isinstance(T, (int, np.integer)) or T < 1:
        raise ConfigError(f"T: expected an integer >= 1, found {T!r}")
    if isinstance(N, (bool, np.bool_)) or not isinstance(N, (int, np.integer)) or N < 1:
        raise ConfigError(f"N: expected an integer >= 1, found {N!r}")
    try:
        xi_f = float(xi)
    except (TypeError, ValueError):
        xi_f = float("nan")
    if not np.isfinite(xi_f) or xi_f <= 1.0:
        raise ConfigError(f"xi: expected a finite real number > 1 (eq. (uniformNormB)), found {xi!r}")
    T, N = int(T), int(N)
    lN, lx, lT = np.log10(N), np.log10(xi_f), np.log10(T)
    with np.errstate(divide="ignore"):
        le = np.log10(e)

    def out(v):
        return float(v) if np.ndim(v) == 0 else v

    s = (T + 2) ** 2
    l4 = np.log10(4.0)
    log_dK = le + s * lN + 2 * s * lx
    log_dalpha = le + 0.5 * s * lN + 2 * s * lx
    log_Fbar = np.log10(2.0) + 0.5 * lN + 2 * lx
    log_trace = le + 3 * lT + T * l4 + (T * T + 5 * T + 4.5) * lN + (2 * T * T + 12 * T + 13) * lx
    log_lead = 6 * lT + lN + 2 * T * log_Fbar + 7 * lx + _log10_add(0.5 * lN + lx + log_dK, log_dalpha)
    log_nu = _log10_add(log_lead, log_trace)
    log_printed = le + 6 * lT + (T * T + 5 * T + 5.5) * lN + (2 * T * T + 12 * T + 16) * lx
    return TransferBound(
        epsilon=out(e),
        T=T, N=N, xi=xi_f,
        log10_nu=out(log_nu),
        log10_nu_printed=out(log_printed),
        log10_total=out(log_nu + lN),
        log10_delta_K=out(log_dK),
        log10_delta_alpha=out(log_dalpha),
        log10_trace=out(log_trace),
        log10_F_bar=float(log_Fbar),
    )


def _log10_add(a, b):
    """log10(10^a + 10^b) without overflow (-inf + -inf = -inf)."""
    ln10 = np.log(10.0)
    with np.errstate(invalid="ignore"):
        return np.logaddexp(np.asarray(a) * ln10, np.asarray(b) * ln10) / ln10


def transfer_bound(game: LQGame, strategy: AffineStrategy | None, epsilon) -> TransferBound:
    """Theorem 1's bound for a game: :func:`transfer_bound_log10` with T, N from the game and xi
    from :func:`uniform_norm_bound` (eq. (uniformNormB)) of the game and strategy.

    Args:
        game: the expert :class:`LQGame`.
        strategy: the expert strategy entering xi through ||K_t||, ||alpha_t||; None solves the
            game's feedback Nash equilibrium (unconstrained games).
        epsilon: float or array >= 0.
    """
    if strategy is None:
        _require_unconstrained(game, "game")
        strategy = solve_nash(game).strategy
    nb = uniform_norm_bound(game, strategy)
    b = transfer_bound_log10(epsilon, game.T, game.n_players, nb.xi)
    return TransferBound(**{**b.__dict__, "xi_report": nb})
