"""solve_nash against independent oracles: textbook LQR, the DARE, best responses, Monte Carlo."""

import numpy as np
import pytest
import scipy.linalg

import ilqg_envs as il
from ilqg_envs import LinearGaussianDynamics, LQGame, QuadraticCosts
from ilqg_envs.errors import ConstrainedGameError, SingularSystemError
from ilqg_envs.scenarios import paper_linear_game, random_game


def textbook_lqr_gains(A, B, Q, R):
    """Homogeneous finite-horizon LQR (cost sum x_{k+1}'Q_k x_{k+1} + u_k'R_k u_k), written from scratch."""
    T = A.shape[0]
    S = Q[T - 1]
    K = []
    for t in range(T - 1, -1, -1):
        Kt = np.linalg.solve(R[t] + B[t].T @ S @ B[t], B[t].T @ S @ A[t])
        K.append(Kt)
        S = (Q[t - 1] if t else 0) + A[t].T @ S @ (A[t] - B[t] @ Kt)
    return np.array(K[::-1])


def one_player_game(seed, T=15, n=4, m=2, with_l=True):
    g = random_game(1, n, m, T, seed=seed)
    if not with_l:
        g = g.replace(costs=g.costs.replace(l=None))
    return g


@pytest.mark.parametrize("seed", range(5))
def test_one_player_equals_textbook_lqr(seed):
    g = one_player_game(seed, with_l=False)
    sol = il.solve_nash(g)
    K_ref = textbook_lqr_gains(g.dynamics.A, g.dynamics.B[0], g.costs.Q[0], g.costs.R[0])
    np.testing.assert_allclose(sol.strategy.K[0], K_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(sol.strategy.alpha[0], 0.0, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_one_player_affine_equals_augmented_lqr(seed):
    g = one_player_game(seed)
    sol = il.solve_nash(g)
    d, c = g.dynamics, g.costs
    K, a, J = il.core.lqr.lqr_affine(d.A, d.B[0], c.Q[0], c.l[0], c.R[0], d.W, d.mu0, d.Sigma0)
    np.testing.assert_allclose(sol.strategy.K[0], K, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(sol.strategy.alpha[0], a, rtol=1e-9, atol=1e-11)
    assert sol.expected_costs[0] == pytest.approx(J, rel=1e-10)


def test_long_horizon_matches_dare():
    rng = np.random.default_rng(3)
    n, m, T = 4, 2, 400
    A = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    V = rng.standard_normal((n, n))
    Q, R = V @ V.T + 0.1 * np.eye(n), np.eye(m) + 0.2 * np.ones((m, m))
    g = LQGame(LinearGaussianDynamics(A, [B], horizon=T), QuadraticCosts([Q], None, [R]))
    X = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K_inf = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)
    np.testing.assert_allclose(il.solve_nash(g).strategy.K[0][0], K_inf, rtol=0, atol=1e-8)


GAMES = [(s, [2, 3, 4][s % 3], 2 + s % 5, [1, 2][s % 2], 5 + (s * 7) % 26) for s in range(50)]


@pytest.mark.parametrize("seed, N, n, m, T", GAMES)
def test_nash_gap_zero_at_equilibrium_and_positive_off_it(seed, N, n, m, T):
    rng = np.random.default_rng(seed)
    dims = [int(v) for v in rng.integers(1, 3, size=N)] if m == 2 else 1
    g = random_game(N, n, dims, T, seed=seed)
    sol = il.solve_nash(g)
    J = il.expected_costs(g, sol.strategy)
    np.testing.assert_allclose(
        sol.expected_costs, J, rtol=1e-9, atol=1e-9
    )  # value function vs forward pass
    gap = il.nash_gap(g, sol.strategy)
    assert np.all(np.abs(gap) <= 1e-9 * (1 + np.abs(J))), gap
    # perturb player 0 only: its own best response is unique (R > 0), so its gap must be positive
    K = list(sol.strategy.K)
    K[0] = K[0] + 0.05 * rng.standard_normal(K[0].shape)
    bad = il.AffineStrategy(K, sol.strategy.alpha)
    gap_bad = il.nash_gap(g, bad)
    assert gap_bad[0] > 1e-6 * (1 + abs(J[0]))
    assert np.all(gap_bad >= -1e-9 * (1 + np.abs(il.expected_costs(g, bad))))


def test_monte_carlo_agrees_with_expected_costs():
    g = random_game(3, 4, [1, 2, 1], 12, seed=11)
    s = il.solve_nash(g).strategy
    R = 20_000
    roll = il.simulate(g, s, R, seed=123)
    mean, se = roll.costs.mean(0), roll.costs.std(0, ddof=1) / np.sqrt(R)
    J = il.expected_costs(g, s)
    assert np.all(np.abs(mean - J) < 4 * se), (mean, J, se)
    prop = il.propagate(g, s)
    se_x = roll.states.std(0, ddof=1) / np.sqrt(R)
    assert np.all(np.abs(roll.states.mean(0) - prop.mean_states) < 4.5 * se_x + 1e-12)
    # covariance at the final time within a loose band of its sampling error (~ sqrt(2/R) relative)
    emp = np.cov(roll.states[:, -1].T)
    assert np.allclose(
        emp, prop.covariances[-1], atol=6 * np.sqrt(2 / R) * np.abs(prop.covariances[-1]).max()
    )


def test_simulate_is_seeded():
    g = paper_linear_game(constrained=False)
    s = il.solve_nash(g).strategy
    a, b, c = (il.simulate(g, s, 50, seed=k) for k in (1, 1, 2))
    assert np.array_equal(a.states, b.states) and not np.array_equal(a.states, c.states)
    assert (
        a.states.shape == (50, 21, 3)
        and a.inputs[0].shape == (50, 20, 1)
        and a.costs.shape == (50, 3)
    )


def test_paper_example_is_an_equilibrium():
    g = paper_linear_game(constrained=False)
    s = il.solve_nash(g).strategy
    J = il.expected_costs(g, s)
    assert np.all(np.abs(il.nash_gap(g, s)) < 1e-10 * (1 + J))
    prop = il.propagate(g, s)
    assert prop.mean_states.shape == (21, 3) and prop.covariances.shape == (21, 3, 3)
    assert (
        np.abs(prop.mean_states[-1]).max() < np.abs(prop.mean_states[0]).max()
    )  # players steer to the origin


def test_batch_matches_single_solves():
    games = [random_game(3, 4, [1, 2, 1], 10, seed=k) for k in range(6)]
    batch = il.solve_nash_batch(games)
    assert len(batch) == 6 and batch.K.shape == (6, 10, 4, 4)
    for k, g in enumerate(games):
        single = il.solve_nash(g)
        sol = batch.solution(k)
        for i in range(3):
            np.testing.assert_allclose(
                sol.strategy.K[i], single.strategy.K[i], rtol=1e-12, atol=1e-13
            )
            np.testing.assert_allclose(
                sol.strategy.alpha[i], single.strategy.alpha[i], rtol=1e-12, atol=1e-13
            )
            np.testing.assert_allclose(sol.P[i], single.P[i], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(sol.expected_costs, single.expected_costs, rtol=1e-12)
    with pytest.raises(il.errors.GameDimensionError, match=r"games\[1\]: expected shape"):
        il.solve_nash_batch([games[0], random_game(3, 4, 1, 10)])


def singular_game(s=2.0):
    """Phi_{T-1} = [[2, 2], [s, 1 + s^2/4]], det (s - 2)^2 / 2: singular at s = 2 (B^1 = e1, B^2 = e2, R = 1)."""
    Q1 = np.array([[1.0, 2.0], [2.0, 4.0]])
    Q2 = np.array([[4.0, s], [s, s * s / 4.0]])
    d = LinearGaussianDynamics(np.eye(2), [np.eye(2)[:, [0]], np.eye(2)[:, [1]]], horizon=1)
    return LQGame(d, QuadraticCosts([Q1, Q2], None, [np.eye(1), np.eye(1)]))


def test_singular_stacked_matrix_raises():
    with pytest.raises(SingularSystemError, match=r"singular at t = 0") as e:
        il.solve_nash(singular_game())
    assert e.value.t == 0
    with pytest.raises(
        SingularSystemError,
        match=r"badly conditioned at t = 0 \(condition number [0-9.e+]+ > 1e\+12\)",
    ):
        il.solve_nash(singular_game(2.0 - 1e-6))
    sol = il.solve_nash(singular_game(2.0 - 1e-3))
    assert sol.condition_numbers.shape == (1,) and np.isfinite(sol.condition_numbers).all()


def test_constrained_game_points_to_solve_gne():
    with pytest.raises(
        ConstrainedGameError,
        match=r"has 40 shared constraints; solve_nash is for unconstrained games, use solve_gne",
    ):
        il.solve_nash(paper_linear_game(constrained=True))


def test_strategy_shape_mismatch_in_evaluation():
    g = paper_linear_game(constrained=False)
    s = il.solve_nash(random_game(3, 3, 1, 10)).strategy
    with pytest.raises(
        il.errors.GameDimensionError, match=r"strategy: expected horizon T = 20, found 10"
    ):
        il.expected_costs(g, s)
    with pytest.raises(
        il.errors.GameDimensionError, match=r"n_rollouts: expected an integer >= 1, found 0"
    ):
        il.simulate(g, il.solve_nash(g).strategy, 0)
