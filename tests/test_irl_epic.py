"""EPIC distance: invariances, an unrelated reward, and the identifiability null space."""

import numpy as np
import pytest

import ilqg_envs.irl as irl
from ilqg_envs.core.game import QuadraticCosts
from ilqg_envs.core.inverse import identify
from ilqg_envs.core.nash import solve_nash


@pytest.fixture(scope="module")
def ds():
    return irl.make_dataset("paper_linear_game", "full_state", 60, seed=0)


def _shaped(rewards, T, rng, n):
    """r + Phi_{t+1}(x') - Phi_t(x) with random quadratic-plus-linear potentials and Phi_T = 0."""
    S = [rng.standard_normal((n, n)) for _ in range(T + 1)]
    b = [rng.standard_normal(n) for _ in range(T + 1)]
    S[T], b[T] = np.zeros((n, n)), np.zeros(n)
    S, b = np.array(S), np.array(b)

    def phi(t, x):
        return np.einsum("bn,bnk,bk->b", x, S[t], x) + np.einsum("bn,bn->b", b[t], x)

    return [lambda x, u, xn, t, r=r: r(x, u, xn, t) + phi(t + 1, xn) - phi(t, x) for r in rewards]


def test_scaled_and_shaped_copies_have_distance_zero(ds):
    rng = np.random.default_rng(1)
    base = irl.quadratic_rewards(ds.true_costs)
    scaled = [
        lambda x, u, xn, t, r=r, c=c: c * r(x, u, xn, t) + 7.0
        for r, c in zip(base, (0.5, 3.0, 40.0))
    ]
    shaped = _shaped(scaled, ds.T, rng, ds.n_states)
    d = irl.epic_distance(ds.true_costs, shaped, ds)
    assert d.shape == (3,)
    assert d.max() < 1e-7
    # a changed reward is not at distance zero (the test can fail)
    c = ds.true_costs
    other = QuadraticCosts([q * np.array([1.0, 3.0, 0.2]) for q in c.Q], None, list(c.R))
    assert irl.epic_distance(c, other, ds).min() > 0.05


def test_unrelated_reward_is_near_its_expected_distance(ds):
    """An independent pseudo-random reward has correlation ~0 with any reward: distance ~ sqrt(1/2)."""
    rng = np.random.default_rng(2)
    v = rng.standard_normal(3)

    def noise(x, u, xn, t):
        return np.sin(1e4 * (xn @ v) + 1e3 * (x @ v))

    d = irl.epic_distance(ds.true_costs, [noise] * 3, ds, n_samples=8)
    # E*T = 1200 transitions: rho has standard error ~ 1/sqrt(1200) ~ 0.03, distance ~ 0.707 +- 0.015
    np.testing.assert_allclose(d, np.sqrt(0.5), atol=0.05)


def test_bounds_and_symmetry(ds):
    c = ds.true_costs
    assert irl.epic_distance(c, c, ds).max() < 1e-7
    flipped = [lambda x, u, xn, t, r=r: -r(x, u, xn, t) for r in irl.quadratic_rewards(c)]
    np.testing.assert_allclose(irl.epic_distance(c, flipped, ds), 1.0, atol=1e-7)
    other = QuadraticCosts([np.eye(3)] * 3, None, [np.eye(1)] * 3)
    np.testing.assert_allclose(
        irl.epic_distance(c, other, ds), irl.epic_distance(other, c, ds), atol=1e-12
    )


def test_policy_equivalent_costs_can_be_far_apart_in_epic(ds):
    """The identifiability null space: Algorithm 1's costs reproduce the policy exactly yet differ as rewards."""
    ident = identify(ds.dynamics, ds.true_strategy)
    assert ident.success
    hat = solve_nash(ds.true_game().replace(costs=ident.costs)).strategy
    dev = np.abs(hat.K_all - ds.true_strategy.K_all).max()
    assert dev < 1e-8
    d = irl.epic_distance(ds.true_costs, ident.costs, ds)
    assert d.max() > 0.1, d  # measured: see docs/irl.md, "EPIC and the null space"
