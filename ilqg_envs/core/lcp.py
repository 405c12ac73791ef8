"""Exact solvers for the linear complementarity problem LCP(M, q) with a general square M.

    find z >= 0 such that w = M z + q >= 0 and z'w = 0.

The generalized Nash equilibrium of a game with shared constraints is such an LCP (Section II,
eqs. (8) and (10): z = lambda, M = -C~, q = -d~), and C~ is in
general neither symmetric nor definite (Remark 1), so a convex QP does not solve it.  Two
methods:

* ``"lemke"`` (default): Lemke's complementary pivoting algorithm with the covering vector
  e = (1, ..., 1) [Cottle, Pang & Stone, *The Linear Complementarity Problem*, Sec. 4.4].
  **Anti-cycling rule:** the lexicographic minimum ratio test.  Among the rows that tie in the
  ordinary ratio rhs_i / c_i, the leaving row is the one whose row of [rhs, B^{-1}] divided by
  c_i is lexicographically smallest (B^{-1} is the inverse of the current basis, read off the
  tableau's w-columns).  The rows of B^{-1} are linearly independent, so the choice is unique,
  every basis stays lexicographically feasible, and no basis repeats: the method terminates in
  finitely many pivots even on degenerate problems.  When the artificial variable z0 ties for
  leaving it is chosen (the usual rule, which ends the run).  The final basis is then re-solved
  from the original data, so the returned z is exact to round-off rather than carrying the
  tableau's accumulated error; that solve is reduced exactly to the |S| x |S| block of M on
  the basic z's (S), since the basic w's enter B x_B = q as identity columns.  Cost: each pivot
  is one rank-one update of the n x (2n + 2) tableau, O(n^2); the ratio test reads the tableau
  (B^{-1} is its w-block), and no n x n system is solved anywhere.
  Lemke ends either with a solution or on a secondary ray.  For copositive-plus M (e.g. positive
  semidefinite) a ray proves that no solution exists; for a general M it proves nothing, so
  callers such as :func:`ilqg_envs.core.gne.solve_gne` fall back to ``"milp"``.
* ``"milp"``: a mixed-integer feasibility formulation solved by HiGHS
  (:func:`scipy.optimize.milp`): binary y_i selects z_i = 0 or w_i = 0 through big-M bounds
  0 <= z <= U y, 0 <= w <= W (1 - y).  Exact for every M as long as some solution has
  z <= U (``bound``, reported; a solution at the bound is flagged), but much slower (seconds
  for a few dozen rows).  Its solution is refined on its support like Lemke's.  The search is
  bounded by a number of branch-and-bound nodes (``node_limit``, default
  :data:`MILP_NODE_LIMIT`), so whether it answers does not depend on the machine's speed or
  load; a wall-clock limit is only set when the caller asks for one, and reaching it raises
  :class:`~ilqg_envs.errors.SolverTimeoutError` rather than returning a result.

Both return an :class:`LCPResult` with a status string and the residuals; neither silently
returns garbage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, GameDimensionError, InvalidGameError, SolverTimeoutError

__all__ = [
    "LCPResult",
    "solve_lcp",
    "lcp_residuals",
    "lemke",
    "lcp_milp",
    "infeasible_rows",
    "MILP_NODE_LIMIT",
]

#: Statuses an :class:`LCPResult` can carry.
STATUSES = (
    "solved",
    "ray_termination",
    "max_iterations",
    "infeasible",
    "bound_reached",
    "node_limit",
    "solver_failed",
)

#: Branch-and-bound nodes the MILP may explore (the paper's example, O = 40, takes 2698).
MILP_NODE_LIMIT = 10_000


@dataclass(frozen=True, eq=False)
class LCPResult:
    """The outcome of an LCP solve.

    Attributes:
        z: (n,) the solution (meaningful when ``status == "solved"``; the last iterate otherwise).
        w: (n,) ``M z + q``.
        status: one of ``"solved"``, ``"ray_termination"`` (Lemke stopped on a secondary ray),
            ``"max_iterations"``, ``"infeasible"`` (MILP proved no solution with z <= bound),
            ``"bound_reached"`` (MILP solution touches the big-M bound), ``"node_limit"`` (the
            MILP explored its node limit without a solution), ``"solver_failed"``.
        method: ``"lemke"``, ``"milp"`` or ``"trivial"`` (q >= 0, so z = 0).
        iterations: pivots (Lemke) or branch-and-bound nodes (MILP).
        complementarity: max_i |z_i w_i|.
        feasibility: max(0, -min z, -min w), the largest sign violation.
        basis: indices of the basic variables of Lemke's final tableau (0..n-1 are w, n..2n-1
            are z, 2n is z0), or ``None``.
    """

    z: np.ndarray
    w: np.ndarray
    status: str
    method: str
    iterations: int
    complementarity: float
    feasibility: float
    basis: tuple | None = None

    @property
    def success(self) -> bool:
        return self.status == "solved"


def _check_lcp(M, q):
    try:
        M = np.asarray(M, dtype=np.float64)
        q = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidGameError(f"M, q: expected real arrays ({exc})") from None
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise GameDimensionError(f"M: expected a square matrix (n, n), found shape {M.shape}")
    if q.shape != (M.shape[0],):
        raise GameDimensionError(f"q: expected shape ({M.shape[0]},), found {q.shape}")
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(q))):
        which = "M" if not np.all(np.isfinite(M)) else "q"
        raise InvalidGameError(f"{which}: expected finite values, found NaN or inf")
    return M, q


def lcp_residuals(M, q, z) -> tuple[np.ndarray, float, float]:
    """(w = M z + q, complementarity max|z_i w_i|, feasibility max(0, -min z, -min w))."""
    w = M @ z + q
    if z.size == 0:
        return w, 0.0, 0.0
    comp = float(np.max(np.abs(z * w)))
    feas = float(max(0.0, -z.min(), -w.min()))
    return w, comp, feas


def _result(M, q, z, status, method, iterations, basis=None) -> LCPResult:
    w, comp, feas = lcp_residuals(M, q, z)
    return LCPResult(z, w, status, method, int(iterations), comp, feas, basis)


def _lexmin_rows(
    cand: np.ndarray,
    col: np.ndarray,
    tab: np.ndarray,
    key_cols,
    tie: float,
    prefer: int | None = None,
) -> int:
    """Lexicographic minimum ratio test over rows ``cand`` (all with col > 0).

    The keys are the tableau columns ``key_cols`` in order, [rhs, B^{-1}[:, 0], ...] (read from the
    tableau, no solve); ties in a key (within ``tie`` relative) are broken by the next, so a key is
    only read while rows still tie.  ``prefer`` (the row of z0) wins any tie in the first key.
    """
    for k, c in enumerate(key_cols):
        ratios = tab[cand, c] / col[cand]
        mn = ratios.min()
        cand = cand[ratios <= mn + tie * max(1.0, abs(mn))]
        if k == 0 and prefer is not None and prefer in cand:
            return int(prefer)
        if cand.size == 1:
            return int(cand[0])
    return int(cand[0])


def _pivot(tab: np.ndarray, r: int, c: int) -> None:
    """One Gauss-Jordan pivot on (r, c), in place: O(rows x columns), touching only the rows that change."""
    tab[r] /= tab[r, c]
    col = tab[:, c].copy()
    col[r] = 0.0
    rows = np.flatnonzero(col)
    if rows.size == col.size:
        tab -= np.outer(col, tab[r])
    elif rows.size:
        tab[rows] -= np.outer(col[rows], tab[r])


def _resolve_basis(M: np.ndarray, q: np.ndarray, basis: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """z of the final basis recomputed from the original data (z0 nonbasic), on the z-part only.

    The basis matrix B has the columns e_j of the basic w_j (j in W) and -M[:, s] of the basic z_s
    (s in S), so B x_B = q splits: the rows outside W give the |S| x |S| system
    M[R, S] z_S = -q_R (R = the rows outside W), and w_W = q_W + M[W, S] z_S needs no solve.  This
    is the full n x n solve B x_B = q reduced exactly, at the cost of |S|^3 instead of n^3 (and no
    multithreaded BLAS call on a large matrix).  ``rhs`` (the tableau's, unscaled) is the fallback
    if that block is singular.
    """
    n = q.size
    zmask = (basis >= n) & (basis < 2 * n)
    S = basis[zmask] - n
    z = np.zeros(n)
    if S.size == 0:
        return z
    in_w = np.zeros(n, dtype=bool)
    in_w[basis[basis < n]] = True
    R = np.flatnonzero(~in_w)
    try:
        if R.size != S.size:
            raise np.linalg.LinAlgError
        z[S] = np.linalg.solve(M[np.ix_(R, S)], -q[R])
    except np.linalg.LinAlgError:
        z[S] = rhs[zmask]
    return np.maximum(z, 0.0)


def lemke(
    M, q, max_iter: int | None = None, pivot_tol: float = 1e-11, tie_tol: float = 1e-10
) -> LCPResult:
    """Lemke's algorithm with the lexicographic anti-cycling rule (see the module docstring).

    Args:
        M: (n, n) any real square matrix.  q: (n,).
        max_iter: pivot limit (default 50 (n + 1)).
        pivot_tol: entries of the entering column at most this (relative to the column's
            largest entry) are treated as zero in the ratio test.
        tie_tol: relative tolerance for ties in the lexicographic ratio test.

    Returns:
        :class:`LCPResult`; ``status`` is ``"solved"``, ``"ray_termination"`` or ``"max_iterations"``.
    """
    M, q = _check_lcp(M, q)
    n = q.size
    if n == 0 or np.all(q >= 0):
        return _result(M, q, np.zeros(n), "solved", "trivial", 0)
    max_iter = 50 * (n + 1) if max_iter is None else int(max_iter)
    scale = max(1.0, float(np.abs(M).max()), float(np.abs(q).max()))
    # tableau columns: w (0..n-1) | z (n..2n-1) | z0 (2n) | rhs (2n+1);  I w - M z - e z0 = q
    tab = np.zeros((n, 2 * n + 2))
    tab[:, :n] = np.eye(n)
    tab[:, n : 2 * n] = -M / scale
    tab[:, 2 * n] = -1.0
    tab[:, 2 * n + 1] = q / scale
    basis = np.arange(n)
    z0 = 2 * n

    # z0 enters; the leaving row is the lexicographic minimum of the rows of [q, I]
    rows = np.arange(n)
    key_cols = [2 * n + 1, *range(n)]
    r = _lexmin_rows(rows, np.ones(n), tab, key_cols, tie_tol)
    leaving = basis[r]
    _pivot(tab, r, z0)
    basis[r] = z0
    status = "max_iterations"
    it = 1
    while it < max_iter:
        entering = (
            leaving + n if leaving < n else leaving - n
        )  # complement of the variable that left
        col = tab[:, entering]
        cmax = np.abs(col).max()
        cand = np.flatnonzero(col > pivot_tol * max(cmax, 1e-300))
        if cand.size == 0:
            status = "ray_termination"
            break
        z0_row = np.flatnonzero(basis == z0)
        prefer = int(z0_row[0]) if z0_row.size else None
        r = _lexmin_rows(cand, col, tab, key_cols, tie_tol, prefer)
        leaving = basis[r]
        _pivot(tab, r, entering)
        basis[r] = entering
        it += 1
        if leaving == z0:
            status = "solved"
            break

    z = np.zeros(n)
    if status == "solved":
        z = _resolve_basis(M, q, basis, tab[:, 2 * n + 1] * scale)
    else:
        zmask = (basis >= n) & (basis < 2 * n)
        z[basis[zmask] - n] = np.maximum(tab[zmask, 2 * n + 1] * scale, 0.0)
    return _result(M, q, z, status, "lemke", it, tuple(int(b) for b in basis))


def lcp_milp(
    M,
    q,
    bound: float | None = None,
    node_limit: int = MILP_NODE_LIMIT,
    time_limit: float | None = None,
) -> LCPResult:
    """The LCP as a mixed-integer feasibility problem solved by HiGHS (see the module docstring).

    Args:
        M: (n, n).  q: (n,).
        bound: the big-M bound U on z (default 1e3 max(1, |q|_inf) / max|M|).
        node_limit: branch-and-bound nodes HiGHS may explore (deterministic).
        time_limit: seconds, or None (default) for no wall-clock limit.

    Returns:
        :class:`LCPResult` with status ``"solved"``, ``"infeasible"`` (no solution with z <= U),
        ``"bound_reached"``, ``"node_limit"`` or ``"solver_failed"``.

    Raises:
        SolverTimeoutError: ``time_limit`` was reached first (it says how many nodes were
            explored and whether a feasible point had been found).
    """
    from scipy.optimize import Bounds, LinearConstraint, milp

    M, q = _check_lcp(M, q)
    n = q.size
    if isinstance(node_limit, bool) or not isinstance(node_limit, int) or node_limit < 1:
        raise ConfigError(f"node_limit: expected an int >= 1, found {node_limit!r}")
    if time_limit is not None and not (isinstance(time_limit, (int, float)) and time_limit > 0):
        raise ConfigError(f"time_limit: expected None or a number > 0, found {time_limit!r}")
    if n == 0 or np.all(q >= 0):
        return _result(M, q, np.zeros(n), "solved", "trivial", 0)
    mmax = float(np.abs(M).max())
    U = 1e3 * max(1.0, float(np.abs(q).max())) / max(mmax, 1e-12) if bound is None else float(bound)
    Wb = q + np.clip(M, 0.0, None).sum(axis=1) * U  # an upper bound of w over 0 <= z <= U
    Wb = np.maximum(Wb, 0.0)
    # variables [z (n), y (n)];  w = M z + q >= 0;  z <= U y;  M z + q <= Wb (1 - y)
    I = np.eye(n)
    A = np.vstack(
        [
            np.hstack([M, np.zeros((n, n))]),
            np.hstack([I, -U * I]),
            np.hstack([M, np.diag(Wb)]),
        ]
    )
    lb = np.concatenate([-q, np.full(n, -np.inf), np.full(n, -np.inf)])
    ub = np.concatenate([np.full(n, np.inf), np.zeros(n), Wb - q])
    res = milp(
        c=np.zeros(2 * n),
        constraints=LinearConstraint(A, lb, ub),
        integrality=np.concatenate([np.zeros(n), np.ones(n)]),
        bounds=Bounds(np.zeros(2 * n), np.concatenate([np.full(n, U), np.ones(n)])),
        options=_highs_options(node_limit, time_limit),
    )
    nodes = int(getattr(res, "mip_node_count", 0) or 0)
    if "time limit reached" in str(res.message).lower():
        raise SolverTimeoutError(
            f"lcp_milp: gave up at the time limit of {time_limit:g} s after {nodes} "
            f"branch-and-bound nodes, {'with' if res.x is not None else 'without'} a feasible point "
            f"(HiGHS: {res.message})",
            float(time_limit),
            {"nodes": nodes, "feasible_point": res.x is not None},
        )
    if res.status == 2:
        return _result(M, q, np.zeros(n), "infeasible", "milp", nodes)
    if res.x is None:
        # HiGHS reports its node limit as "Solution limit reached" (scipy's status 4) or status 1
        hit_limit = res.status == 1 or "limit reached" in str(res.message).lower()
        status = "node_limit" if hit_limit else "solver_failed"
        return _result(M, q, np.zeros(n), status, "milp", nodes or (node_limit if hit_limit else 0))
    z = np.clip(res.x[:n], 0.0, None)
    # refine on the support S = {z > 0}: solve (M z + q)_S = 0 with z outside S fixed at zero
    S = np.flatnonzero(z > 1e-9 * max(1.0, U))
    if S.size:
        zS = np.linalg.lstsq(M[np.ix_(S, S)], -q[S], rcond=None)[0]
        z_ref = np.zeros(n)
        z_ref[S] = zS
        if np.all(zS >= 0):
            _, c_ref, f_ref = lcp_residuals(M, q, z_ref)
            _, c_old, f_old = lcp_residuals(M, q, z)
            if max(c_ref, f_ref) <= max(c_old, f_old):
                z = z_ref
    status = "bound_reached" if np.any(z >= U * (1 - 1e-9)) else "solved"
    return _result(M, q, z, status, "milp", nodes)


def _highs_options(node_limit: int, time_limit: float | None) -> dict:
    options = {"node_limit": int(node_limit), "presolve": True}
    if time_limit is not None:
        options["time_limit"] = float(time_limit)
    return options


def solve_lcp(M, q, method: str = "lemke", **options) -> LCPResult:
    """Solve LCP(M, q): z >= 0, w = M z + q >= 0, z'w = 0, for a general square M.

    Args:
        M: (n, n).  q: (n,).
        method: ``"lemke"`` (default, exact pivoting with lexicographic anti-cycling),
            ``"milp"`` (big-M mixed-integer formulation, HiGHS) or ``"auto"`` (Lemke, then the
            MILP if Lemke ends on a ray or the iteration limit).
        **options: passed to :func:`lemke` or :func:`lcp_milp`.

    Returns:
        :class:`LCPResult` (check ``.status`` / ``.success`` and the residuals).
    """
    if method == "lemke":
        return lemke(M, q, **options)
    if method == "milp":
        return lcp_milp(M, q, **options)
    if method == "auto":
        out = lemke(M, q)
        return out if out.success else lcp_milp(M, q, **options)
    raise ConfigError(f"method: expected 'lemke', 'milp' or 'auto', found {method!r}")


def infeasible_rows(A: np.ndarray, b: np.ndarray, nonneg: bool, tol: float = 1e-9) -> list[int]:
    """Rows of A x <= b that cannot hold together, from a Farkas certificate (empty if feasible).

    The system (with x >= 0 if ``nonneg``, x free otherwise) is infeasible iff some y >= 0 has
    A'y >= 0 (A'y = 0 for free x) and b'y < 0.  The simplex vertex of
    min b'y s.t. those conditions, sum y = 1 (HiGHS) has a small support: the rows returned.
    """
    from scipy.optimize import linprog

    O, k = A.shape
    ones = np.ones((1, O))
    kw = (
        dict(A_ub=-A.T, b_ub=np.zeros(k))
        if nonneg
        else dict(A_eq=np.vstack([A.T, ones]), b_eq=np.concatenate([np.zeros(k), [1.0]]))
    )
    if nonneg:
        kw.update(A_eq=ones, b_eq=[1.0])
    res = linprog(b, bounds=[(0, None)] * O, method="highs-ds", **kw)
    if res.status != 0 or res.fun >= -tol * (1.0 + np.abs(b).max()):
        return []
    return [int(o) for o in np.flatnonzero(res.x > tol)]
