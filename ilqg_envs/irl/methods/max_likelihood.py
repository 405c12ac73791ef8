"""Maximum-likelihood inverse feedback game (in the spirit of Li et al., AAMAS 2023).

Under the feedback Nash equilibrium u_t = -K_t(theta) x_t - alpha_t(theta) of candidate costs theta
(weights of a cost basis, :mod:`ilqg_envs.irl.basis`), the latent states follow the closed loop
x_{t+1} = F_t x_t - beta_t + w_t, x_0 ~ N(mu0, Sigma0) (known dynamics), and the observations are

    y_t = C x_t + v_t  (t = 0..T_obs),     z_t = -K_t x_t - alpha_t + e_t  (t = 0..T_obs-1, when observed),

all jointly Gaussian.  The exact log-likelihood of every episode is the Kalman filter's
prediction-error decomposition, sum_t log N(o_t; H_t m_t|t-1 + h_t, H_t P_t|t-1 H_t' + R_obs); x_0 is
marginalised exactly.  Noise-free coordinates get the relative noise floor ``NOISE_FLOOR``.

The objective is -log-likelihood / (E (T_obs + 1)), minimised by L-BFGS-B over theta (the
basis' bounds; player i's first R weight fixed to 1: the scale normalisation), from the KKT-residual
solution (``init="kkt_residual"``, default) or Algorithm 1's costs projected on the parametrisation
(``init="algorithm1"``).

**Gradient**: exact, by forward-mode differentiation through the coupled Riccati recursion and the
Kalman filter, carried out by complex-step differentiation (Squire & Trapp 1998): the whole
computation (:func:`negative_log_likelihood`) is written with analytic operations only, evaluated
on the batch theta + i h e_k (k = 1..P, h = 1e-30), and d f / d theta_k = Im f(theta + i h e_k) / h.
This is not a finite difference: there is no subtraction, so the derivative is exact to round-off
for any small h (tests compare it with central finite differences).  The Riccati recursion here is
a compact re-implementation of :func:`ilqg_envs.core.nash.solve_nash` for basis costs on complex
arrays, and is tested against it.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from ...errors import ConfigError, SolverError
from ..basis import R_MIN, CostBasis, cost_basis
from ._common import noise_levels, require_dataset

STEP = 1e-30
INITS = ("kkt_residual", "algorithm1")


def riccati(dyn, basis: CostBasis, theta: np.ndarray):
    """Feedback Nash gains for a batch of weight vectors theta (D, P) (real or complex).

    Returns K (D, T, M, n), alpha (D, T, M).  The recursion of :mod:`ilqg_envs.core.nash`.
    """
    Q, l, R = basis.arrays(theta)  # (D, N, T, n, n), (D, N, T, n), (D, T, M, M)
    A, B = dyn.A, dyn.B_all
    T, n, M = A.shape[0], A.shape[1], B.shape[2]
    slices = dyn.input_slices
    D = theta.shape[0]
    P = Q[:, :, T - 1].copy()
    z = l[:, :, T - 1].copy()
    K = np.empty((D, T, M, n), dtype=theta.dtype)
    alpha = np.empty((D, T, M), dtype=theta.dtype)
    for t in range(T - 1, -1, -1):
        At, Bt = A[t], B[t]
        Phi = R[:, t].copy()
        rhs = np.empty((D, M, n + 1), dtype=theta.dtype)
        for i, s in enumerate(slices):
            BiP = np.einsum("nm,dnk->dmk", Bt[:, s], P[:, i])  # B_i' P_i
            Phi[:, s, :] += BiP @ Bt
            rhs[:, s, :n] = BiP @ At
            rhs[:, s, n] = 0.5 * np.einsum("nm,dn->dm", Bt[:, s], z[:, i])
        X = np.linalg.solve(Phi, rhs)
        K[:, t], alpha[:, t] = X[..., :n], X[..., n]
        if t == 0:
            break
        F = At - np.einsum("nm,dmk->dnk", Bt, X[..., :n])
        beta = np.einsum("nm,dm->dn", Bt, X[..., n])
        Pn, zn = np.empty_like(P), np.empty_like(z)
        for i, s in enumerate(slices):
            Ki, ai, Ri = X[:, s, :n], X[:, s, n], R[:, t, s, s]
            FP = np.swapaxes(F, 1, 2) @ P[:, i]
            Pn[:, i] = Q[:, i, t - 1] + FP @ F + np.swapaxes(Ki, 1, 2) @ Ri @ Ki
            zn[:, i] = (
                l[:, i, t - 1]
                + np.einsum("dkn,dk->dn", F, z[:, i])
                - 2.0 * np.einsum("dnk,dk->dn", FP, beta)
                + 2.0 * np.einsum("dmn,dmk,dk->dn", Ki, Ri, ai)
            )
        P = 0.5 * (Pn + np.swapaxes(Pn, 2, 3))
        z = zn
    return K, alpha


def negative_log_likelihood(dataset, basis: CostBasis, theta: np.ndarray) -> np.ndarray:
    """-log p(observations | theta) / (E (T_obs + 1)) for a batch theta (D, P); (D,) (module docstring)."""
    ds = dataset
    dyn = ds.dynamics
    K, alpha = riccati(dyn, basis, theta)
    D = theta.shape[0]
    n, _M, T_obs = ds.n_states, sum(ds.input_dims), ds.T_obs
    C = ds.observation_matrix
    sy, su = noise_levels(ds)
    Y, Z = ds.observations, ds.inputs
    E = ds.n_episodes
    m = np.broadcast_to(dyn.mu0, (D, E, n)).astype(theta.dtype)
    P = np.broadcast_to(dyn.Sigma0, (D, n, n)).astype(theta.dtype)
    total = np.zeros(D, dtype=theta.dtype)
    for t in range(T_obs + 1):
        with_u = Z is not None and t < T_obs
        if with_u:
            H = np.concatenate([np.broadcast_to(C, (D,) + C.shape), -K[:, t]], axis=1)  # (D, p, n)
            h = np.concatenate([np.zeros((D, C.shape[0])), -alpha[:, t]], axis=1)
            obs = np.concatenate([Y[:, t], Z[:, t]], axis=1)  # (E, p)
            Rn = np.concatenate([sy**2, su**2])
        else:
            H = np.broadcast_to(C, (D,) + C.shape)
            h = np.zeros((D, C.shape[0]))
            obs = Y[:, t]
            Rn = sy**2
        p = H.shape[1]
        e = obs[None] - np.einsum("dpn,den->dep", H, m) - h[:, None, :]
        HP = H @ P
        S = HP @ np.swapaxes(H, 1, 2) + np.diag(Rn)
        Sinv = np.linalg.inv(S)
        sign, logabs = np.linalg.slogdet(S)
        logdet = np.log(sign) + logabs if np.iscomplexobj(S) else logabs
        quad = np.einsum("dep,dpq,deq->d", e, Sinv, e)
        total = total + 0.5 * (quad + E * (logdet + p * np.log(2 * np.pi)))
        G = np.swapaxes(HP, 1, 2) @ Sinv  # Kalman gain (D, n, p)
        m = m + np.einsum("dnp,dep->den", G, e)
        P = P - G @ HP
        if t < T_obs:
            F = dyn.A[t] - np.einsum("nm,dmk->dnk", dyn.B_all[t], K[:, t])
            beta = np.einsum("nm,dm->dn", dyn.B_all[t], alpha[:, t])
            m = np.einsum("dnk,dek->den", F, m) - beta[:, None, :]
            P = F @ P @ np.swapaxes(F, 1, 2) + dyn.W[t]
            P = 0.5 * (P + np.swapaxes(P, 1, 2))
    return total / (E * (T_obs + 1))


def value_and_gradient(
    dataset, basis: CostBasis, theta: np.ndarray, free: np.ndarray | None = None
):
    """(f(theta), df/dtheta on the ``free`` coordinates) by complex-step forward mode (module docstring)."""
    theta = np.asarray(theta, float)
    idx = np.arange(theta.size) if free is None else np.flatnonzero(free)
    batch = np.tile(theta.astype(complex), (len(idx), 1))
    batch[np.arange(len(idx)), idx] += 1j * STEP
    f = negative_log_likelihood(dataset, basis, batch)
    return float(f[0].real), f.imag / STEP


def _normalise(basis: CostBasis, theta: np.ndarray) -> np.ndarray:
    """Scale each player's weights so that its first R weight is 1, and clip to the bounds."""
    th = np.array(theta, float)
    o = basis.offsets
    for i in range(basis.n_players):
        seg = th[o[i] : o[i + 1]]
        r0 = basis.r_features(i)[0]
        seg /= max(seg[r0], R_MIN)
        np.maximum(seg, basis.lower[i], out=seg)
        seg[r0] = 1.0
    return th


