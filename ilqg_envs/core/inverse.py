"""Inverse LQG games: cost parameters (and the shared dual) that explain an observed equilibrium.

The paper's Algorithm 1, Proposition 1 and eq. (QP), (LCPdual), derived again from the players'
first-order conditions in our convention (eq. (2) with no 1/2: x'Qx + l'x + u'Ru; full zeta;
``Q[i][k]``, ``l[i][k]`` weight x_{k+1}, ``R[i][k]`` weights u_k).

**The equations M_t^i theta = 0.**  Fix player i and a stage t = T..1, with the parameters
theta_t^i = [vec Q_t, lbar_t, vec R_{t-1}, 1] (vec is column-major).  Player i's value at t is
V_t(x) = x'P_t x + zeta_t'x + c_t with P_t = Q_t + Delta_t, zeta_t = lbar_t + Omega_t, where the
parts carried from the later stages are (Delta_T = 0, Omega_T = 0)

    Delta_t = F_t' P_{t+1} F_t + K_t' R_t K_t,
    Omega_t = F_t' zeta_{t+1} - 2 F_t' P_{t+1} beta_t + 2 K_t' R_t alpha_t

(F_t = A_t - sum_j B^j K^j, beta_t = sum_j B^j alpha^j, all from the *observed* policy).  The
first-order condition of player i at t-1 with the others' observed policies substituted,
R u + B' P_t (A x + sum_j B^j u^j) + 1/2 B' zeta_t = 0 with u = -K x - alpha, gives, for all x,

    R_{t-1} K_{t-1} = B' P_t F_{t-1},      R_{t-1} alpha_{t-1} = B' (1/2 zeta_t - P_t beta_{t-1}),

i.e. with B = B_{t-1}^i, S = F_{t-1}' (x) B' and vec(R K) = (K' (x) I) vec R:

    M_t^i = [ S             0        -(K' (x) I_m)       S vec(Delta_t)                  ]
            [ -(beta' (x) B')  B'/2   -(alpha' (x) I_m)   B' (1/2 Omega_t - Delta_t beta)  ].

The first block row is the paper's; the second is PAPER_NOTES D6's inverse-free form (the printed
one needs F_{t-1} invertible) with D1's factor 1/2 on lbar (the printed B' is the recursion of a
2 l'x cost).  Symmetry of Q and R is imposed by the variables (D7).

**The QPs (eq. QP).**  Backward over t, and for each player: minimise the residual of
M_t^i theta over the constraint set, then fold the result into Delta_{t-1}, Omega_{t-1}.  The
minimisers are not unique (below), and the set of minimisers is unbounded: adding
c (P_t, zeta_t, R_{t-1}) for any c > 0 keeps M theta = 0, and an interior-point solver left alone
drifts to huge costs, which the earlier stages then inherit.  So each stage picks one minimiser:

1. first the *smallest exact explanation*, min ||theta|| s.t. M_t^i theta = 0 and the constraint
   set (a bounded, well-posed conic problem);
2. if there is none (noisy or unexplainable policies), the paper's QP with a tie-break,
   min ||M theta|| + eps ||theta|| on M scaled to unit norm (``regularization`` = eps, 1e-6).
   We minimise the norm rather than its square: the minimisers are the same, the solver then
   delivers the residual itself (not its square) to its tolerance, and a norm is an exact penalty.

Then *polish*: one least-squares step onto {M theta = 0} on the coordinates not held at a bound,
kept only if it lowers the residual and keeps Q >= 0, R > 0.  The reported r_t^i = ||M_t^i theta||^2
is the paper's residual of the final theta.  The N players' problems at one t are separable, so they
are solved as one cvxpy problem (same minimisers, one solver call per t); each (t, i) still gets its
own residual.  Every problem is built once per (n, input sizes, constraint set) with
``cp.Parameter`` data (DPP, asserted with ``is_dcp(dpp=True)``) and re-solved.

**Joint fallback.**  The backward pass commits to stage t+1 before it sees stage t, and a choice
that is fine at t+1 can leave no admissible cost at t (seen on ill-conditioned coupled games).
Since P_t and zeta_t are *linear* in the unknowns, all stages of a player together form one convex
problem, feasible whenever any admissible cost explains the policy; ``identify`` falls back to it
(``joint_fallback``, default on) and says so in ``stage_method``.

Constraint sets (``constraint_set=``):

* ``"box"`` -- the paper's (D7 reading): diag(Q), diag(R) >= tau and |off-diagonals| <= tau_bar,
  with tau_bar <= tau / (dim - 1) so that Q, R are diagonally dominant, hence Q >= 0, R > 0
  (Gershgorin).  A QP; right when the expert's costs are diagonally dominant (e.g. Section IV.A).
  It excludes every consistent cost when they are not (coupled games), and forces every diagonal
  entry of Q up to tau.
* ``"psd"`` -- Q >= 0 and R >= tau I (an SDP).  Right for coupled games and for Q that are only
  positive semidefinite (a car that ignores the other cars' headings); slower per solve.
* ``"auto"`` (default) -- the box QPs first; at the first stage one of them does not explain the
  policy (relative residual above ``residual_tol``) the whole identification is redone with the
  SDP.  So it reproduces the policy whenever either set can, and ``constraint_set`` of the result
  says which set was used.  (Mixing the sets stage by stage is worse: a box stage forced to
  diag >= tau can multiply the scale that the earlier stages inherit.)

Normalisation: the last entry of theta is fixed to 1 (D7), which pins each stage's scale to the
later stages'.  At t = T the stage is homogeneous, and the scale is set by the lower bound tau on
R (and on diag Q for the box).  So ``tau`` only sets the overall scale of each player's
identified costs; default 1.

**Identifiability.**  Each player's costs are identified only up to a positive scale and the null
space of every M_t^i (dimension n(n+1)/2 + n + m(m+1)/2 - m(n+1) over symmetric parameters;
6 in Section IV.A), and the choice at one stage feeds the earlier ones.  The identified costs can
therefore differ a lot from the expert's and still reproduce the policy exactly; judge them by
what they reproduce (:func:`reproduction_errors`), not by equality with the expert's.

**The dual step.**  The QPs identify lbar = l + C'lambda; lambda and l are separated afterwards
(``dual=``):

* ``"nnls"`` (default, ours) -- lambda >= 0 supported on the constraints *active* along the observed
  mean trajectory (g_o >= -active_tol * scale_o), fitted by non-negative least squares of the
  stacked lbar^i on C' lambda (the part of every lbar explained by the active constraints), then
  l = lbar - C'lambda.  Any such lambda makes the observed policy satisfy the KKT conditions of the
  identified constrained game, so this reproduces the observed equilibrium every time (given a
  feasible observation).  The fit is solved by bounded-variable least squares and its KKT
  conditions are verified (with a cvxpy QP as fallback): scipy's ``nnls`` is not trusted.
* ``"paper"`` -- the LCP of eq. (LCPdual): the generalized Nash multiplier of the identified game
  with l = 0 (C~, d~ built exactly, d~ with l = 0 as the paper implicitly assumes, PAPER_NOTES D5).
  It reproduces the equilibrium when the true l is 0 and every constraint the LCP activates is
  active in the data; with l != 0 or inactive constraints it can pick a lambda that does not.

The dual is not identifiable from the policy alone: any lambda >= 0 on the active set, with
l = lbar - C'lambda, is consistent (lambda = 0 included).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache

import numpy as np

from ..errors import ConfigError, GameDimensionError, InfeasibleConstraintsError, SolverError
from .evaluate import closed_loop, propagate
from .game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts, SharedConstraints

__all__ = ["IdentifyOptions", "Identification", "identify", "stage_matrix", "reproduction_errors",
           "CONSTRAINT_SETS", "DUAL_METHODS"]

CONSTRAINT_SETS = ("auto", "box", "psd")
DUAL_METHODS = ("nnls", "paper")


@dataclass(frozen=True)
class IdentifyOptions:
    """Options of :func:`identify` (pass them as keyword arguments; unknown keys are an error).

    Attributes:
        constraint_set: ``"auto"`` (default), ``"box"`` (the paper's) or ``"psd"``; see the module
            docstring for when each is appropriate.
        tau: lower bound on diag(R), diag(Q) (box) or on R's eigenvalues (psd); sets the scale of
            each player's identified costs.  Default 1.
        tau_bar: bound on |off-diagonal| entries (box); default tau / max(n - 1, m - 1, 1), the
            largest value that keeps diagonal dominance.
        dual: ``"nnls"`` (default, ours, always reproduces) or ``"paper"`` (eq. LCPdual).
        active_tol: relative tolerance for "active" constraints along the observed mean, default
            1e-6 (observations from :func:`solve_gne` are active to ~1e-15; estimated policies
            need a looser value).
        residual_tol: a stage counts as explained when its relative residual
            ||M theta|| / sum_j |theta_j| ||M[:, j]|| (the residual against the size of its terms) is at
            most this; the fallbacks and ``success`` use it.  Default 1e-8.
        polish: the least-squares polishing step (default on).
        regularization: weight eps of the tie-break term eps ||theta|| added to each stage's
            ||M theta|| (on M scaled to unit norm) when no exact explanation exists; default 1e-6.
            Without it the set of minimisers is unbounded (one can add c (P_t, zeta_t, R_{t-1}) for any
            c > 0) and the interior-point solver drifts to huge costs.  0 switches it off.
        joint_fallback: when the backward pass leaves a stage unexplained with every constraint set
            tried, identify all stages of each player at once (a convex problem, see
            :func:`solve_joint`); the result's ``stage_method`` says which was used.  Default on.
        verify: for ``dual="nnls"``, re-solve the identified constrained game and keep the fitted
            lambda only if the LCP returns the observed equilibrium (the identified game can have
            several generalized equilibria); otherwise use lambda = 0 (l = lbar), which always
            reproduces it, and say so in ``dual_status`` (``"zero_fallback"``).  Default on.
        solver: cvxpy solver name, default ``"CLARABEL"`` (``"SCS"`` also handles the SDP).
        solver_options: extra keyword arguments of ``Problem.solve``.
    """

    constraint_set: str = "auto"
    tau: float = 1.0
    tau_bar: float | None = None
    dual: str = "nnls"
    active_tol: float = 1e-6
    residual_tol: float = 1e-8
    polish: bool = True
    regularization: float = 1e-6
    verify: bool = True
    joint_fallback: bool = True
    solver: str = "CLARABEL"
    solver_options: dict | None = None

    def __post_init__(self):
        if self.constraint_set not in CONSTRAINT_SETS:
            raise ConfigError(f"constraint_set: expected one of {CONSTRAINT_SETS}, found {self.constraint_set!r}")
        if self.dual not in DUAL_METHODS:
            raise ConfigError(f"dual: expected one of {DUAL_METHODS}, found {self.dual!r}")
        for name in ("tau", "active_tol", "residual_tol", "regularization"):
            v = getattr(self, name)
            floor_ok = name == "regularization"
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0 or (v == 0 and not floor_ok):
                raise ConfigError(f"{name}: expected a finite number {'>= 0' if floor_ok else '> 0'}, found {v!r}")
        if self.tau_bar is not None and (not isinstance(self.tau_bar, (int, float)) or not np.isfinite(self.tau_bar)
                                         or self.tau_bar <= 0):
            raise ConfigError(f"tau_bar: expected None or a finite number > 0, found {self.tau_bar!r}")
        for name in ("polish", "verify", "joint_fallback"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name}: expected True or False, found {getattr(self, name)!r}")
        if not isinstance(self.solver, str):
            raise ConfigError(f"solver: expected a cvxpy solver name, found {self.solver!r}")
        import cvxpy as cp

        if self.solver.upper() not in cp.installed_solvers():
            raise ConfigError(f"solver: expected one of the installed cvxpy solvers {cp.installed_solvers()}, "
                              f"found {self.solver!r}")
        if self.solver_options is not None and not isinstance(self.solver_options, dict):
            raise ConfigError(f"solver_options: expected a dict or None, found {type(self.solver_options).__name__}")

    @classmethod
    def from_kwargs(cls, options: dict) -> "IdentifyOptions":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(f"identify: unknown option(s) {unknown}; expected a subset of {sorted(known)}")
        return cls(**options)


# ----------------------------------------------------------------------------------------------
# M_t^i


def stage_matrix(F, beta, K, alpha, B, Delta, Omega) -> np.ndarray:
    """M_t^i (m (n+1), n^2 + n + m^2 + 1) acting on [vec Q_t, lbar_t, vec R_{t-1}, 1] (column-major vec).

    Args:
        F (n, n), beta (n,): the closed loop at t-1.  K (m, n), alpha (m,): player i's policy at t-1.
        B (n, m): B_{t-1}^i.  Delta (n, n), Omega (n,): the later stages' parts of P_t and zeta_t.
    """
    n, m = B.shape
    S = np.kron(F.T, B.T)
    top = np.hstack([S, np.zeros((m * n, n)), -np.kron(K.T, np.eye(m)), (S @ Delta.reshape(-1, order="F"))[:, None]])
    bot = np.hstack([-np.kron(beta[None, :], B.T), 0.5 * B.T, -np.kron(alpha[None, :], np.eye(m)),
                     (B.T @ (0.5 * Omega - Delta @ beta))[:, None]])
    return np.vstack([top, bot])


@lru_cache(maxsize=None)
def _sym_basis(k: int):
    """Duplication matrix D (k^2, k(k+1)/2) with vec(X) = D s for the upper-triangle coordinates s."""
    pairs = [(i, j) for j in range(k) for i in range(j + 1)]
    D = np.zeros((k * k, len(pairs)))
    for c, (i, j) in enumerate(pairs):
        D[i + j * k, c] = 1.0
        D[j + i * k, c] = 1.0
    D.flags.writeable = False
    return D, tuple(pairs)


# ----------------------------------------------------------------------------------------------
# the stage QPs, built once per (n, input sizes, constraint set)

_PROBLEMS: dict = {}


class _StageProblem:
    """All N players' stage problems at one t as separable cvxpy problems with Parameter data.

    Two problems share the variables and parameters:

    * ``exact``: min sum_i ||theta_i|| s.t. M_i theta_i = 0 and the constraint set -- the smallest
      cost that explains the stage exactly (a bounded, well-posed conic problem);
    * ``penalty``: the paper's QP, min sum_i ||M_i theta_i|| + eps ||theta_i|| s.t. the constraint set,
      used when no exact solution exists (noisy or unexplainable policies).
    """

    def __init__(self, n: int, dims: tuple, kind: str):
        import cvxpy as cp

        self.kind = kind
        self.tau = cp.Parameter(nonneg=True)
        self.tau_bar = cp.Parameter(nonneg=True)
        self.reg = cp.Parameter(nonneg=True)
        self.vars, self.params = [], []
        norms, residuals, cons, equalities = 0, 0, [], []
        for m in dims:
            rows = m * (n + 1)
            Q = cp.Variable((n, n), symmetric=True)
            lb = cp.Variable(n)
            R = cp.Variable((m, m), symmetric=True)
            Mh, mc = cp.Parameter((rows, n * n + n + m * m)), cp.Parameter(rows)
            theta = cp.hstack([cp.vec(Q, order="F"), lb, cp.vec(R, order="F")])
            e = Mh @ theta + mc
            residuals = residuals + cp.norm(e, 2)
            norms = norms + cp.norm(theta, 2)
            equalities.append(e == 0)
            if kind == "box":
                cons += [cp.diag(Q) >= self.tau, cp.diag(R) >= self.tau]
                for X, k in ((Q, n), (R, m)):
                    if k > 1:
                        off = X - cp.diag(cp.diag(X))
                        cons += [off <= self.tau_bar, off >= -self.tau_bar]
            else:
                cons += [Q >> 0, R - self.tau * np.eye(m) >> 0]
            self.vars.append((Q, lb, R))
            self.params.append((Mh, mc))
        self.exact = cp.Problem(cp.Minimize(norms), cons + equalities)
        self.penalty = cp.Problem(cp.Minimize(residuals + self.reg * norms), cons)
        self.problem = self.penalty
        assert self.exact.is_dcp(dpp=True) and self.penalty.is_dcp(dpp=True), "stage problems must be DPP"

    def solve(self, Ms, tau, tau_bar, reg, solver, solver_options, exact: bool):
        import cvxpy as cp

        self.tau.value, self.tau_bar.value, self.reg.value = tau, tau_bar, reg
        for (Mh, mc), M in zip(self.params, Ms):
            M = M / max(np.linalg.norm(M), 1e-300)
            Mh.value, mc.value = M[:, :-1], M[:, -1]
        problem = self.exact if exact else self.penalty
        try:
            with warnings.catch_warnings():  # "solution may be inaccurate": the status says it, we report it
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver, **(solver_options or {}))
        except cp.SolverError as exc:
            return None, f"solver_error: {exc}"
        status = problem.status
        if status not in ("optimal", "optimal_inaccurate"):
            return None, status
        return [(Q.value, lb.value, R.value) for Q, lb, R in self.vars], status


def stage_problem(n, dims, kind) -> _StageProblem:
    key = (n, tuple(dims), kind)
    if key not in _PROBLEMS:
        _PROBLEMS[key] = _StageProblem(n, tuple(dims), kind)
    return _PROBLEMS[key]


@lru_cache(maxsize=None)
def _theta_basis(n: int, m: int):
    """D with [vec Q, lbar, vec R] = D [upper Q, lbar, upper R], and the two index pair lists."""
    Dn, pn = _sym_basis(n)
    Dm, pm = _sym_basis(m)
    sq, sr = len(pn), len(pm)
    D = np.zeros((n * n + n + m * m, sq + n + sr))
    D[: n * n, :sq] = Dn
    D[n * n : n * n + n, sq : sq + n] = np.eye(n)
    D[n * n + n :, sq + n :] = Dm
    D.flags.writeable = False
    return D, pn, pm


def _theta(Q, lb, R):
    return np.concatenate([Q.reshape(-1, order="F"), lb, R.reshape(-1, order="F"), [1.0]])


def _rel_residual(M, th) -> float:
    """||M theta|| relative to the size of its terms, sum_j |theta_j| ||M[:, j]|| (so it is <= 1)."""
    terms = np.abs(th) @ np.linalg.norm(M, axis=0)
    return float(np.linalg.norm(M @ th) / max(terms, 1e-300))


def _valid(Q, R) -> bool:
    eq = np.linalg.eigvalsh(Q)
    er = np.linalg.eigvalsh(R)
    return eq.min() >= -1e-12 * max(1.0, abs(eq).max()) and er.min() > 1e-9 * max(1.0, abs(er).max())


def _polish(M, Q, lb, R, kind, tau, tau_bar):
    """One least-squares step onto {M theta = 0} on the coordinates not held at a bound."""
    n, m = Q.shape[0], R.shape[0]
    D, pn, pm = _theta_basis(n, m)
    sq = len(pn)
    Mred = M[:, :-1] @ D
    iq, jq = np.array(pn).T
    ir, jr = np.array(pm).T
    s = np.concatenate([Q[iq, jq], lb, R[ir, jr]])
    r0 = Mred @ s + M[:, -1]
    free = np.ones(s.size, dtype=bool)
    if kind == "box":
        eps = 1e-7 * max(1.0, tau)
        for off, pairs in ((0, pn), (sq + n, pm)):
            for c, (i, j) in enumerate(pairs):
                v = s[off + c]
                free[off + c] = not ((i == j and v - tau <= eps) or (i != j and tau_bar - abs(v) <= eps))
    if not free.any():
        return Q, lb, R
    delta = np.zeros_like(s)
    delta[free] = -np.linalg.lstsq(Mred[:, free], r0, rcond=None)[0]
    s1 = s + delta
    full = D @ s1
    Q1 = full[: n * n].reshape(n, n, order="F")
    lb1 = full[n * n : n * n + n]
    R1 = full[n * n + n :].reshape(m, m, order="F")
    if kind == "psd":
        w, V = np.linalg.eigh(Q1)
        if w.min() < 0:
            Q1 = (V * np.clip(w, 0.0, None)) @ V.T
            Q1 = 0.5 * (Q1 + Q1.T)
    if not _valid(Q1, R1):
        return Q, lb, R
    if np.linalg.norm(M @ _theta(Q1, lb1, R1)) < np.linalg.norm(r0):
        return Q1, lb1, R1
    return Q, lb, R


def _clean(Q, R):
    """Exactly symmetric copies, with Q's eigenvalues clipped at 0 if the solver left it at -1e-12."""
    Q = 0.5 * (Q + Q.T)
    R = 0.5 * (R + R.T)
    w, V = np.linalg.eigh(Q)
    if w.min() < 0:
        Q = (V * np.clip(w, 0.0, None)) @ V.T
        Q = 0.5 * (Q + Q.T)
    return Q, R


# ----------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True, eq=False)
class Identification:
    """The result of :func:`identify` (Algorithm 1).

    Array index k of every per-time array is the paper's stage t = k + 1: ``qp_residuals[k, i]`` is
    the residual of theta = [Q[i][k], lbar[i][k], R[i][k]], i.e. (Q_{k+1}, lbar_{k+1}, R_k).

    Attributes:
        costs: the identified :class:`QuadraticCosts` (with l = lbar - C'lambda).
        lbar: tuple of N arrays (T, n), the identified augmented linear terms.
        lam: (O,) the identified shared dual (empty without constraints).
        dynamics, constraints, strategy: the inputs (``strategy`` is the observed policy).
        P: (N, T+1, n, n) and zeta: (N, T+1, n), the identified value terms along the observed
            policy (index 0: no stage cost).
        qp_residuals: (T, N) r_t^i = ||M_t^i theta||^2 (the paper's residual).
        qp_relative_residuals: (T, N) ||M theta|| / sum_j |theta_j| ||M[:, j]|| (at most 1; about 1e-16
            when the stage is explained exactly).
        qp_status: (T, N) solver statuses (``"optimal"``, ``"optimal_inaccurate"``).
        constraint_set: ``"box"`` or ``"psd"``, the constraint set used (``"auto"`` resolves to one).
        stage_method: ``"backward"`` (Algorithm 1, stage by stage) or ``"joint"`` (the fallback).
        dual_method: ``"nnls"``, ``"paper"`` or ``"none"`` (no constraints).
        dual_status: ``"optimal"``, ``"trivial"`` (no active rows), ``"zero_fallback"`` (see
            ``IdentifyOptions.verify``), ``"lcp_<status>"`` (paper), or an error.
        active: (O,) constraints active along the observed mean; ``active_tol`` its tolerance.
        observed_constraint_values: (O,) g along the observed mean trajectory.
        lcp_residual: the complementarity residual of the dual step, max_o |lambda_o g_o| with g the
            observed constraint values (ours) or the LCP's own (paper).
        success: every stage explained (relative residual <= residual_tol) and the dual step solved.
        message: what failed, when ``success`` is False.
        options: the :class:`IdentifyOptions` used.
    """

    costs: QuadraticCosts
    lbar: tuple
    lam: np.ndarray
    dynamics: LinearGaussianDynamics
    constraints: SharedConstraints | None
    strategy: AffineStrategy
    P: np.ndarray
    zeta: np.ndarray
    qp_residuals: np.ndarray
    qp_relative_residuals: np.ndarray
    qp_status: np.ndarray
    constraint_set: str
    stage_method: str
    dual_method: str
    dual_status: str
    active: np.ndarray
    active_tol: float
    observed_constraint_values: np.ndarray
    lcp_residual: float
    success: bool
    message: str
    options: IdentifyOptions = field(repr=False)

    @property
    def max_qp_residual(self) -> float:
        return float(self.qp_residuals.max())

    def game(self) -> LQGame:
        """The identified :class:`LQGame` (the identified costs, the given dynamics and constraints)."""
        return LQGame(self.dynamics, self.costs, self.constraints)

    def with_dual(self, method: str) -> "Identification":
        """The same QP solution with the dual step redone by ``method`` (``"nnls"`` or ``"paper"``)."""
        if method not in DUAL_METHODS:
            raise ConfigError(f"method: expected one of {DUAL_METHODS}, found {method!r}")
        opts = replace(self.options, dual=method)
        return finish_identification(self.dynamics, self.strategy, self.constraints, opts, self._stage_results)

    @property
    def _stage_results(self):
        """The QP part, so that with_dual does not redo it."""
        return dict(Q=tuple(self.costs.Q), lbar=self.lbar, R=tuple(self.costs.R), P=self.P, zeta=self.zeta,
                    res=self.qp_residuals, rel=self.qp_relative_residuals, status=self.qp_status,
                    kind=self.constraint_set, method=self.stage_method)


# ----------------------------------------------------------------------------------------------


def _check_inputs(dynamics, strategy, constraints):
    if not isinstance(dynamics, LinearGaussianDynamics):
        raise GameDimensionError(f"dynamics: expected LinearGaussianDynamics, found {type(dynamics).__name__}")
    if dynamics.T is None:
        raise GameDimensionError("dynamics: expected a fixed horizon T; pass horizon= to LinearGaussianDynamics")
    if not isinstance(strategy, AffineStrategy):
        raise GameDimensionError(f"strategy: expected an AffineStrategy, found {type(strategy).__name__}")
    strategy.check_compatible(dynamics)
    if constraints is not None:
        if not isinstance(constraints, SharedConstraints):
            raise GameDimensionError(f"constraints: expected SharedConstraints or None, found {type(constraints).__name__}")
        if constraints.T != dynamics.T:
            raise GameDimensionError(f"constraints.C: expected horizon T = {dynamics.T}, found {constraints.T}")
        if constraints.n_states != dynamics.n_states:
            raise GameDimensionError(f"constraints.C: expected n = {dynamics.n_states} states, found {constraints.n_states}")


def identify(dynamics: LinearGaussianDynamics, strategy: AffineStrategy, constraints: SharedConstraints | None = None,
             **options) -> Identification:
    """Identify costs (and the shared dual) that make ``strategy`` the (generalized) Nash equilibrium.

    The paper's Algorithm 1 with our M_t^i and dual step (module docstring).

    Args:
        dynamics: the known dynamics (fixed horizon T).
        strategy: the observed equilibrium policy u_t^i = -K_t^i x_t - alpha_t^i.
        constraints: the known shared constraints, or None for an unconstrained game.
        **options: the fields of :class:`IdentifyOptions` (constraint_set, tau, tau_bar, dual,
            active_tol, residual_tol, polish, solver, solver_options).

    Returns:
        :class:`Identification`; check ``.success`` (and the residuals) before trusting ``.costs``.

    Raises:
        GameDimensionError: shapes of dynamics, strategy and constraints disagree.
        ConfigError: an unknown option or a bad option value.
        SolverError: a stage QP ended without a solution (status named, with t).
    """
    opts = IdentifyOptions.from_kwargs(options)
    _check_inputs(dynamics, strategy, constraints)
    kinds = ["box", "psd"] if opts.constraint_set == "auto" else [opts.constraint_set]
    stages = None
    for j, kind in enumerate(kinds):
        last = j == len(kinds) - 1
        stages = _solve_stages(dynamics, strategy, opts, kind, fail_fast=not last or opts.joint_fallback)
        if stages is not None:
            break
    if stages is None:
        stages = solve_joint(dynamics, strategy, opts, kinds[-1])
    result = finish_identification(dynamics, strategy, constraints, opts, stages)
    if not (opts.verify and result.success):
        return result
    # Small stage residuals can still be amplified by ill-conditioned stages (large gains): check that
    # the identified costs (with lbar, which carries the dual) reproduce the observed policy.
    dev = _policy_deviation(dynamics, stages, strategy)
    if dev > REPRODUCE_TOL and opts.joint_fallback and stages["method"] != "joint":
        try:
            joint = solve_joint(dynamics, strategy, opts, stages["kind"] if stages["kind"] in kinds else kinds[-1])
        except SolverError:
            joint = None
        if joint is not None and _policy_deviation(dynamics, joint, strategy) <= REPRODUCE_TOL:
            return finish_identification(dynamics, strategy, constraints, opts, joint)
    if dev > REPRODUCE_TOL:
        msg = (f"the identified costs do not reproduce the observed policy: relative deviation {dev:.3g} > "
               f"{REPRODUCE_TOL:g} after re-solving (ill-conditioned stages amplify the stage residuals)")
        result = replace(result, success=False, message=msg)
    return result


#: Largest relative policy deviation, after re-solving, that ``identify`` accepts as reproduced.
REPRODUCE_TOL = 1e-6


def _policy_deviation(dyn, stages: dict, strategy: AffineStrategy) -> float:
    """Relative deviation of the Nash policy of (Q, lbar, R) from the observed one (inf if unsolvable)."""
    from .nash import solve_nash

    try:
        hat = solve_nash(LQGame(dyn, QuadraticCosts(stages["Q"], stages["lbar"], stages["R"]))).strategy
    except (SolverError, ValueError):
        return float("inf")
    a = np.concatenate([strategy.K_all.ravel(), strategy.alpha_all.ravel()])
    b = np.concatenate([hat.K_all.ravel(), hat.alpha_all.ravel()])
    return float(np.linalg.norm(b - a) / max(np.linalg.norm(a), 1e-300))


def _solve_stages(dyn: LinearGaussianDynamics, st: AffineStrategy, opts: IdentifyOptions, kind: str,
                  fail_fast: bool = False) -> dict | None:
    """Backward over t: the N stage QPs with one constraint set, polishing, the fold into Delta, Omega.

    With ``fail_fast`` return None at the first stage some player's QP does not explain.
    """
    F, beta = closed_loop(dyn, st)
    T, n, N, dims = dyn.T, dyn.n_states, dyn.n_players, dyn.input_dims
    tau = float(opts.tau)
    tau_bar = float(opts.tau_bar) if opts.tau_bar is not None else tau / max(n - 1, max(dims) - 1, 1)
    problem = stage_problem(n, dims, kind)
    Q = [np.zeros((T, n, n)) for _ in range(N)]
    lbar = [np.zeros((T, n)) for _ in range(N)]
    R = [np.zeros((T, m, m)) for m in dims]
    P = np.zeros((N, T + 1, n, n))
    zeta = np.zeros((N, T + 1, n))
    res = np.zeros((T, N))
    rel = np.zeros((T, N))
    status = np.empty((T, N), dtype=object)
    for t in range(T, 0, -1):
        k = t - 1
        Ms, parts = [], []
        for i in range(N):
            M, Delta, Omega = _stage_matrices(dyn, st, F, beta, R[i], P[i], zeta[i], i, t)
            Ms.append(M)
            parts.append((Delta, Omega))
        best = [None] * N  # per player: (rel, res, Q, lbar, R, status)
        # first the smallest exact explanation; if there is none, the paper's QP with the tie-break
        for exact in (True, False):
            sol, stat = problem.solve(Ms, tau, tau_bar, opts.regularization, opts.solver, opts.solver_options, exact)
            if sol is None:
                if exact:
                    continue
                if fail_fast:
                    return None
                raise SolverError(f"identify: the stage QP at t = {t} ({kind} constraints) ended with status "
                                  f"{stat!r} (solver {opts.solver})")
            for i in range(N):
                Qi, li, Ri = sol[i]
                Qi, Ri = _clean(Qi, Ri)
                if opts.polish:
                    Qi, li, Ri = _polish(Ms[i], Qi, li, Ri, kind, tau, tau_bar)
                th = _theta(Qi, li, Ri)
                r_rel = _rel_residual(Ms[i], th)
                if best[i] is None or r_rel < best[i][0]:
                    best[i] = (r_rel, float(np.sum((Ms[i] @ th) ** 2)), Qi, li, Ri, stat)
            if max(b[0] for b in best) <= opts.residual_tol:
                break
        for i in range(N):
            rel[k, i], res[k, i], Qi, li, Ri, status[k, i] = best[i]
            Q[i][k], lbar[i][k], R[i][k] = Qi, li, Ri
            Delta, Omega = parts[i]
            P[i, t] = Qi + Delta
            zeta[i, t] = li + Omega
        if fail_fast and rel[k].max() > opts.residual_tol:
            return None
    for i in range(N):
        K0, a0 = st.K[i][0], st.alpha[i][0]
        P[i, 0] = F[0].T @ P[i, 1] @ F[0] + K0.T @ R[i][0] @ K0
        zeta[i, 0] = F[0].T @ (zeta[i, 1] - 2.0 * P[i, 1] @ beta[0]) + 2.0 * K0.T @ R[i][0] @ a0
    return dict(Q=tuple(Q), lbar=tuple(lbar), R=tuple(R), P=P, zeta=zeta, res=res, rel=rel, status=status,
                kind=kind, method="backward")


def _stage_matrices(dyn, st, F, beta, R, P, zeta, i, t):
    """(M_t^i, Delta_t, Omega_t) from the later stages' values P[t+1], zeta[t+1] and R[t] of player i."""
    n = dyn.n_states
    if t == dyn.T:
        Delta, Omega = np.zeros((n, n)), np.zeros(n)
    else:
        Kt, at, Rt = st.K[i][t], st.alpha[i][t], R[t]
        Delta = F[t].T @ P[t + 1] @ F[t] + Kt.T @ Rt @ Kt
        Omega = F[t].T @ (zeta[t + 1] - 2.0 * P[t + 1] @ beta[t]) + 2.0 * Kt.T @ Rt @ at
    k = t - 1
    return stage_matrix(F[k], beta[k], st.K[i][k], st.alpha[i][k], dyn.B[i][k], Delta, Omega), Delta, Omega


def solve_joint(dyn: LinearGaussianDynamics, st: AffineStrategy, opts: IdentifyOptions, kind: str) -> dict:
    """All stages of each player at once: the fallback when the backward pass gets stuck.

    The backward pass fixes stage t+1 before it looks at stage t, and a choice that is fine at
    t+1 can leave no admissible cost at t.  But P_t = Q_t + F_t'P_{t+1}F_t + K_t'R_tK_t and the zeta
    recursion are *linear* in the unknowns, so the first-order conditions of all stages together
    are linear equalities in (Q_t, lbar_t, R_{t-1}, P_t, zeta_t)_t: one convex problem per player,
    feasible whenever any admissible cost explains the policy.  Solved as min sum ||theta_t||
    subject to the equalities (or, if that fails, min sum ||FOC residual_t|| + eps ||theta_t||),
    then polished stage by stage like the backward pass.  Its data enter bilinearly (F'PF), so it
    is built per call rather than as a DPP problem.
    """
    import cvxpy as cp

    F, beta = closed_loop(dyn, st)
    T, n, N, dims = dyn.T, dyn.n_states, dyn.n_players, dyn.input_dims
    tau = float(opts.tau)
    tau_bar = float(opts.tau_bar) if opts.tau_bar is not None else tau / max(n - 1, max(dims) - 1, 1)
    Qs, ls, Rs, statuses = [], [], [], []
    for i, m in enumerate(dims):
        Q = [cp.Variable((n, n), symmetric=True) for _ in range(T)]
        lb = [cp.Variable(n) for _ in range(T)]
        R = [cp.Variable((m, m), symmetric=True) for _ in range(T)]
        cons, resid, norms = [], [], []
        P_next = Z_next = None
        for t in range(T, 0, -1):
            k = t - 1
            if t == T:
                P_t, Z_t = Q[k], lb[k]
            else:
                Kt, at = st.K[i][t], st.alpha[i][t]
                P_t = Q[k] + F[t].T @ P_next @ F[t] + Kt.T @ R[t] @ Kt
                Z_t = lb[k] + F[t].T @ (Z_next - 2.0 * P_next @ beta[t]) + 2.0 * Kt.T @ R[t] @ at
            B, K, a = dyn.B[i][k], st.K[i][k], st.alpha[i][k]
            scale = 1.0 / max(1.0, np.linalg.norm(B) * max(1.0, np.linalg.norm(F[k]), np.linalg.norm(beta[k])))
            e = cp.hstack([cp.vec(B.T @ P_t @ F[k] - R[k] @ K, order="F"),
                           R[k] @ a - B.T @ (0.5 * Z_t - P_t @ beta[k])]) * scale
            resid.append(cp.norm(e, 2))
            norms.append(cp.norm(cp.hstack([cp.vec(Q[k], order="F"), lb[k], cp.vec(R[k], order="F")]), 2))
            cons_e = e == 0
            cons.append(cons_e)
            P_next, Z_next = P_t, Z_t
        sets = []
        for k in range(T):
            if kind == "box":
                sets += [cp.diag(Q[k]) >= tau, cp.diag(R[k]) >= tau]
                for X, d in ((Q[k], n), (R[k], m)):
                    if d > 1:
                        off = X - cp.diag(cp.diag(X))
                        sets += [off <= tau_bar, off >= -tau_bar]
            else:
                sets += [Q[k] >> 0, R[k] - tau * np.eye(m) >> 0]
        status = None
        for prob in (cp.Problem(cp.Minimize(sum(norms)), cons + sets),
                     cp.Problem(cp.Minimize(sum(resid) + opts.regularization * sum(norms)), sets)):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)
                    prob.solve(solver=opts.solver, **(opts.solver_options or {}))
            except cp.SolverError:
                continue
            if prob.status in ("optimal", "optimal_inaccurate"):
                status = prob.status
                break
        if status is None:
            raise SolverError(f"identify: the joint problem of player {i} ({kind} constraints) has no solution "
                              f"(solver {opts.solver})")
        Qs.append([q.value for q in Q])
        ls.append([v.value for v in lb])
        Rs.append([r.value for r in R])
        statuses.append(status)
    # polish and measure stage by stage, exactly as the backward pass does
    Qo = [np.zeros((T, n, n)) for _ in range(N)]
    lo = [np.zeros((T, n)) for _ in range(N)]
    Ro = [np.zeros((T, m, m)) for m in dims]
    P = np.zeros((N, T + 1, n, n))
    zeta = np.zeros((N, T + 1, n))
    res, rel = np.zeros((T, N)), np.zeros((T, N))
    status = np.empty((T, N), dtype=object)
    for i in range(N):
        for t in range(T, 0, -1):
            k = t - 1
            M, Delta, Omega = _stage_matrices(dyn, st, F, beta, Ro[i], P[i], zeta[i], i, t)
            Qi, Ri = _clean(Qs[i][k], Rs[i][k])
            li = ls[i][k]
            if opts.polish:
                Qi, li, Ri = _polish(M, Qi, li, Ri, kind, tau, tau_bar)
            th = _theta(Qi, li, Ri)
            Qo[i][k], lo[i][k], Ro[i][k] = Qi, li, Ri
            res[k, i], rel[k, i] = float(np.sum((M @ th) ** 2)), _rel_residual(M, th)
            status[k, i] = statuses[i]
            P[i, t], zeta[i, t] = Qi + Delta, li + Omega
        K0, a0 = st.K[i][0], st.alpha[i][0]
        P[i, 0] = F[0].T @ P[i, 1] @ F[0] + K0.T @ Ro[i][0] @ K0
        zeta[i, 0] = F[0].T @ (zeta[i, 1] - 2.0 * P[i, 1] @ beta[0]) + 2.0 * K0.T @ Ro[i][0] @ a0
    return dict(Q=tuple(Qo), lbar=tuple(lo), R=tuple(Ro), P=P, zeta=zeta, res=res, rel=rel, status=status,
                kind=kind, method="joint")


