"""The backward pass of Algorithm 1 with the PSD set and the Newton stage solver (the default).

The same pass as :func:`~.backward.solve_stages` with the conic solver (docs/derivations.md,
"Identification"), on stacked arrays: at each stage t = T..1 the players of equal input size are
solved at once by :func:`~.newton_psd.solve_stage_newton`, each started from its multipliers of
stage t + 1 moved on by half their change from stage t + 2 (the stages' data change smoothly from
one to the next: :meth:`_Group.start`), and folded into the earlier
stages' value parts in the augmented form of :mod:`ilqg_envs.core.nash`: with
Ft_t = [[F_t, -beta_t], [0, 1]] and X_t = [K_t | alpha_t],

    [P_t | zeta_t / 2] = [Q_t | lbar_t / 2] + [Delta_t | Omega_t / 2],
    [Delta_t | Omega_t / 2] = F_t' [P_{t+1} | zeta_{t+1} / 2] Ft_t + K_t' R_t X_t,

and the stage's constant C = B_{t-1}' [Delta_t | Omega_t / 2] Ft_{t-1}.  A player the Newton
solver leaves unsolved at a stage gets that stage's M_t^i (:func:`~.stage_matrix.stage_matrix`)
and the conic solver (:func:`~.stage_problems.conic_stage`: the exact problem, then the paper's
QP, each polished), and starts the next stage from a zero multiplier.

Newton's solutions satisfy the stage equations to round-off (relative residual at most
:data:`~.newton_psd.NEWTON_TOL`) and lie in the cones by construction, so they are not polished:
the least-squares polish exists to clean up an interior-point solver's tolerance.
"""

from __future__ import annotations

import numpy as np

from ..evaluate import closed_loop
from .direct_psd import StagePool, default_threads
from .newton_psd import solve_stage_newton
from .options import IdentifyOptions
from .stage_matrix import stage_matrix
from .stage_problems import StageResults, conic_stage, stage_bounds, stage_failure

__all__ = ["solve_stages_newton"]


def _sw(x):
    return np.swapaxes(x, -1, -2)


def augmented_closed_loop(F, beta) -> np.ndarray:
    """Ft (T, n+1, n+1) = [[F_t, -beta_t], [0, 1]]: z_{t+1} = Ft_t z_t for z = [x; 1] (mean)."""
    T, n = beta.shape
    Ft = np.zeros((T, n + 1, n + 1))
    Ft[:, :n, :n] = F
    Ft[:, :n, n] = -beta
    Ft[:, n, n] = 1.0
    return Ft


class _Group:
    """The players of one input size m, stacked (player axis after time): B (T, p, n, m),
    X (T, p, m, n+1), and what the pass fills: Q (T, p, n, n), lbar (T, p, n), R (T, p, m, m),
    Ptop (T+1, p, n, n+1) = [P_t | zeta_t / 2], res, rel (T, p), status (T, p)."""

    def __init__(self, dyn, st, players):
        T, n = dyn.T, dyn.n_states
        self.players = players
        p, m = len(players), dyn.input_dims[players[0]]
        self.B = np.stack([dyn.B[i] for i in players], axis=1)
        self.X = np.stack(
            [np.concatenate([st.K[i], st.alpha[i][..., None]], axis=-1) for i in players], axis=1
        )
        self.Q = np.zeros((T, p, n, n))
        self.lbar = np.zeros((T, p, n))
        self.R = np.zeros((T, p, m, m))
        self.Ptop = np.zeros((T + 1, p, n, n + 1))
        self.res = np.zeros((T, p))
        self.rel = np.zeros((T, p))
        self.status = np.full((T, p), "optimal", dtype=object)
        # the multipliers of the last two stages solved, and the sizes of the last one's terms
        self.Y = self.Y_prev = self.size = None

    def start(self):
        """The start of the next stage's multipliers: the last stage's, moved on by half the
        change from the stage before (the stages' data change smoothly; 9% fewer iterations on
        the authors' intersection than the last stage's alone)."""
        if self.Y is None or self.Y_prev is None:
            return self.Y
        return self.Y + 0.5 * (self.Y - self.Y_prev)

    def later_part(self, t: int, F, Ft) -> np.ndarray:
        """[Delta_t | Omega_t / 2] (p, n, n+1) from stage t + 1's values (zero at t = T)."""
        if t == self.Q.shape[0]:
            return np.zeros(self.Ptop.shape[1:])
        X = self.X[t]
        return F[t].T @ self.Ptop[t + 1] @ Ft[t] + _sw(X[..., :-1]) @ self.R[t] @ X

    def store(self, k: int, Q, lbar, R, D):
        """Stage t = k + 1's solution and its value [P_t | zeta_t / 2]."""
        self.Q[k], self.lbar[k], self.R[k] = Q, lbar, R
        self.Ptop[k + 1] = D
        self.Ptop[k + 1, :, :, :-1] += Q
        self.Ptop[k + 1, :, :, -1] += 0.5 * lbar


