"""The backward pass of Algorithm 1 with the PSD set and the Newton stage solver (the default).

The same pass as :func:`~.stage_problems.solve_stages` with the conic solver (docs/derivations.md,
"Identification"), on stacked arrays.  Stage t's problem depends on stage t + 1's solution only
through the later stages' value part, in the augmented form of :mod:`ilqg_envs.core.nash` (with
Ft_t = [[F_t, -beta_t], [0, 1]] and X_t = [K_t | alpha_t])

    [P_t | zeta_t / 2] = [Q_t | lbar_t / 2] + D_t,
    D_t = [Delta_t | Omega_t / 2] = F_t' [P_{t+1} | zeta_{t+1} / 2] Ft_t + K_t' R_t X_t,

which enters stage t's equations as the constant C = B_{t-1}' D_t Ft_{t-1}
(:mod:`.newton_psd`).  Each player's stages form one chain; the players of equal input size are
stacked.

**A window of stages at once.**  A Newton iteration costs mostly the fixed price of its array
operations, not their size, so the pass iterates a window of ``window`` consecutive stages
together: the front (the latest stage not yet solved, whose later stages are final) and the
stages below it, each with its constant computed from the current iterates of the stage above.
The stages below the front track their moving targets and are close to their solutions by the
time their data become final; the front is solved to :data:`~.newton_psd.NEWTON_TOL` on final
data only, then fixed, and the window moves down.  Every stage's answer is therefore the exact
solution of its own problem with the final data, as in a stage-by-stage pass (the problems'
minimisers are unique); only the iterates that lead there differ.

A front player that Newton does not solve within :data:`~.newton_psd.NEWTON_MAX_ITER`
iterations gets that stage's M_t^i (:func:`~.stage_matrix.stage_matrix`) and the conic solver
(:func:`~.stage_problems.conic_stage`: the exact problem, then the paper's QP, each polished).

Newton's solutions satisfy the stage equations to round-off and lie in the cones by
construction, so they are not polished: the least-squares polish exists to clean up an
interior-point solver's tolerance.
"""

from __future__ import annotations

import numpy as np

from ..evaluate import closed_loop
from .direct_psd import StagePool, default_threads
from .newton_psd import NEWTON_MAX_ITER, NEWTON_TOL, _Data, _Point, newton_step, relative_residuals
from .options import IdentifyOptions
from .stage_matrix import stage_matrix
from .stage_problems import StageResults, conic_stage, stage_bounds, stage_failure

__all__ = ["solve_stages_newton", "augmented_closed_loop", "WINDOW"]

#: Stages iterated together (1: one stage after the other).
WINDOW = 3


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


class _Points:
    """The current iterate of every (stage, player) problem of a group: the arrays of
    :class:`~.newton_psd._Point` with leading axes (T, p); :meth:`view` gives the stages
    [k0, k1) as one point over k x p problems that writes through to these arrays."""

    def __init__(self, T, p, n, m):
        n1 = n + 1
        shapes = dict(
            Y=(m, n1), wq=(n,), Vq=(n, n), wr=(m,), Vr=(m, m), U=(n, m), G=(n, n1), Gr=(m, n1)
        )
        shapes.update(base=(m, n1), E=(m, n1), norm=())
        self.arrays = {k: np.zeros((T, p) + s) for k, s in shapes.items()}

    def view(self, k0, k1) -> _Point:
        pt = object.__new__(_Point)
        for k, v in self.arrays.items():
            part = v[k0:k1]
            setattr(pt, k, part.reshape((-1,) + part.shape[2:]))
        return pt


class _Group:
    """The players of one input size m, stacked (stage axis, then player): the data B (T, p, n, m),
    X (T, p, m, n+1), Fb (T, p, n, n+1), and what the pass fills: Q (T, p, n, n), lbar (T, p, n),
    R (T, p, m, m), Ptop (T+1, p, n, n+1) = [P_t | zeta_t / 2], res, rel (T, p), status (T, p)."""

    def __init__(self, dyn, st, players, Ft):
        T, n = dyn.T, dyn.n_states
        self.players = players
        p, m = len(players), dyn.input_dims[players[0]]
        self.B = np.stack([dyn.B[i] for i in players], axis=1)
        self.X = np.stack(
            [np.concatenate([st.K[i], st.alpha[i][..., None]], axis=-1) for i in players], axis=1
        )
        self.Fb = np.ascontiguousarray(np.broadcast_to(Ft[:, None, :n], (T, p, n, n + 1)))
        self.Q = np.zeros((T, p, n, n))
        self.lbar = np.zeros((T, p, n))
        self.R = np.zeros((T, p, m, m))
        self.Ptop = np.zeros((T + 1, p, n, n + 1))
        self.res = np.zeros((T, p))
        self.rel = np.zeros((T, p))
        self.status = np.full((T, p), "optimal", dtype=object)
        self.points = _Points(T, p, n, m)

    def data(self, k0, k1, C, tau) -> _Data:
        """The stages [k0, k1) as one stack of problems, with constants C ((k1 - k0) p, m, n+1)."""

        def flat(a):
            return a[k0:k1].reshape((-1,) + a.shape[2:])

        return _Data(flat(self.B), flat(self.Fb), flat(self.X), C, tau)