def _nnls_dual(A: np.ndarray, b: np.ndarray, solver: str) -> tuple[np.ndarray, str]:
    """min ||A x - b|| over x >= 0: bounded-variable least squares, verified by its KKT conditions."""
    from scipy.optimize import lsq_linear

    def kkt_ok(x):
        grad = A.T @ (A @ x - b)
        tol = 1e-9 * max(1.0, np.linalg.norm(A) * (np.linalg.norm(b) + np.linalg.norm(A) * np.linalg.norm(x)))
        pos = x > 0
        return bool(np.all(x >= 0) and np.all(np.abs(grad[pos]) <= tol) and np.all(grad[~pos] >= -tol))

    sol = lsq_linear(A, b, bounds=(0.0, np.inf), method="bvls")
    x = np.clip(sol.x, 0.0, None)
    if kkt_ok(x):
        return x, "optimal"
    import cvxpy as cp

    v = cp.Variable(A.shape[1], nonneg=True)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(A @ v - b)))
    prob.solve(solver=solver)
    if prob.status not in ("optimal", "optimal_inaccurate"):
        return x, f"nnls_failed_{prob.status}"
    return np.clip(v.value, 0.0, None), "optimal"


def _reproduces(dyn, S, lbar, lam, constraints, st, tol: float = 1e-7) -> bool:
    """Does solve_gne of the identified game (l = lbar - C'lam) return the observed policy?"""
    from .gne import solve_gne

    shift = np.einsum("o,otn->tn", lam, constraints.C)
    try:
        costs = QuadraticCosts(S["Q"], tuple(lb - shift for lb in lbar), S["R"])
        hat = solve_gne(LQGame(dyn, costs, constraints)).strategy
    except (InfeasibleConstraintsError, SolverError):
        return False
    ref = np.concatenate([st.K_all.reshape(-1), st.alpha_all.reshape(-1)])
    new = np.concatenate([hat.K_all.reshape(-1), hat.alpha_all.reshape(-1)])
    return bool(np.linalg.norm(new - ref) <= tol * max(np.linalg.norm(ref), 1e-12))