def solve_stages_newton(dyn, st, opts: IdentifyOptions, fail_fast: bool = False) -> dict | None:
    """The backward pass with the Newton stage solver (module docstring); the result dict of
    :func:`~.backward.solve_stages`, or None with ``fail_fast`` at the first stage some
    player's problem does not explain.

    Raises:
        SolverError: the paper's QP of a stage (for a player Newton left unsolved) ended without
            a solution: names the stage, the players and the solver status.
    """
    F, beta = closed_loop(dyn, st)
    Ft = augmented_closed_loop(F, beta)
    T, dims = dyn.T, dyn.input_dims
    tau, _ = stage_bounds(opts, dyn.n_states, dims)
    groups = [
        _Group(dyn, st, [i for i, mi in enumerate(dims) if mi == m])
        for m in sorted(set(dims), key=dims.index)
    ]
    threads = default_threads(dyn.n_players) if opts.threads is None else opts.threads
    with StagePool(threads) as pool:
        for t in range(T, 0, -1):
            k = t - 1
            for g in groups:
                D = g.later_part(t, F, Ft)
                C = _sw(g.B[k]) @ D @ Ft[k]
                sol = solve_stage_newton(g.B[k], Ft[k], g.X[k], C, tau, g.start(), g.size)
                Q, lbar, R = sol.Q, sol.lbar, sol.R
                g.res[k] = np.einsum("pij,pij->p", sol.E, sol.E)
                g.rel[k] = sol.relative
                g.Y_prev, g.Y, g.size = g.Y, sol.Y, sol.size
                todo = np.flatnonzero(~sol.converged)
                if todo.size and not _conic_fallback(
                    dyn, st, opts, g, t, todo, D, (F, beta), (Q, lbar, R), pool, fail_fast
                ):
                    return None
                g.store(k, Q, lbar, R, D)
                if fail_fast and g.rel[k].max() > opts.residual_tol:
                    return None
    return _results(dyn, groups, F, Ft)


def _conic_fallback(dyn, st, opts, g: _Group, t, todo, D, loop, sol, pool, fail_fast) -> bool:
    """The conic solver for the players ``todo`` (group indices) of stage t, written into ``sol``
    = (Q, lbar, R) and the group's reports; their next start is Y = 0.  When the paper's QP ends
    without a solution: False with ``fail_fast``, else a SolverError naming stage and status."""
    k, n = t - 1, dyn.n_states
    F, beta = loop
    Ms = []
    for j in todo:
        i = g.players[j]
        Delta, Omega = D[j, :, :n], 2.0 * D[j, :, n]
        Ms.append(
            stage_matrix(F[k], beta[k], st.K[i][k], st.alpha[i][k], dyn.B[i][k], Delta, Omega)
        )
    dims = [dyn.input_dims[g.players[j]] for j in todo]
    best, status = conic_stage(Ms, n, dims, opts, "psd", t, pool)
    if best is None:
        if fail_fast:
            return False
        raise stage_failure(t, "psd", status, opts, [g.players[j] for j in todo])
    Q, lbar, R = sol
    for j, b in zip(todo, best):
        g.rel[k, j], g.res[k, j], Q[j], lbar[j], R[j], g.status[k, j] = b
    g.Y[todo] = 0.0
    g.Y_prev = None
    g.size = None
    return True


def _results(dyn, groups, F, Ft) -> dict:
    """The groups' arrays as the result dict of :func:`~.backward.solve_stages`, with the
    values at t = 0 (no stage cost there)."""
    T, n, dims = dyn.T, dyn.n_states, dyn.input_dims
    out = StageResults(T, n, dims, "psd", "backward")
    for g in groups:
        g.Ptop[0] = g.later_part(0, F, Ft)
        for j, i in enumerate(g.players):
            out.Q[i][:], out.lbar[i][:], out.R[i][:] = g.Q[:, j], g.lbar[:, j], g.R[:, j]
            out.P[i] = g.Ptop[:, j, :, :n]
            out.zeta[i] = 2.0 * g.Ptop[:, j, :, n]
            out.res[:, i], out.rel[:, i], out.status[:, i] = (
                g.res[:, j],
                g.rel[:, j],
                g.status[:, j],
            )
    return out.as_dict()