def solve_stages_newton(dyn, st, opts: IdentifyOptions, fail_fast: bool = False) -> dict | None:
    """The backward pass with the Newton stage solver (module docstring); the result dict of
    :func:`~.stage_problems.solve_stages`, or None with ``fail_fast`` at the first stage some
    player's problem does not explain.

    Raises:
        SolverError: the paper's QP of a stage (for a player Newton left unsolved) ended without
            a solution: names the stage, the players and the solver status.
    """
    F, beta = closed_loop(dyn, st)
    Ft = augmented_closed_loop(F, beta)
    dims = dyn.input_dims
    tau, _ = stage_bounds(opts, dyn.n_states, dims)
    threads = default_threads(dyn.n_players) if opts.threads is None else opts.threads
    groups = []
    with StagePool(threads) as pool:
        for m in sorted(set(dims), key=dims.index):
            g = _Group(dyn, st, [i for i, mi in enumerate(dims) if mi == m], Ft)
            ctx = dict(dyn=dyn, st=st, opts=opts, F=F, beta=beta, Ft=Ft, tau=tau, pool=pool)
            if not _window_pass(g, ctx, fail_fast):
                return None
            groups.append(g)
    return _results(dyn, groups, F, Ft)


def _later_part(g: _Group, t: int, F, Ft, Ptop_next, R_t) -> np.ndarray:
    """D_t (p, n, n+1) from stage t + 1's [P | zeta/2] and R_t (zero at t = T)."""
    if t == g.Q.shape[0]:
        return np.zeros(g.Ptop.shape[1:])
    X = g.X[t]
    return F[t].T @ Ptop_next @ Ft[t] + _sw(X[..., :-1]) @ R_t @ X


def _window_pass(g: _Group, ctx: dict, fail_fast: bool) -> bool:
    """The backward pass of one group (module docstring); False when ``fail_fast`` stops it."""
    T, p = g.Q.shape[:2]
    tau, F, Ft = ctx["tau"], ctx["F"], ctx["Ft"]
    kf = T - 1  # array index of the front stage (t = kf + 1)
    entered = T  # the stages k >= entered have an iterate
    front_iters = 0
    while kf >= 0:
        kl = max(0, kf - WINDOW + 1)
        if kl < entered:
            _enter(g, kl, entered, tau)
            entered = kl
        D = _window_constants(g, kl, kf, F, Ft, tau)
        C = _sw(g.B[kl : kf + 1]) @ D @ Ft[kl : kf + 1, None]
        d = g.data(kl, kf + 1, C.reshape((-1,) + C.shape[2:]), tau)
        pt = g.points.view(kl, kf + 1)
        pt.refresh(d)
        # the front (the last p problems of the window) is solved when every player is; then the
        # stage below has final data too, and may be solved already
        w = kf - kl + 1
        while w > 0:
            front = slice((w - 1) * p, w * p)
            rel = relative_residuals(d.take(np.arange(front.start, front.stop)), pt.take(front))
            if not np.all(rel <= NEWTON_TOL):
                break
            _finish(
                g, kf, pt.take(front), d.take(np.arange(front.start, front.stop)), D[w - 1], rel
            )
            if fail_fast and rel.max() > ctx["opts"].residual_tol:
                return False
            kf, w, front_iters = kf - 1, w - 1, 0
        if w == 0:
            continue
        q = w * p
        d, pt = d.take(slice(0, q)), g.points.view(kl, kf + 1)
        frozen = np.zeros(q, bool)
        frozen[(w - 1) * p :] = rel <= NEWTON_TOL
        front_iters += 1
        if front_iters > NEWTON_MAX_ITER or not newton_step(d, pt, frozen):
            if not _conic_front(g, kf, ctx, D[w - 1], pt, d, rel, fail_fast):
                return False
            kf, front_iters = kf - 1, 0
    g.Ptop[0] = _later_part(g, 0, F, Ft, g.Ptop[1], g.R[0])
    return True


def _enter(g: _Group, k0: int, k1: int, tau: float):
    """Start the stages [k0, k1) from the multipliers of the stage above them (0 at t = T)."""
    Y = g.points.arrays["Y"]
    for k in range(k1 - 1, k0 - 1, -1):
        Y[k] = Y[k + 1] if k + 1 < Y.shape[0] else 0.0
    Yk = Y[k0:k1].reshape((-1,) + Y.shape[2:])
    d = g.data(k0, k1, np.zeros(Yk.shape), tau)  # the constants come with the window's data
    g.points.view(k0, k1).put(slice(None), _Point(d, Yk.copy()))


