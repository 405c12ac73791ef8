"""The exact PSD stage problem of eq. (11), one player per Clarabel solve, players in threads
(the conic path: ``stage_solver="conic"``, and the players the Newton solver leaves unsolved).

For player i at stage t the exact problem (docs/derivations.md, "Identification") is

    min ||theta||  s.t.  M_t^i [theta; 1] = 0,  Q_t >= 0,  R_{t-1} - tau I >= 0,

with theta = [vec Q_t, lbar_t, vec R_{t-1}] and M scaled to unit Frobenius norm.  The N players'
problems are separable, so they are solved one by one, directly with Clarabel (no cvxpy), and in
parallel: Clarabel releases the GIL while it iterates, so the players of one stage run on
different cores (:func:`solve_exact_psd`, one :class:`StagePool` for all stages of a pass).  The
cvxpy formulation in :mod:`.stage_problems` remains for the box set, the penalty problem, other
solvers and caller-given solver options.

Coordinates: x = [svec Q (n(n+1)/2), lbar (n), svec R (m(m+1)/2)] with Clarabel's svec (upper
triangle, column by column, off-diagonal entries times sqrt 2), so that ||x|| = ||theta|| (the
Frobenius norms of Q and R) and the PSD cones act on x's blocks with the identity.  The objective
is 1/2 ||x||^2, which has the same minimiser as ||x|| (with the norm itself, as a second-order
cone, when Clarabel does not converge on the square: :func:`_solve_one`).  The optimum is degenerate (Q has zero
eigenvalues, R eigenvalues at tau), so this formulation and cvxpy's agree in the objective to the
solver's tolerance but not exactly in theta (docs/solver-speed.md); both are polished and
checked by the same residual and reproduction tests afterwards.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from functools import cache

import numpy as np

from .stage_matrix import theta_basis

__all__ = ["solve_exact_psd", "default_threads", "StagePool", "CLARABEL_STATUS"]

#: Clarabel's statuses, as cvxpy names them (the names ``identify`` reports in ``qp_status``).
CLARABEL_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate"}


def default_threads(n_players: int) -> int:
    """Threads for one stage: one per player, at most the cores this process may use."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(n_players, cores))


@cache
def _template(n: int, m: int):
    """The data of one player's problem that does not depend on M: T with theta = T x (without the
    trailing 1), P, the cone rows, the cones' b.

    T is :func:`~.stage_matrix.theta_basis` (the same upper-triangle order) with the off-diagonal
    columns divided by sqrt 2: Clarabel's svec holds sqrt 2 X_ij off the diagonal.
    """
    import scipy.sparse as sp

    D, pn, pm = theta_basis(n, m)
    sq, sr = len(pn), len(pm)
    nx = sq + n + sr
    off = np.array([i != j for i, j in pn] + [False] * n + [i != j for i, j in pm])
    T = D * np.where(off, 1.0 / np.sqrt(2.0), 1.0)
    T.flags.writeable = False
    cone_coords = np.r_[0:sq, sq + n : nx]  # svec Q and svec R: s = -(-x) on those coordinates
    A_cones = -sp.identity(nx, format="csr")[cone_coords].tocsc()
    svec_eye = np.array([1.0 if i == j else 0.0 for i, j in pm])
    return dict(
        T=T,
        P=sp.identity(nx, format="csc"),
        A_cones=A_cones,
        svec_eye=svec_eye,
        sq=sq,
        sr=sr,
        nx=nx,
    )


def _unpack(x, n: int, m: int, tpl):
    full = tpl["T"] @ x
    Q = full[: n * n].reshape(n, n, order="F")
    lb = full[n * n : n * n + n].copy()
    R = full[n * n + n :].reshape(m, m, order="F")
    return 0.5 * (Q + Q.T), lb, 0.5 * (R + R.T)


def _problem_data(M: np.ndarray, n: int, m: int, tau: float, tpl):
    """A (sparse), b and the cones of {M [theta; 1] = 0, Q >= 0, R - tau I >= 0} in x (s = b - A x)."""
    import clarabel
    import scipy.sparse as sp

    A = sp.vstack([sp.csc_matrix(M[:, :-1] @ tpl["T"]), tpl["A_cones"]], format="csc")
    b = np.concatenate([-M[:, -1], np.zeros(tpl["sq"]), -tau * tpl["svec_eye"]])
    cones = [
        clarabel.ZeroConeT(M.shape[0]),
        clarabel.PSDTriangleConeT(n),
        clarabel.PSDTriangleConeT(m),
    ]
    return A, b, cones