def finish_identification(dyn, st, constraints, opts: IdentifyOptions, S: dict) -> Identification:
    """The dual step, the recovery of l, and the result object."""
    from .gne import active_mask, row_scale, solve_gne

    N, T, n = dyn.n_players, dyn.T, dyn.n_states
    lbar = S["lbar"]
    messages = []
    bad = np.argwhere(S["rel"] > opts.residual_tol)
    if bad.size:
        k, i = (int(v) for v in bad[np.argmax(S["rel"][tuple(bad.T)])])
        messages.append(
            f"{len(bad)} stage QP(s) not explained: largest relative residual {S['rel'][k, i]:.3g} > residual_tol "
            f"{opts.residual_tol:g} at t = {k + 1}, player {i} (no cost with Q >= 0, R > 0 in the "
            f"'{S['kind']}' set explains the observed policy there; {S['method']} pass)")
    if constraints is None or constraints.n_constraints == 0:
        lam = np.zeros(0)
        dual_method, dual_status, active, gobs, lcp_res = "none", "trivial", np.zeros(0, bool), np.zeros(0), 0.0
        l = lbar
    else:
        mean = propagate(dyn, st).mean_states
        gobs = constraints.values(mean)
        active = active_mask(constraints, mean, gobs, opts.active_tol)
        violated = np.flatnonzero(gobs > opts.active_tol * row_scale(constraints, mean))
        if violated.size:
            messages.append(f"the observed mean trajectory violates constraint rows {violated.tolist()} "
                            f"(max g = {gobs.max():.3g}); no constrained game has it as an equilibrium")
        dual_method = opts.dual
        O = constraints.n_constraints
        lam = np.zeros(O)
        if opts.dual == "nnls":
            idx = np.flatnonzero(active)
            if idx.size == 0:
                dual_status = "trivial"
            else:
                A = np.concatenate([np.moveaxis(constraints.C[idx], 0, -1).reshape(T * n, idx.size)] * N)
                b = np.concatenate([lb.reshape(-1) for lb in lbar])
                x, dual_status = _nnls_dual(A, b, opts.solver)
                lam[idx] = x
            if dual_status not in ("optimal", "trivial"):
                messages.append(f"dual step: {dual_status}")
            elif opts.verify and idx.size and not bad.size and not violated.size and np.any(lam > 0):
                # the identified constrained game may have several generalized equilibria (-C~ need not
                # be a P-matrix); keep this lambda only if the LCP solve returns the observed one
                if not _reproduces(dyn, S, lbar, lam, constraints, st):
                    lam = np.zeros(O)
                    dual_status = "zero_fallback"
            lcp_res = float(np.max(np.abs(lam * gobs)))
        else:
            try:
                zero_l = QuadraticCosts(S["Q"], None, S["R"])
                sol = solve_gne(LQGame(dyn, zero_l, constraints))
                lam = sol.lam
                lcp_res = float(sol.lcp.complementarity) if sol.lcp is not None else 0.0
                dual_status = f"lcp_{sol.lcp.status}" if sol.lcp is not None else "trivial"
            except (InfeasibleConstraintsError, SolverError) as exc:
                dual_status, lcp_res = f"lcp_failed: {exc}", float("inf")
                messages.append(f"dual step (paper's LCP) failed: {exc}")
        shift = np.einsum("o,otn->tn", lam, constraints.C)
        l = tuple(lb - shift for lb in lbar)
    costs = QuadraticCosts(S["Q"], l, S["R"])
    return Identification(
        costs=costs, lbar=tuple(lbar), lam=lam, dynamics=dyn, constraints=constraints, strategy=st,
        P=S["P"], zeta=S["zeta"], qp_residuals=S["res"], qp_relative_residuals=S["rel"], qp_status=S["status"],
        constraint_set=S["kind"], stage_method=S["method"], dual_method=dual_method, dual_status=dual_status,
        active=active, active_tol=opts.active_tol, observed_constraint_values=gobs, lcp_residual=lcp_res,
        success=not messages, message="; ".join(messages), options=opts,
    )