def _window_constants(g: _Group, kl: int, kf: int, F, Ft, tau: float) -> np.ndarray:
    """D_t (kf - kl + 1, p, n, n+1) of the window's stages t = kl+1..kf+1: the front's from the
    final stage above it, each other's from the current iterate of the stage above."""
    T, p = g.Q.shape[:2]
    D = np.empty((kf - kl + 1,) + g.Ptop.shape[1:])
    t = kf + 1
    D[-1] = _later_part(g, t, F, Ft, g.Ptop[t + 1], g.R[t]) if t < T else 0.0
    if kf == kl:
        return D
    # the iterates of the stages kl+2..kf+1 (array indices kl+1..kf), which feed the ones below
    pt = g.points.view(kl + 1, kf + 1)
    m = g.R.shape[-1]
    Q = pt.Q().reshape((-1, p) + g.Q.shape[2:])
    R = (pt.R(_TauEye(tau, m))).reshape((-1, p, m, m))
    lbar = 0.5 * (g.B[kl + 1 : kf + 1] @ pt.Y.reshape((-1, p) + pt.Y.shape[1:])[..., -1:])[..., 0]
    for j in range(kf - kl - 1, -1, -1):  # stage t = kl + j + 1, fed by the iterate of t + 1
        Ptop = D[j + 1].copy()
        Ptop[..., :-1] += Q[j]
        Ptop[..., -1] += 0.5 * lbar[j]
        D[j] = _later_part(g, kl + j + 1, F, Ft, Ptop, R[j])
    return D


class _TauEye:
    """The part of :class:`~.newton_psd._Data` that :meth:`~.newton_psd._Point.R` reads."""

    def __init__(self, tau, m):
        self.tau_eye = tau * np.eye(m)


def _finish(g: _Group, k: int, pt: _Point, d: _Data, D, rel):
    """Stage t = k + 1 solved by Newton: its costs, value [P_t | zeta_t / 2] and report."""
    Q, lbar, R = pt.Q(), pt.lbar(d), pt.R(d)
    _store(g, k, Q, lbar, R, D)
    g.res[k], g.rel[k] = pt.norm**2, rel


def _store(g: _Group, k: int, Q, lbar, R, D):
    g.Q[k], g.lbar[k], g.R[k] = Q, lbar, R
    g.Ptop[k + 1] = D
    g.Ptop[k + 1, :, :, :-1] += Q
    g.Ptop[k + 1, :, :, -1] += 0.5 * lbar


def _conic_front(g: _Group, k: int, ctx: dict, D, pt, d, rel, fail_fast) -> bool:
    """The front stage t = k + 1 with the conic solver for the players Newton left unsolved (the
    others keep Newton's solution).  When the paper's QP ends without a solution: False with
    ``fail_fast``, else a SolverError naming stage and status."""
    dyn, st, opts, F, beta = ctx["dyn"], ctx["st"], ctx["opts"], ctx["F"], ctx["beta"]
    p, n, t = g.Q.shape[1], dyn.n_states, k + 1
    front = slice(d.p - p, d.p)
    fpt, fd = pt.take(front), d.take(front)
    Q, lbar, R = fpt.Q(), fpt.lbar(fd), fpt.R(fd)
    res = fpt.norm**2
    status = np.full(p, "optimal", dtype=object)
    todo = np.flatnonzero(~(rel <= NEWTON_TOL))
    Ms = [
        stage_matrix(
            F[k],
            beta[k],
            st.K[g.players[j]][k],
            st.alpha[g.players[j]][k],
            dyn.B[g.players[j]][k],
            D[j, :, :n],
            2.0 * D[j, :, n],
        )
        for j in todo
    ]
    dims = [dyn.input_dims[g.players[j]] for j in todo]
    best, stat = conic_stage(Ms, n, dims, opts, "psd", t, ctx["pool"])
    if best is None:
        if fail_fast:
            return False
        raise stage_failure(t, "psd", stat, opts, [g.players[j] for j in todo])
    rel = rel.copy()
    for j, b in zip(todo, best):
        rel[j], res[j], Q[j], lbar[j], R[j], status[j] = b
    _store(g, k, Q, lbar, R, D)
    g.res[k], g.rel[k], g.status[k] = res, rel, status
    return not (fail_fast and rel.max() > opts.residual_tol)


def _results(dyn, groups, F, Ft) -> dict:
    """The groups' arrays as the result dict of :func:`~.stage_problems.solve_stages`."""
    T, n, dims = dyn.T, dyn.n_states, dyn.input_dims
    out = StageResults(T, n, dims, "psd", "backward")
    for g in groups:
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
