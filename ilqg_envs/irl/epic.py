"""EPIC reward distance (Gleave et al. 2021, "Quantifying Differences in Reward Functions"), per agent.

EPIC compares two rewards after removing what potential shaping can change.  For a stationary
reward Gleave et al. canonicalise under independent state and action distributions D_S, D_A,

    C(R)(s, a, s') = R(s, a, s') + gamma E[R(s', A, S')] - E[R(s, A, S')] - gamma E[R(S, A, S')],

and take the Pearson distance D(R_a, R_b) = sqrt((1 - rho(C(R_a), C(R_b))) / 2) over a coverage
distribution of transitions; it is 0 for R_b = c R_a + shaping (c > 0) and at most 1.

Our rewards are finite-horizon and time-indexed, r(x_t, u_t, x_{t+1}, t), undiscounted (gamma = 1),
and shaping is r + Phi_{t+1}(x_{t+1}) - Phi_t(x_t) with Phi_T = 0 (the condition under which a
finite-horizon potential leaves every policy's ranking unchanged).  The canonical form we use is

    D(r)(x, u, x', t) = r(x, u, x', t) + E[r(x', U_{t+1}, X_{t+2}, t+1)] - E[r(x, U_t, X_{t+1}, t)]
    C(r) = D(r) - mean over the coverage transitions at time t of D(r)

(the second term is 0 when t+1 = T), with U_s, X_s drawn independently from the coverage's inputs
at time s and states at time s.  For shaped r, D(r) changes by E[Phi_{t+2}] - E[Phi_{t+1}], a
constant per t, which the per-t centring removes (the last term of Gleave et al.'s form plays the
same role for a stationary reward).  The expectations are Monte-Carlo averages over ``n_samples``
pairs (U_s, X_{s+1}) drawn once per time s and shared by every transition and both rewards, so
the invariances hold exactly (to round-off) for every sample size.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .rewards import Coverage, as_rewards, coverage_of, evaluate_rewards

__all__ = ["epic_distance", "canonicalise", "pearson_distance"]


def _samples(cov: Coverage, n_samples: int, rng: np.random.Generator):
    """Per time s = 0..T-1: (U_s (k, M), X_{s+1} (k, n)) from independent episodes."""
    E, T = cov.inputs.shape[:2]
    iu = rng.integers(E, size=(T, n_samples))
    ix = rng.integers(E, size=(T, n_samples))
    s = np.arange(T)[:, None]
    return cov.inputs[iu, s], cov.states[ix, s + 1]


def canonicalise(rewards, coverage, n_samples: int = 32, seed: int = 0) -> np.ndarray:
    """Canonical rewards C(r_i) on the coverage transitions, (N, E T) (module docstring)."""
    cov = coverage_of(coverage)
    rw = as_rewards(rewards, len(cov.input_dims), "reward")
    if not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise ConfigError(f"n_samples: expected an integer >= 1, found {n_samples!r}")
    rng = np.random.default_rng(seed)
    Us, Xs = _samples(cov, int(n_samples), rng)
    x, u, xn, t = cov.flat()
    b, k, T = x.shape[0], int(n_samples), cov.T
    base = evaluate_rewards(rw, x, u, xn, t, "reward")
    # E[r(x, U_t, X_{t+1}, t)]
    rep = lambda a: np.repeat(a, k, axis=0)  # noqa: E731
    cur = evaluate_rewards(
        rw, rep(x), Us[t].reshape(b * k, -1), Xs[t].reshape(b * k, -1), rep(t), "reward"
    )
    cur = cur.reshape(-1, b, k).mean(axis=2)
    # E[r(x', U_{t+1}, X_{t+2}, t+1)], zero at t + 1 = T
    nxt = np.zeros_like(base)
    keep = t + 1 < T
    if np.any(keep):
        tk = t[keep] + 1
        bk = int(keep.sum())
        v = evaluate_rewards(
            rw,
            rep(xn[keep]),
            Us[tk].reshape(bk * k, -1),
            Xs[tk].reshape(bk * k, -1),
            rep(tk),
            "reward",
        )
        nxt[:, keep] = v.reshape(-1, bk, k).mean(axis=2)
    D = base + nxt - cur
    out = np.empty_like(D)
    for s in range(T):
        sel = t == s
        out[:, sel] = D[:, sel] - D[:, sel].mean(axis=1, keepdims=True)
    return out


def pearson_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sqrt((1 - rho) / 2) row by row for (N, S) arrays; 0.5 (rho = 0) when a row is constant."""
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean(axis=1, keepdims=True)
    den = np.sqrt((a**2).sum(axis=1) * (b**2).sum(axis=1))
    rho = np.where(den > 0, (a * b).sum(axis=1) / np.where(den > 0, den, 1.0), 0.0)
    return np.sqrt(np.clip((1.0 - rho) / 2.0, 0.0, 1.0))


def epic_distance(reward_a, reward_b, coverage, n_samples: int = 32, seed: int = 0) -> np.ndarray:
    """EPIC distance of every agent's reward, (N,), in [0, 1].

    Args:
        reward_a, reward_b: :class:`QuadraticCosts` or sequences of N callables r_i(x, u, x_next, t)
            (batched, see :mod:`ilqg_envs.irl.rewards`).
        coverage: a :class:`Dataset` or a :class:`Coverage` of transitions.
        n_samples: Monte-Carlo pairs per time for the canonicalisation's expectations.
        seed: the seed of those draws (shared by both rewards).

    Returns:
        (N,) sqrt((1 - rho_i) / 2), rho_i the Pearson correlation of the canonicalised rewards.
    """
    cov = coverage_of(coverage)
    ca = canonicalise(reward_a, cov, n_samples, seed)
    cb = canonicalise(reward_b, cov, n_samples, seed)
    return pearson_distance(ca, cb)
