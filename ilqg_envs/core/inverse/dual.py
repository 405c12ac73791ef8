"""The dual step: the identified lbar = l + C'lambda separated into the shared dual lambda >= 0
(O,) and the linear costs l (docs/derivations.md, "The dual step").

``dual="nnls"`` (ours): lambda supported on the constraints active along the observed mean,
fitted by non-negative least squares of the stacked lbar^i on C'lambda (:func:`nnls_dual`), and
kept only if the identified constrained game reproduces the observed equilibrium
(:func:`reproduces`).  ``dual="paper"``: the LCP of eq. (12), the generalized Nash multiplier of
the identified game with l = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InfeasibleConstraintsError, SolverError
from ..evaluate import propagate
from ..game import LQGame, QuadraticCosts
from .options import IdentifyOptions

__all__ = ["DualStep", "dual_step"]


def nnls_dual(A: np.ndarray, b: np.ndarray, solver: str) -> tuple[np.ndarray, str]:
    """min ||A x - b|| over x >= 0: bounded-variable least squares, verified by its KKT conditions."""
    from scipy.optimize import lsq_linear

    def kkt_ok(x):
        grad = A.T @ (A @ x - b)
        tol = 1e-9 * max(
            1.0, np.linalg.norm(A) * (np.linalg.norm(b) + np.linalg.norm(A) * np.linalg.norm(x))
        )
        pos = x > 0
        return bool(
            np.all(x >= 0) and np.all(np.abs(grad[pos]) <= tol) and np.all(grad[~pos] >= -tol)
        )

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


def reproduces(dyn, S, lbar, lam, constraints, st, tol: float = 1e-7) -> bool:
    """Does solve_gne of the identified game (l = lbar - C'lam) return the observed policy?"""
    from ..gne import solve_gne

    shift = np.einsum("o,otn->tn", lam, constraints.C)
    try:
        costs = QuadraticCosts(S["Q"], tuple(lb - shift for lb in lbar), S["R"])
        hat = solve_gne(LQGame(dyn, costs, constraints)).strategy
    except (InfeasibleConstraintsError, SolverError):
        return False
    ref = np.concatenate([st.K_all.reshape(-1), st.alpha_all.reshape(-1)])
    new = np.concatenate([hat.K_all.reshape(-1), hat.alpha_all.reshape(-1)])
    return bool(np.linalg.norm(new - ref) <= tol * max(np.linalg.norm(ref), 1e-12))


@dataclass(frozen=True, eq=False)
class DualStep:
    """The dual step's result: lam (O,), l (tuple of N arrays (T, n)) = lbar - C'lam, and its report.

    Attributes: lam, l, method (``"nnls"``, ``"paper"`` or ``"none"``), status, active (O,) bool,
    observed_constraint_values (O,), lcp_residual (max_o |lam_o g_o|), messages (what failed).
    """

    lam: np.ndarray
    l: tuple
    method: str
    status: str
    active: np.ndarray
    observed_constraint_values: np.ndarray
    lcp_residual: float
    messages: tuple


def dual_step(dyn, st, constraints, opts: IdentifyOptions, S: dict, explained: bool) -> DualStep:
    """Separate the identified lbar = l + C'lambda into lambda >= 0 and l (``opts.dual``).

    Why any lambda >= 0 on the active set is consistent, and how the two methods choose one:
    docs/derivations.md, "The dual step".

    ``S`` holds the stage results (``Q``, ``lbar``, ``R``); ``explained`` says every stage was
    explained (the verification re-solve is skipped otherwise).
    """
    from ..gne import active_mask, row_scale, solve_gne

    N, T, n = dyn.n_players, dyn.T, dyn.n_states
    lbar = S["lbar"]
    messages = []
    if constraints is None or constraints.n_constraints == 0:
        lam = np.zeros(0)
        dual_method, dual_status, active, gobs, lcp_res = (
            "none",
            "trivial",
            np.zeros(0, bool),
            np.zeros(0),
            0.0,
        )
        l = lbar
    else:
        mean = propagate(dyn, st).mean_states
        gobs = constraints.values(mean)
        active = active_mask(constraints, mean, gobs, opts.active_tol)
        violated = np.flatnonzero(gobs > opts.active_tol * row_scale(constraints, mean))
        if violated.size:
            messages.append(
                f"the observed mean trajectory violates constraint rows {violated.tolist()} "
                f"(max g = {gobs.max():.3g}); no constrained game has it as an equilibrium"
            )
        dual_method = opts.dual
        O = constraints.n_constraints
        lam = np.zeros(O)
        if opts.dual == "nnls":
            idx = np.flatnonzero(active)
            if idx.size == 0:
                dual_status = "trivial"
            else:
                A = np.concatenate(
                    [np.moveaxis(constraints.C[idx], 0, -1).reshape(T * n, idx.size)] * N
                )
                b = np.concatenate([lb.reshape(-1) for lb in lbar])
                x, dual_status = nnls_dual(A, b, opts.solver)
                lam[idx] = x
            if dual_status not in ("optimal", "trivial"):
                messages.append(f"dual step: {dual_status}")
            elif opts.verify and idx.size and explained and not violated.size and np.any(lam > 0):
                # the identified constrained game may have several generalized equilibria (-C~ need not
                # be a P-matrix); keep this lambda only if the LCP solve returns the observed one
                if not reproduces(dyn, S, lbar, lam, constraints, st):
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
    return DualStep(lam, tuple(l), dual_method, dual_status, active, gobs, lcp_res, tuple(messages))
