"""The :class:`Identification` result and :func:`identify`, the paper's Algorithm 1.

:func:`identify` validates its inputs, runs the backward pass with the box constraint set and then
the PSD one (``constraint_set="auto"``), falls back to the joint problem when a stage stays
unexplained, does the dual step, and checks that the identified costs reproduce the observed
policy (``REPRODUCE_TOL``).  Array index k of every per-time array of the result is the paper's
stage t = k + 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ...errors import ConfigError, GameDimensionError, SolverError
from ..evaluate import closed_loop
from ..game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts, SharedConstraints
from ..threads import single_blas_thread
from .backward import solve_stages
from .dual import dual_step
from .joint import solve_joint
from .options import DUAL_METHODS, IdentifyOptions

__all__ = ["Identification", "identify", "REPRODUCE_TOL", "finish_identification"]


@dataclass(frozen=True, eq=False)
class Identification:
    """The result of :func:`identify` (Algorithm 1).

    Array index k of every per-time array is the paper's stage t = k + 1: ``qp_residuals[k, i]`` is
    the residual of theta = ``[Q[i][k], lbar[i][k], R[i][k]]``, i.e. (Q_{k+1}, lbar_{k+1}, R_k).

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

    def with_dual(self, method: str) -> Identification:
        """The same QP solution with the dual step redone by ``method`` (``"nnls"`` or ``"paper"``)."""
        if method not in DUAL_METHODS:
            raise ConfigError(f"method: expected one of {DUAL_METHODS}, found {method!r}")
        opts = replace(self.options, dual=method)
        return finish_identification(
            self.dynamics, self.strategy, self.constraints, opts, self._stage_results
        )

    @property
    def _stage_results(self):
        """The QP part, so that with_dual does not redo it."""
        return dict(
            Q=tuple(self.costs.Q),
            lbar=self.lbar,
            R=tuple(self.costs.R),
            P=self.P,
            zeta=self.zeta,
            res=self.qp_residuals,
            rel=self.qp_relative_residuals,
            status=self.qp_status,
            kind=self.constraint_set,
            method=self.stage_method,
        )


def _check_inputs(dynamics, strategy, constraints):
    if not isinstance(dynamics, LinearGaussianDynamics):
        raise GameDimensionError(
            f"dynamics: expected LinearGaussianDynamics, found {type(dynamics).__name__}"
        )
    if dynamics.T is None:
        raise GameDimensionError(
            "dynamics: expected a fixed horizon T; pass horizon= to LinearGaussianDynamics"
        )
    if not isinstance(strategy, AffineStrategy):
        raise GameDimensionError(
            f"strategy: expected an AffineStrategy, found {type(strategy).__name__}"
        )
    strategy.check_compatible(dynamics)
    if constraints is not None:
        if not isinstance(constraints, SharedConstraints):
            raise GameDimensionError(
                f"constraints: expected SharedConstraints or None, found {type(constraints).__name__}"
            )
        if constraints.T != dynamics.T:
            raise GameDimensionError(
                f"constraints.C: expected horizon T = {dynamics.T}, found {constraints.T}"
            )
        if constraints.n_states != dynamics.n_states:
            raise GameDimensionError(
                f"constraints.C: expected n = {dynamics.n_states} states, found {constraints.n_states}"
            )


def identify(
    dynamics: LinearGaussianDynamics,
    strategy: AffineStrategy,
    constraints: SharedConstraints | None = None,
    **options,
) -> Identification:
    """Identify costs (and the shared dual) that make ``strategy`` the (generalized) Nash equilibrium.

    The paper's Algorithm 1 with our M_t^i and dual step (:mod:`ilqg_envs.core.inverse`; derivations in
    docs/derivations.md, "The identifier's matrices M_t^i", "Identification" and "The dual step").

    Args:
        dynamics: the known dynamics (fixed horizon T).
        strategy: the observed equilibrium policy u_t^i = -K_t^i x_t - alpha_t^i.
        constraints: the known shared constraints, or None for an unconstrained game.
        **options: the fields of :class:`IdentifyOptions` (constraint_set, tau, tau_bar, dual,
            active_tol, residual_tol, polish, regularization, verify, joint_fallback,
            stage_solver, solver, solver_options, threads).

    Returns:
        :class:`Identification`; check ``.success`` (and the residuals) before trusting ``.costs``.

    Raises:
        GameDimensionError: shapes of dynamics, strategy and constraints disagree.
        ConfigError: an unknown option or a bad option value.
        SolverError: a stage QP ended without a solution (status named, with t).

    BLAS runs on one thread during the call (:mod:`ilqg_envs.core.threads`: the matrices are small,
    and threads waiting for busy cores cost far more than they save).
    """
    import cvxpy  # noqa: F401  (loads the conic solvers' BLAS, so that the thread limit covers it)

    with single_blas_thread(refresh=True):
        return _identify(dynamics, strategy, constraints, options)