def reproduction_errors(identification: Identification, reference: AffineStrategy | None = None) -> dict:
    """Re-solve the identified game and compare with ``reference`` (default: the observed policy).

    The identified game is solved with :func:`~ilqg_envs.core.gne.solve_gne` (the Nash solve
    when unconstrained).  Relative deviations, each ||hat - ref||_F / max(||ref||_F, 1e-12) over
    all players and times:

        policy: the stacked [K_all, alpha_all];  mean_states: E[x_0..x_T];  inputs: the mean
        inputs E[u_0..u_{T-1}];  also K and alpha separately, and the re-solved ``solution``.

    Raises what :func:`solve_gne` raises when the identified game has no equilibrium (e.g. after
    an identification that did not succeed).
    """
    from .gne import solve_gne

    ref = identification.strategy if reference is None else reference
    game = identification.game()
    sol = solve_gne(game)
    hat = sol.strategy

    def rel(a, b):
        return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))

    pr, ph = propagate(game, ref), propagate(game, hat)
    pol_ref = np.concatenate([ref.K_all.reshape(-1), ref.alpha_all.reshape(-1)])
    pol_hat = np.concatenate([hat.K_all.reshape(-1), hat.alpha_all.reshape(-1)])
    return dict(
        policy=rel(pol_hat, pol_ref), K=rel(hat.K_all, ref.K_all), alpha=rel(hat.alpha_all, ref.alpha_all),
        mean_states=rel(ph.mean_states, pr.mean_states),
        inputs=rel(np.concatenate(ph.mean_inputs, axis=1), np.concatenate(pr.mean_inputs, axis=1)),
        solution=sol,
    )
