"""The exact PSD stage problem of eq. (11) by a semismooth Newton method on its dual.

For player i at stage t the exact problem (docs/derivations.md, "Identification") is

    min 1/2 (||Q||_F^2 + ||lbar||^2 + ||R||_F^2)
    s.t.  E(Q, lbar, R) = B'[Q | lbar/2] Ft - R X + C = 0,   Q >= 0,   R - tau I >= 0,

which is M_t^i [theta; 1] = 0 of :mod:`.stage_matrix` written on the matrices (and min ||theta||
squared): B = B^i_{t-1} (n, m), Ft = [[F_{t-1}, -beta_{t-1}], [0, 1]] (n+1, n+1), X = [K^i_{t-1} |
alpha^i_{t-1}] (m, n+1) and C = B'[Delta_t | Omega_t/2] Ft (m, n+1), the later stages' part.  The
m (n + 1) rows of E are the first-order conditions R K = B'P F and R alpha = B'(zeta/2 - P beta).

It is the projection of the origin onto an affine set intersected with two PSD cones, whose dual
in the multiplier Y (m, n+1) of E = 0 is concave and once differentiable:

    d(Y) = -<Y, C> - 1/2 ||Pi(G_Q)||^2 - 1/2 ||g_l||^2 + 1/2 ||Pi(G_R - tau I) - (G_R - tau I)||^2
           - 1/2 ||G_R||^2,

with the adjoint (G_Q, g_l, G_R) = E*(Y): G_Q = sym(B Y Fb'), Fb = Ft[:n] = [F | -beta],
g_l = B Y[:, n] / 2, G_R = -sym(Y X'), and Pi the projection onto the PSD cone (eigenvalues
clipped at 0).  The primal solution of a multiplier is in closed form, Q = Pi(G_Q), lbar = g_l,
R = tau I + Pi(G_R - tau I), and grad d(Y) = -E(Q, lbar, R): the dual optimum is the Y whose
primal solves the equations.  Newton's method on grad d = 0 uses the generalized Jacobian of Pi
(for X = V diag(w) V', dPi[H] = V (Omega o V'HV) V' with Omega_ij = (w_i^+ - w_j^+) / (w_i - w_j),
1 or 0 when w_i = w_j is positive or not), i.e. the m (n+1)-square matrix E dPi E*, regularised
by min(1e-8, 1e-3 ||E||) (on the data scaled to ||M||_F = 1), with an Armijo line search on d (a
step that cuts ||E|| by 10% is taken as well: near the solution d's changes fall below its
round-off).  This is the method of Qi & Sun (2006, "A quadratically convergent Newton method for
computing the nearest correlation matrix", SIAM J. Matrix Anal. Appl. 28(2)) on our
constraints.

Every player of a stage (the same m) is solved at once on stacked arrays, and each iteration
costs two small eigendecompositions per player: far less than an interior-point solve of the same
problem, and the answer satisfies the equations to round-off, not to a solver tolerance.  A player
whose problem is not solved to :data:`NEWTON_TOL` within ``max_iter`` iterations (no exact
explanation exists, or the dual optimum is far away because the feasible set is thin) is reported
as not converged; the caller hands it to the conic solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["NewtonStage", "solve_stage_newton", "stage_scale", "NEWTON_TOL", "NEWTON_MAX_ITER"]

#: Relative residual ||E|| / sum_j |theta_j| ||M[:, j]|| at which a player's problem counts as solved.
NEWTON_TOL = 1e-12
#: Newton iterations per stage before an unsolved player is handed to the conic solver.
NEWTON_MAX_ITER = 30
#: Step halvings of one line search.
_MAX_HALVINGS = 30
_ARMIJO = 1e-4


def _sw(x):
    """The transposes of a stack (p, a, b) of matrices."""
    return x.transpose(0, 2, 1)


def _sym(x):
    return 0.5 * (x + x.transpose(0, 2, 1))


def _inner(a, b):
    """sum over the last two axes of a * b (einsum: the reduction ufunc costs more at these sizes)."""
    return np.einsum("...ij,...ij->...", a, b)


def _inner1(a, b):
    """sum over the last axis of a * b."""
    return np.einsum("...i,...i->...", a, b)


@dataclass(frozen=True, eq=False)
class NewtonStage:
    """The solution of p players' exact PSD problems at one stage (stacked, player axis first).

    Attributes: Q (p, n, n), lbar (p, n), R (p, m, m), Y (p, m, n+1) the multipliers (in the data's
    own scale, a start for the next stage), E (p, m, n+1) the residual of the equations,
    relative (p,) the relative residual, size (p,) the size of the terms it is relative to,
    converged (p,) bool, iterations (the most of any player).
    """

    Q: np.ndarray
    lbar: np.ndarray
    R: np.ndarray
    Y: np.ndarray
    E: np.ndarray
    relative: np.ndarray
    size: np.ndarray
    converged: np.ndarray
    iterations: int


def stage_scale(B, Fb, X, C) -> np.ndarray:
    """(p,) ||M_t^i||_F from the blocks, without building M: ||B||^2 (||Fb||^2 + 1/4) from the Q
    and lbar columns, m ||X||^2 from the R columns, ||C||^2 from the last."""
    m = B.shape[-1]
    return np.sqrt(_inner(B, B) * (_inner(Fb, Fb) + 0.25) + m * _inner(X, X) + _inner(C, C))


def relative_terms(B, Fb, X, C, Q, lbar, R) -> np.ndarray:
    """(p,) sum_j |theta_j| ||M[:, j]||, the size of the terms of M theta (Fb (n, n+1) shared; see
    :func:`~.stage_matrix.relative_residual`), from the column norms of M's blocks:
    ||B[a]|| ||Fb[b]|| for Q_ab, ||B[a]|| / 2 for lbar_a, ||X[s]|| for R_rs and ||C|| for the 1."""
    bn = np.sqrt(_inner1(B, B))  # (p, n)
    fn = np.sqrt(_inner1(Fb, Fb))  # (n,)
    xn = np.sqrt(_inner1(X, X))  # (p, m)
    q = np.abs(Q) @ fn  # (p, n)
    r = (np.abs(R) @ xn[..., None])[..., 0]
    return _inner1(bn, q + 0.5 * np.abs(lbar)) + r.sum(axis=-1) + np.sqrt(_inner(C, C))


class _Data:
    """One stage's data of p players, scaled to ||M||_F = 1 (the primal solution does not change).

    The adjoint direction of the multiplier entry (r, c) is sym(u_r g_c') in each projected
    block: u_r = B[:, r], g_c = Fb[:, c] for Q and u_r = e_r, g_c = -X[:, c] for R.
    """

    def __init__(self, B, Ft, X, C, tau):
        p, n, m = B.shape
        self.p, self.n, self.m = p, n, m
        self.Fb = Ft[:n]
        self.FbT = self.Fb.T
        self.scale = stage_scale(B, self.Fb, X, C)[:, None, None]
        self.B = B / self.scale
        self.X = X / self.scale
        self.XT = _sw(self.X)
        self.C = C / self.scale
        self.C0 = self.C - tau * self.X  # C - (tau I) X: R's floor moved into the constant
        self.tau = tau
        self.tau_eye = tau * np.eye(m)
        self.lrows = np.arange(m) * (n + 1) + n  # the lbar rows of the flattened Y
        self.BTB = 0.25 * (_sw(self.B) @ self.B)

    def take(self, idx):
        """The data of the players ``idx`` (an index array)."""
        sub = object.__new__(_Data)
        sub.__dict__.update(self.__dict__)
        for name in ("B", "X", "XT", "C", "C0", "scale", "BTB"):
            setattr(sub, name, getattr(self, name)[idx])
        sub.p = len(idx)
        return sub


def _warm_start(Y0, scale, shape) -> np.ndarray:
    """The scaled start; 0 for players whose start does not scale to finite numbers (a later
    stage whose multipliers grew without bound must not poison this one)."""
    if Y0 is None:
        return np.zeros(shape)
    with np.errstate(over="ignore", invalid="ignore"):
        Y = Y0 * scale
    Y[~np.isfinite(Y).all(axis=(-2, -1))] = 0.0
    return Y


class _Point:
    """A multiplier Y and what it determines: the eigendecompositions of the two projected blocks
    (wq, Vq of G_Q; wr, Vr of G_R - tau I), the factors of the adjoint directions in their
    eigenbases (U = Vq'B, G = Vq'Fb, Gr = Vr'X), the residual E and its norm.  The primal
    solution (:meth:`Q`, :meth:`lbar`, :meth:`R`) is built only when asked for: the iterations
    need only E = U' diag(wq^+) G + [0 | B'B Y[:, n] / 4] - Vr diag(wr^+) Gr - tau X + C."""

    def __init__(self, d: _Data, Y):
        Z = d.B @ (Y @ d.FbT)  # B Y Fb' (p, n, n)
        wq, Vq = np.linalg.eigh(Z + _sw(Z))  # of 2 G_Q
        S = Y @ d.XT
        wr, Vr = np.linalg.eigh(-0.5 * (S + _sw(S)) - d.tau_eye)
        wq *= 0.5
        VqT = _sw(Vq)
        self.Y, self.wq, self.Vq, self.wr, self.Vr = Y, wq, Vq, wr, Vr
        self.U, self.G, self.Gr = VqT @ d.B, VqT @ d.Fb, _sw(Vr) @ d.X
        E = _sw(self.U) @ (np.maximum(wq, 0.0)[..., None] * self.G)
        E -= Vr @ (np.maximum(wr, 0.0)[..., None] * self.Gr)
        E += d.C0
        E[..., -1:] += d.BTB @ Y[..., -1:]
        self.E = E
        self.norm = np.sqrt(_inner(E, E))

    def Q(self):
        """(p, n, n) = Pi(G_Q), exactly symmetric."""
        return _sym((self.Vq * np.maximum(self.wq, 0.0)[..., None, :]) @ _sw(self.Vq))

    def R(self, d: _Data):
        """(p, m, m) = tau I + Pi(G_R - tau I), exactly symmetric."""
        return _sym((self.Vr * np.maximum(self.wr, 0.0)[..., None, :]) @ _sw(self.Vr)) + d.tau_eye

    def lbar(self, d: _Data):
        """(p, n) = B Y[:, n] / 2."""
        return 0.5 * (d.B @ self.Y[..., -1:])[..., 0]

    def dual(self, d: _Data) -> np.ndarray:
        """d(Y) of the module docstring, (p,); ||G_R||^2 from G_R - tau I's eigenvalues."""
        wqp, wrn, lbar = np.maximum(self.wq, 0.0), np.minimum(self.wr, 0.0), self.lbar(d)
        return (
            -_inner(self.Y, d.C)
            - 0.5 * (_inner1(wqp, wqp) + _inner1(lbar, lbar) - _inner1(wrn, wrn))
            - 0.5 * _inner1(self.wr + d.tau, self.wr + d.tau)
        )

    def take(self, idx):
        """The point of the players ``idx``."""
        sub = object.__new__(_Point)
        for k, v in self.__dict__.items():
            setattr(sub, k, v[idx])
        return sub

    def put(self, idx, other):
        """Overwrite the players ``idx`` with ``other``'s."""
        for k, v in self.__dict__.items():
            v[idx] = getattr(other, k)


def _omega(w):
    """The divided differences Omega (p, k, k) of max(w, 0) at eigenvalues w (p, k).

    (w_i^+ + w_j^+) / (|w_i| + |w_j|) is (w_i^+ - w_j^+) / (w_i - w_j) when the signs differ, 1
    when both are positive and 0 when neither is (also when both are 0: the denominator's floor).
    """
    wp = np.maximum(w, 0.0)
    wa = np.abs(w)
    return (wp[..., :, None] + wp[..., None, :]) / np.maximum(
        wa[..., :, None] + wa[..., None, :], 1e-300
    )


def _jacobian_block(U, G, w):
    """<sym(u_r g_c'), Omega o sym(u_r' g_c'')> over (r, c), (r', c'): one projected block's part of
    E dPi E* (p, m (n+1), m (n+1)).

    U (p, s, m) and G (p, s, n+1) hold u_r and g_c in the projection's eigenbasis, w (p, s) its
    eigenvalues.  With Omega symmetric the inner product is 1/2 (u_r o u_r')' Omega (g_c o g_c')
    + 1/2 (u_r o g_c')' Omega (g_c o u_r'), two products through Omega instead of one over all s^2
    entries of every direction.
    """
    p, s, m = U.shape
    n1 = G.shape[-1]
    Om = _omega(w)
    UU = (U[..., :, None] * U[..., None, :]).reshape(p, s, m * m)
    GG = (G[..., :, None] * G[..., None, :]).reshape(p, s, n1 * n1)
    T1 = (_sw(UU) @ (Om @ GG)).reshape(p, m, m, n1, n1).transpose(0, 1, 3, 2, 4)
    UG = (U[..., :, None] * G[..., None, :]).reshape(p, s, m * n1)
    T2 = (_sw(UG) @ (Om @ UG)).reshape(p, m, n1, m, n1).transpose(0, 1, 4, 3, 2)
    return 0.5 * (T1 + T2).reshape(p, m * n1, m * n1)


def _newton_matrix(d: _Data, pt: _Point) -> np.ndarray:
    """E dPi E* (p, m (n+1), m (n+1)) at the point's projections, plus lbar's identity block.

    R's block is skipped where G_R - tau I has no positive eigenvalue (Omega = 0 there: R sits at
    tau I, the usual optimum).
    """
    H = _jacobian_block(pt.U, pt.G, pt.wq)
    if np.any(pt.wr > 0.0):
        H += _jacobian_block(_sw(pt.Vr), -pt.Gr, pt.wr)
    H[:, d.lrows[:, None], d.lrows[None, :]] += d.BTB
    return H


def solve_stage_newton(
    B,
    Ft,
    X,
    C,
    tau: float,
    Y0=None,
    size0=None,
    max_iter: int = NEWTON_MAX_ITER,
    tol: float = NEWTON_TOL,
) -> NewtonStage:
    """The exact PSD problems of p players of one stage (module docstring), stacked.

    Args:
        B: (p, n, m) B^i_{t-1}.  Ft: (n+1, n+1) the augmented closed loop at t-1 (shared).
        X: (p, m, n+1) [K^i_{t-1} | alpha^i_{t-1}].  C: (p, m, n+1) the later stages' term.
        tau: R's eigenvalue floor.  Y0: (p, m, n+1) a start (default 0), e.g. the next stage's Y.
        size0: (p,) an estimate of the size of the terms (e.g. the next stage's ``size``), which
            only decides when to compute it exactly.
        max_iter: Newton iterations.  tol: the relative residual that counts as solved.

    Returns:
        :class:`NewtonStage`.
    """
    d = _Data(B, Ft, X, C, tau)
    p, m, n1 = C.shape
    Y = _warm_start(Y0, d.scale, (p, m, n1))
    pt = _Point(d, Y)

    def solution():
        Q, lbar, R = pt.Q(), pt.lbar(d), pt.R(d)
        return Q, lbar, R, relative_terms(d.B, d.Fb, d.X, d.C, Q, lbar, R)

    # The size of the terms changes little from one iterate (or stage) to the next: the
    # iterations test against the last one known, and it is computed again, with the solution,
    # only when every residual passes that test.
    size = solution()[3] if size0 is None else size0
    it = 0
    while True:
        frozen = pt.norm <= tol * size
        if frozen.all():
            Q, lbar, R, size = solution()
            frozen = pt.norm <= tol * size
            if frozen.all():
                break
        if it == max_iter or not _newton_step(d, pt, frozen):
            Q, lbar, R, size = solution()
            break
        it += 1
    rel = pt.norm / size
    return NewtonStage(Q, lbar, R, pt.Y / d.scale, pt.E * d.scale, rel, size, rel <= tol, it)


def _newton_step(d: _Data, pt: _Point, frozen) -> bool:
    """One regularised Newton step with line search for the players not ``frozen``, in place on
    ``pt``; False if no player's step was accepted (the caller stops)."""
    p, k = d.p, d.m * (d.n + 1)
    H = _newton_matrix(d, pt)
    H += np.minimum(1e-8, 1e-3 * pt.norm)[:, None, None] * np.eye(k)
    try:
        D = -np.linalg.solve(H, pt.E.reshape(p, k, 1)).reshape(pt.Y.shape)
    except np.linalg.LinAlgError:  # not even the regularised matrix is invertible: give up
        return False
    D[frozen] = 0.0
    trial = _Point(d, pt.Y + D)
    ok = frozen | (trial.norm <= 0.9 * pt.norm)
    if ok.all():  # the full step (the usual case near the solution)
        pt.__dict__.update(trial.__dict__)
        return True
    slope = -_inner(pt.E, D)  # <grad d, D> > 0
    f0 = pt.dual(d)
    ok |= trial.dual(d) >= f0 + _ARMIJO * slope
    moved = bool(np.any(ok & ~frozen))
    pt.put(np.flatnonzero(ok), trial.take(np.flatnonzero(ok)))
    todo = np.flatnonzero(~ok)
    step = 1.0
    for _ in range(_MAX_HALVINGS):
        step *= 0.5
        sub = d.take(todo)
        trial = _Point(sub, pt.Y[todo] + step * D[todo])
        ok = (trial.norm <= 0.9 * pt.norm[todo]) | (
            trial.dual(sub) >= f0[todo] + _ARMIJO * step * slope[todo]
        )
        if ok.any():
            moved = True
            pt.put(todo[ok], trial.take(np.flatnonzero(ok)))
        todo = todo[~ok]
        if todo.size == 0:
            break
    return moved