def _identify(dynamics, strategy, constraints, options: dict) -> Identification:
    opts = IdentifyOptions.from_kwargs(options)
    _check_inputs(dynamics, strategy, constraints)
    kinds = ["box", "psd"] if opts.constraint_set == "auto" else [opts.constraint_set]
    stages = None
    for j, kind in enumerate(kinds):
        last = j == len(kinds) - 1
        stages = solve_stages(
            dynamics, strategy, opts, kind, fail_fast=not last or opts.joint_fallback
        )
        if stages is not None:
            break
    if stages is None:
        stages = solve_joint(dynamics, strategy, opts, kinds[-1])
    result = finish_identification(dynamics, strategy, constraints, opts, stages)
    if not (opts.verify and result.success):
        return result
    # Small stage residuals can still be amplified by ill-conditioned stages (large gains): check that
    # the identified costs (with lbar, which carries the dual) reproduce the observed policy and the mean
    # trajectory it produces.
    dev = _policy_deviation(dynamics, _lbar_costs(stages, result), strategy)
    if dev > REPRODUCE_TOL and opts.joint_fallback and stages["method"] != "joint":
        try:
            joint = solve_joint(
                dynamics, strategy, opts, stages["kind"] if stages["kind"] in kinds else kinds[-1]
            )
        except SolverError:
            joint = None
        if (
            joint is not None
            and _policy_deviation(dynamics, _lbar_costs(joint), strategy) <= REPRODUCE_TOL
        ):
            return finish_identification(dynamics, strategy, constraints, opts, joint)
    if dev > REPRODUCE_TOL:
        msg = (
            f"the identified costs do not reproduce the observed equilibrium: relative deviation {dev:.3g} > "
            f"{REPRODUCE_TOL:g} after re-solving (ill-conditioned stages amplify the stage residuals)"
        )
        result = replace(result, success=False, message=msg)
    return result


def _lbar_costs(stages: dict, result: Identification | None = None):
    """The stage results' costs with lbar as the linear terms (the augmented, unconstrained game):
    the result's own costs when its dual is zero (then l = lbar), else built anew; None if the
    stage results are not admissible costs."""
    if result is not None and not np.any(result.lam):
        return result.costs
    try:
        return QuadraticCosts(stages["Q"], stages["lbar"], stages["R"])
    except ValueError:
        return None


#: Largest relative deviation, after re-solving, of the policy, the mean states or the mean inputs
#: that ``identify`` accepts as reproduced.
REPRODUCE_TOL = 1e-6


def _policy_deviation(dyn, costs: QuadraticCosts | None, strategy: AffineStrategy) -> float:
    """Largest relative deviation of the Nash equilibrium of ``costs`` (Q, lbar, R) from the
    observation (inf if unsolvable): of the stacked policy [K, alpha], and of the mean states and
    mean inputs it produces (the measures of :func:`~ilqg_envs.core.inverse.reproduction_errors`).
    """
    from ..nash import solve_nash

    if costs is None:
        return float("inf")
    try:
        hat = solve_nash(LQGame(dyn, costs)).strategy
        (xa, ua), (xb, ub) = _mean_path(dyn, strategy), _mean_path(dyn, hat)
    except (SolverError, ValueError):
        return float("inf")

    def rel(b, a):
        return float(np.linalg.norm(b - a) / max(np.linalg.norm(a), 1e-300))

    return max(
        rel(
            np.concatenate([hat.K_all.ravel(), hat.alpha_all.ravel()]),
            np.concatenate([strategy.K_all.ravel(), strategy.alpha_all.ravel()]),
        ),
        rel(xb, xa),
        rel(ub, ua),
    )


def _mean_path(dyn, strategy: AffineStrategy):
    """(mean states (T+1, n), mean inputs (T, M)) under ``strategy``: the means of
    :func:`~ilqg_envs.core.evaluate.propagate` without its covariances."""
    F, beta = closed_loop(dyn, strategy)
    mu = np.empty((dyn.T + 1, dyn.n_states))
    mu[0] = dyn.mu0
    for t in range(dyn.T):
        mu[t + 1] = F[t] @ mu[t] - beta[t]
    if not np.all(np.isfinite(mu)):
        raise SolverError("identify: the mean trajectory of the re-solved policy is not finite")
    u = -np.einsum("tmn,tn->tm", strategy.K_all, mu[:-1]) - strategy.alpha_all
    return mu, u


def finish_identification(dyn, st, constraints, opts: IdentifyOptions, S: dict) -> Identification:
    """The :class:`Identification` of the stage results ``S``: their report, the dual step and l."""
    lbar = S["lbar"]
    messages = []
    bad = np.argwhere(S["rel"] > opts.residual_tol)
    if bad.size:
        k, i = (int(v) for v in bad[np.argmax(S["rel"][tuple(bad.T)])])
        messages.append(
            f"{len(bad)} stage QP(s) not explained: largest relative residual {S['rel'][k, i]:.3g} > residual_tol "
            f"{opts.residual_tol:g} at t = {k + 1}, player {i} (no cost with Q >= 0, R > 0 in the "
            f"'{S['kind']}' set explains the observed policy there; {S['method']} pass)"
        )
    dual = dual_step(dyn, st, constraints, opts, S, explained=not bad.size)
    messages += dual.messages
    lam, l, dual_method, dual_status = dual.lam, dual.l, dual.method, dual.status
    active, gobs, lcp_res = dual.active, dual.observed_constraint_values, dual.lcp_residual
    costs = QuadraticCosts(S["Q"], l, S["R"])
    return Identification(
        costs=costs,
        lbar=tuple(lbar),
        lam=lam,
        dynamics=dyn,
        constraints=constraints,
        strategy=st,
        P=S["P"],
        zeta=S["zeta"],
        qp_residuals=S["res"],
        qp_relative_residuals=S["rel"],
        qp_status=S["status"],
        constraint_set=S["kind"],
        stage_method=S["method"],
        dual_method=dual_method,
        dual_status=dual_status,
        active=active,
        active_tol=opts.active_tol,
        observed_constraint_values=gobs,
        lcp_residual=lcp_res,
        success=not messages,
        message="; ".join(messages),
        options=opts,
    )
