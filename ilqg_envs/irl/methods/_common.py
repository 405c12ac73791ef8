"""What several methods share: the diagonal cost parametrisation, state reconstruction, affine fits.

The parametric methods' cost parametrisations are in :mod:`ilqg_envs.irl.basis`.

**State reconstruction** (the baselines on ``noisy`` / ``partial`` data, which need states and
inputs): the posterior mean of x_0..x_{T_obs}, u_0..u_{T_obs-1} in the linear-Gaussian model
x_0 ~ N(mu0, Sigma0), x_{t+1} = A x_t + B u_t + w_t, observations y_t = C x_t + v_t, observed
inputs z_t = u_t + e_t, and a weak input prior u_t ~ N(0, INPUT_PRIOR_STD^2 I) (the inputs of an
unknown policy); one least-squares solve shared by every episode.  Exact data is returned as is.
"""

from __future__ import annotations

import numpy as np

from ...core.game import AffineStrategy
from ...errors import DatasetError
from ..datasets import Dataset

INPUT_PRIOR_STD = 1.0
#: Relative noise floor: a coordinate observed without noise is treated as observed with this
#: standard deviation times its root-mean-square (the likelihood of exact data is degenerate).
NOISE_FLOOR = 1e-3


def require_dataset(dataset) -> Dataset:
    if not isinstance(dataset, Dataset):
        raise DatasetError(
            f"dataset: expected an ilqg_envs.irl Dataset (make_dataset / load_dataset), found "
            f"{type(dataset).__name__}"
        )
    return dataset.validate()


def extend_strategy(K: np.ndarray, alpha: np.ndarray, T: int, dims) -> AffineStrategy:
    """Stacked gains (T_obs, M, n), offsets (T_obs, M) -> AffineStrategy of horizon T (last step repeated)."""
    T_obs = K.shape[0]
    if T_obs < T:
        K = np.concatenate([K, np.repeat(K[-1:], T - T_obs, axis=0)])
        alpha = np.concatenate([alpha, np.repeat(alpha[-1:], T - T_obs, axis=0)])
    offs = np.concatenate([[0], np.cumsum(dims)]).astype(int)
    return AffineStrategy(
        [K[:, offs[i] : offs[i + 1]] for i in range(len(dims))],
        [alpha[:, offs[i] : offs[i + 1]] for i in range(len(dims))],
    )


def affine_fit(X: np.ndarray, U: np.ndarray, ridge: float = 1e-8):
    """Per-t ridge least squares of U_t (E, M) on [X_t, 1]: (K (T_obs, M, n), alpha (T_obs, M)), u = -K x - alpha.

    ``ridge`` times the mean diagonal of Z'Z regularises the gain (not the offset), so E <= n works.
    """
    E, T1, n = X.shape
    T_obs, M = U.shape[1], U.shape[2]
    K, alpha = np.empty((T_obs, M, n)), np.empty((T_obs, M))
    for t in range(T_obs):
        Z = np.hstack([X[:, t], np.ones((E, 1))])
        G = Z.T @ Z
        reg = ridge * max(np.trace(G) / (n + 1), 1e-300)
        G[:n, :n] += reg * np.eye(n)
        coef = np.linalg.solve(G, Z.T @ U[:, t])
        K[t], alpha[t] = -coef[:n].T, -coef[n]
    return K, alpha


def _floor(std, values, axes):
    rms = np.sqrt(np.mean(values**2, axis=axes))
    return np.maximum(std, NOISE_FLOOR * np.maximum(rms, 1e-12))


def noise_levels(ds: Dataset):
    """Observation and input noise std with the NOISE_FLOOR applied: ((p,), (M,) or None)."""
    sy = _floor(ds.obs_noise_std, ds.observations, (0, 1))
    su = None if ds.inputs is None else _floor(ds.input_noise_std, ds.inputs, (0, 1))
    return sy, su


def reconstruct(dataset: Dataset):
    """States (E, T_obs+1, n) and joint inputs (E, T_obs, M) for methods that need them (module docstring)."""
    ds = dataset
    n, T_obs, M = ds.n_states, ds.T_obs, sum(ds.input_dims)
    if ds.exact_observations:
        return ds.observations, ds.inputs
    dyn, C = ds.dynamics, ds.observation_matrix
    sy, su = noise_levels(ds)
    nx = (T_obs + 1) * n
    D = nx + T_obs * M
    xi = lambda t: slice(t * n, (t + 1) * n)  # noqa: E731
    ui = lambda t: slice(nx + t * M, nx + (t + 1) * M)  # noqa: E731
    blocks, rhs_fixed, _rhs_obs = [], [], []  # rows of J with rhs = fixed part + data part
    S0 = dyn.Sigma0 + 1e-12 * np.eye(n) * max(np.trace(dyn.Sigma0), 1.0)
    L0 = np.linalg.cholesky(np.linalg.inv(S0)).T  # L0'L0 = S0^-1
    J0 = np.zeros((n, D))
    J0[:, xi(0)] = L0
    blocks.append(J0)
    rhs_fixed.append(L0 @ dyn.mu0)
    for t in range(T_obs):
        Wt = dyn.W[t] + 1e-12 * np.eye(n) * max(np.trace(dyn.W[t]), 1e-12)
        Lw = np.linalg.cholesky(np.linalg.inv(Wt)).T
        Jt = np.zeros((n, D))
        Jt[:, xi(t + 1)] = Lw
        Jt[:, xi(t)] = -Lw @ dyn.A[t]
        Jt[:, ui(t)] = -Lw @ dyn.B_all[t]
        blocks.append(Jt)
        rhs_fixed.append(np.zeros(n))
        Ju = np.zeros((M, D))
        Ju[:, ui(t)] = np.eye(M) / INPUT_PRIOR_STD
        blocks.append(Ju)
        rhs_fixed.append(np.zeros(M))
    n_fixed = sum(b.shape[0] for b in blocks)
    obs_rows = []
    for t in range(T_obs + 1):
        Jy = np.zeros((C.shape[0], D))
        Jy[:, xi(t)] = C / sy[:, None]
        obs_rows.append(("y", t, Jy))
        if ds.inputs is not None and t < T_obs:
            Jz = np.zeros((M, D))
            Jz[:, ui(t)] = np.diag(1.0 / su)
            obs_rows.append(("z", t, Jz))
    J = np.vstack(blocks + [r[2] for r in obs_rows])
    b_fixed = np.concatenate(rhs_fixed)
    E = ds.n_episodes
    Bobs = []
    for kind, t, _ in obs_rows:
        Bobs.append(ds.observations[:, t] / sy if kind == "y" else ds.inputs[:, t] / su)
    b = np.hstack([np.broadcast_to(b_fixed, (E, n_fixed)), np.hstack(Bobs)])  # (E, rows)
    H = J.T @ J
    Z = np.linalg.solve(H, J.T @ b.T).T  # (E, D)
    X = Z[:, :nx].reshape(E, T_obs + 1, n)
    U = Z[:, nx:].reshape(E, T_obs, M)
    return X, U