def _clarabel(P, q, A, b, cones):
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    return np.asarray(sol.x), str(sol.status)


def _solve_one(M: np.ndarray, n: int, m: int, tau: float):
    """One player's exact problem: ((Q, lbar, R), status) or (None, status).

    First with the objective 1/2 ||x||^2 (a QP objective on the cones: the fastest form).  Near
    the degenerate optimum Clarabel sometimes stops one step short ("AlmostSolved", ~1 stage in
    40 of the test games); then the same problem is solved as min t s.t. ||x|| <= t (a
    second-order cone, cvxpy's form of the norm objective), which converged on every stage tried,
    and its answer and status are the ones returned.
    """
    import clarabel
    import scipy.sparse as sp

    tpl = _template(n, m)
    M = M / max(np.linalg.norm(M), 1e-300)
    A, b, cones = _problem_data(M, n, m, tau, tpl)
    nx = tpl["nx"]
    x, raw = _clarabel(tpl["P"], np.zeros(nx), A, b, cones)
    if raw != "Solved":  # the epigraph form: variables [x, t], (t, x) in the second-order cone
        A_soc = sp.vstack(
            [
                sp.hstack([A, sp.csc_matrix((A.shape[0], 1))]),
                sp.hstack([sp.csc_matrix((1, nx)), -sp.identity(1)]),
                sp.hstack([-sp.identity(nx), sp.csc_matrix((nx, 1))]),
            ],
            format="csc",
        )
        b_soc = np.concatenate([b, np.zeros(1 + nx)])
        q = np.zeros(nx + 1)
        q[-1] = 1.0
        xt, raw = _clarabel(
            sp.csc_matrix((nx + 1, nx + 1)),
            q,
            A_soc,
            b_soc,
            cones + [clarabel.SecondOrderConeT(nx + 1)],
        )
        x = xt[:nx]
    status = CLARABEL_STATUS.get(raw)
    if status is None:
        return None, raw
    return _unpack(x, n, m, tpl), status


class StagePool:
    """One thread pool for all the stages of a pass, started at its first parallel use (starting
    a pool per stage cost more than the threads saved) and shut down on leaving the ``with``."""

    def __init__(self, threads: int):
        self.threads = threads
        self._pool = None

    def map(self, fn, jobs) -> list:
        """[fn(job) for job in jobs], in the pool's threads when there are several jobs."""
        if self.threads <= 1 or len(jobs) <= 1:
            return [fn(job) for job in jobs]
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=self.threads)
        return list(self._pool.map(fn, jobs))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


def solve_exact_psd(Ms, n: int, dims, tau: float, threads: int = 1, pool: StagePool | None = None):
    """The N players' exact PSD problems of one stage.

    Args:
        Ms: N arrays (m_i (n + 1), n^2 + n + m_i^2 + 1), the stage matrices M_t^i.
        n: number of states.  dims: the input sizes m_i.  tau: R's eigenvalue floor.
        threads: players solved at once (1: one after the other in this thread), when no
            ``pool`` is given.  pool: a :class:`StagePool` shared by the stages of a pass.

    Returns:
        (solutions, status): the list of N (Q (n, n), lbar (n,), R (m, m)) and the worst status
        (``"optimal"`` or ``"optimal_inaccurate"``), or (None, status) when some player's problem
        has no solution (status: Clarabel's, e.g. ``"PrimalInfeasible"``).
    """
    jobs = [(M, n, m, tau) for M, m in zip(Ms, dims)]
    if pool is None:
        with StagePool(threads) as own:
            out = own.map(lambda job: _solve_one(*job), jobs)
    else:
        out = pool.map(lambda job: _solve_one(*job), jobs)
    for sol, status in out:
        if sol is None:
            return None, status
    worst = "optimal_inaccurate" if any(s == "optimal_inaccurate" for _, s in out) else "optimal"
    return [sol for sol, _ in out], worst