def initial_theta(ds, basis: CostBasis, init: str) -> np.ndarray:
    if init == "kkt_residual":
        from .kkt_residual import fit_theta as kkt

        return kkt(ds, basis.kind)[0]
    from .algorithm1 import fit as fit_alg1

    return basis.from_costs(fit_alg1(ds))


def fit_theta(
    dataset, init: str = "kkt_residual", maxiter: int = 200, basis: str = "auto", theta0=None
):
    """(theta, the :class:`~ilqg_envs.irl.basis.CostBasis`, scipy OptimizeResult) of the maximum-likelihood fit."""
    ds = require_dataset(dataset)
    if init not in INITS:
        raise ConfigError(f"init: expected one of {INITS}, found {init!r}")
    if not isinstance(maxiter, (int, np.integer)) or maxiter < 0:
        raise ConfigError(f"maxiter: expected an integer >= 0, found {maxiter!r}")
    B = cost_basis(ds, basis)
    th0 = _normalise(B, initial_theta(ds, B, init) if theta0 is None else theta0)
    free = np.ones(B.size, bool)
    for i in range(B.n_players):
        free[B.offsets[i] + B.r_features(i)[0]] = False
    bounds = [b for b, f in zip(B.bounds(), free) if f]

    def fun(x):
        th = th0.copy()
        th[free] = x
        try:
            return value_and_gradient(ds, B, th, free)
        except (np.linalg.LinAlgError, FloatingPointError):
            return np.inf, np.zeros(x.size)

    x0 = th0[free]
    f0 = fun(x0)[0]
    if not np.isfinite(f0):
        raise SolverError(
            "max_likelihood: the initial costs have no equilibrium / likelihood (singular system)"
        )
    with np.errstate(over="ignore", invalid="ignore"):
        res = minimize(
            fun, x0, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": int(maxiter)}
        )
    th = th0.copy()
    th[free] = res.x if np.isfinite(res.fun) and res.fun <= f0 else x0
    return th, B, res


def fit(dataset, init: str = "kkt_residual", maxiter: int = 200, basis: str = "auto"):
    """:class:`QuadraticCosts` in the basis maximising the exact likelihood of the observations."""
    th, B, _ = fit_theta(dataset, init, maxiter, basis)
    return B.costs(th)
