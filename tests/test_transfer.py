"""Transferability (ilqg_envs.core.transfer) against independent oracles: hand computations,
distribution moments, cvxpy's nearest-PSD projection, single-player optimality, the scale
invariance of Nash policies, Monte Carlo, and plain-float evaluations of the bound."""

import numpy as np
import pytest

import ilqg_envs as il
from ilqg_envs import LinearGaussianDynamics, LQGame, QuadraticCosts
from ilqg_envs.core.transfer import (
    cost_value_perturbation,
    cost_value_perturbation_mc,
    costs_epsilon,
    dynamics_epsilon,
    perturb_costs,
    perturb_dynamics,
    transfer_bound,
    transfer_bound_log10,
    uniform_norm_bound,
)
from ilqg_envs.errors import (
    ConfigError,
    ConstrainedGameError,
    GameDimensionError,
    InsufficientDataError,
    InvalidGameError,
)
from ilqg_envs.scenarios import paper_linear_game, random_game


def scaled_costs(costs: QuadraticCosts, factors) -> QuadraticCosts:
    """Each player's (Q, l, R) times a positive factor: the same Nash policy on any dynamics."""
    return QuadraticCosts(
        [f * q for f, q in zip(factors, costs.Q)],
        [f * v for f, v in zip(factors, costs.l)],
        [f * r for f, r in zip(factors, costs.R)],
    )


# ---------------------------------------------------------------------------------------------
# perturb_dynamics


@pytest.mark.parametrize("kind", ["uniform", "gaussian"])
def test_zero_epsilon_is_identity(kind):
    g = random_game(2, 3, [1, 2], 6, seed=0)
    d = perturb_dynamics(g.dynamics, 0.0, kind=kind, seed=1)
    np.testing.assert_array_equal(d.A, g.dynamics.A)
    for b, b0 in zip(d.B, g.dynamics.B):
        np.testing.assert_array_equal(b, b0)
    c = perturb_costs(g.costs, 0.0, kind=kind, seed=1)
    assert c.costs is g.costs and c.max_correction == 0.0 and c.theta_epsilon == 0.0


def test_zero_epsilon_direction_is_identity():
    g = random_game(2, 3, 1, 4, seed=0)
    direction = (np.ones((3, 3)), [np.ones((3, 1)), np.ones((3, 1))])
    d = perturb_dynamics(g.dynamics, 0.0, kind="direction", direction=direction)
    assert dynamics_epsilon(d, g.dynamics) == 0.0


def test_uniform_dynamics_perturbation_law_and_parts():
    g = random_game(2, 6, [2, 3], 50, seed=3)
    eps = 0.05
    d = perturb_dynamics(g.dynamics, eps, seed=7)
    dA = (d.A - g.dynamics.A).ravel()
    assert np.all(np.abs(dA) <= eps) and np.abs(dA).max() > 0.9 * eps
    # U[-eps, eps]: mean 0, variance eps^2/3 (var of x^2 is 4 eps^4 / 45); 4 standard errors.
    k = dA.size
    assert abs(dA.mean()) < 4 * eps / np.sqrt(3 * k)
    assert abs((dA**2).mean() - eps**2 / 3) < 4 * np.sqrt(4 * eps**4 / 45 / k)
    # untouched parts, and common random numbers across `parts`
    dB_only = perturb_dynamics(g.dynamics, eps, seed=7, parts="B")
    dA_only = perturb_dynamics(g.dynamics, eps, seed=7, parts="A")
    np.testing.assert_array_equal(dB_only.A, g.dynamics.A)
    np.testing.assert_array_equal(dA_only.A, d.A)
    for b, bb, ba, b0 in zip(d.B, dB_only.B, dA_only.B, g.dynamics.B):
        np.testing.assert_array_equal(bb, b)
        np.testing.assert_array_equal(ba, b0)
        assert np.all(np.abs(b - b0) <= eps) and np.any(b != b0)
    for name in ("W", "mu0", "Sigma0"):
        np.testing.assert_array_equal(getattr(d, name), getattr(g.dynamics, name))
    # seeded
    np.testing.assert_array_equal(perturb_dynamics(g.dynamics, eps, seed=7).A, d.A)
    assert np.any(perturb_dynamics(g.dynamics, eps, seed=8).A != d.A)
    rng = np.random.default_rng(7)
    np.testing.assert_array_equal(perturb_dynamics(g.dynamics, eps, seed=rng).A, d.A)


def test_gaussian_dynamics_perturbation_moments():
    g = random_game(1, 8, 1, 60, seed=1)
    eps = 0.02
    dA = (perturb_dynamics(g.dynamics, eps, kind="gaussian", seed=2).A - g.dynamics.A).ravel()
    k = dA.size
    assert abs(dA.mean()) < 4 * eps / np.sqrt(k)
    assert abs((dA**2).mean() - eps**2) < 4 * np.sqrt(2 * eps**4 / k)


def test_time_invariant_perturbation():
    g = paper_linear_game(constrained=False, horizon=7)
    d = perturb_dynamics(g.dynamics, 0.1, seed=0, per_step=False)
    dA = d.A - g.dynamics.A
    assert np.any(dA[0] != 0)
    np.testing.assert_array_equal(dA, np.broadcast_to(dA[0], dA.shape))


def test_direction_is_scaled_to_epsilon():
    g = random_game(2, 3, [1, 2], 5, seed=2)
    rng = np.random.default_rng(0)
    dA = rng.standard_normal((5, 3, 3))
    dB = [rng.standard_normal((3, 1)), rng.standard_normal((5, 3, 2))]
    for parts in ("A", "B", "AB"):
        d = perturb_dynamics(g.dynamics, 0.03, kind="direction", direction=(dA, dB), parts=parts)
        assert dynamics_epsilon(d, g.dynamics) == pytest.approx(0.03, rel=1e-12)
    d = perturb_dynamics(g.dynamics, 0.03, kind="direction", direction=(dA, None), parts="A")
    s = (d.A - g.dynamics.A)[0, 0, 0] / dA[0, 0, 0]
    np.testing.assert_allclose(d.A - g.dynamics.A, s * dA, rtol=1e-10, atol=1e-15)
    assert s > 0


def test_perturb_dynamics_errors():
    dyn = random_game(2, 3, 1, 4, seed=0).dynamics
    with pytest.raises(
        ConfigError, match=r"epsilon: expected a finite real number >= 0, found -0.1"
    ):
        perturb_dynamics(dyn, -0.1)
    with pytest.raises(
        ConfigError,
        match=r"kind: expected one of \['uniform', 'gaussian', 'direction'\], found 'laplace'",
    ):
        perturb_dynamics(dyn, 0.1, kind="laplace")
    with pytest.raises(ConfigError, match=r"parts: expected one of \['A', 'B', 'AB'\], found 'C'"):
        perturb_dynamics(dyn, 0.1, parts="C")
    with pytest.raises(
        ConfigError, match=r"seed: expected an int >= 0 or a numpy Generator, found 1.5"
    ):
        perturb_dynamics(dyn, 0.1, seed=1.5)
    with pytest.raises(
        ConfigError, match=r"direction: kind='direction' needs direction=\(dA, dB\), found None"
    ):
        perturb_dynamics(dyn, 0.1, kind="direction")
    with pytest.raises(
        ConfigError, match=r"direction: parts='AB' perturbs B, so dB must be given, found None"
    ):
        perturb_dynamics(dyn, 0.1, kind="direction", direction=(np.eye(3), None))
    with pytest.raises(
        GameDimensionError,
        match=r"direction\[0\] \(dA\): expected shape \(4, 3, 3\) or \(3, 3\), found \(2, 2\)",
    ):
        perturb_dynamics(dyn, 0.1, kind="direction", direction=(np.eye(2), None), parts="A")
    with pytest.raises(
        InvalidGameError,
        match=r"direction: expected a nonzero direction on parts 'A', found all zeros",
    ):
        perturb_dynamics(dyn, 0.1, kind="direction", direction=(np.zeros((3, 3)), None), parts="A")
    with pytest.raises(
        GameDimensionError, match=r"dynamics: expected LinearGaussianDynamics, found LQGame"
    ):
        perturb_dynamics(random_game(1, 2, 1, 3), 0.1)


# ---------------------------------------------------------------------------------------------
# dynamics_epsilon, costs_epsilon


def test_dynamics_epsilon_by_hand():
    A = np.tile(np.eye(2), (3, 1, 1))
    B = [np.zeros((3, 2, 1)), np.zeros((3, 2, 2))]
    base = LinearGaussianDynamics(A, B)
    A2 = A.copy()
    A2[1] += 0.1 * np.array(
        [[1.0, 2.0], [2.0, 1.0]]
    )  # eigenvalues 0.3, -0.1: spectral 0.3 (Frobenius 0.316, max-abs 0.2)
    B2 = [B[0].copy(), B[1].copy()]
    B2[0][2] += np.array([[0.1], [0.2]])  # norm 0.2236
    other = LinearGaussianDynamics(A2, B2)
    assert dynamics_epsilon(other, base) == pytest.approx(0.3, rel=1e-12)
    assert dynamics_epsilon(base, other) == pytest.approx(0.3, rel=1e-12)
    B2[1][0] += np.array([[0.3, 0.0], [0.0, 0.4]])  # spectral 0.4 (Frobenius 0.5)
    assert dynamics_epsilon(LinearGaussianDynamics(A2, B2), base) == pytest.approx(0.4, rel=1e-12)
    assert dynamics_epsilon(base, base) == 0.0
    with pytest.raises(
        GameDimensionError,
        match=r"dynamics_b: expected input sizes \(1, 2\) \(as dynamics_a\), found \(1, 1\)",
    ):
        dynamics_epsilon(base, LinearGaussianDynamics(A, [B[0], B[0]]))
    with pytest.raises(
        GameDimensionError, match=r"dynamics_b: expected horizon T = 3 \(as dynamics_a\), found 2"
    ):
        dynamics_epsilon(base, LinearGaussianDynamics(A[:2], [b[:2] for b in B]))


def test_costs_epsilon_by_hand():
    c = QuadraticCosts([np.eye(2)], [np.zeros(2)], [np.eye(1)], horizon=2)
    Q = np.tile(np.eye(2), (2, 1, 1))
    Q[0, 0, 0] += 0.3
    l = np.zeros((2, 2))
    l[1] = (0.3, 0.4)  # norm 0.5 at index 1
    R = np.tile(np.eye(1), (2, 1, 1))
    R[0] += 1.2  # index 0: sqrt(0.3^2 + 1.2^2) = 1.2369 > 0.5
    d = QuadraticCosts([Q], [l], [R])
    assert costs_epsilon(d, c) == pytest.approx(np.sqrt(0.09 + 1.44), rel=1e-12)
    with pytest.raises(GameDimensionError, match=r"costs_b: expected 1 players, found 2"):
        costs_epsilon(c, QuadraticCosts([np.eye(2)] * 2, None, [np.eye(1)] * 2, horizon=2))


# ---------------------------------------------------------------------------------------------
# perturb_costs


def nearest_psd_cvxpy(M, floor):
    """Independent oracle: argmin ||X - M||_F over symmetric X with X >= floor I (an SDP)."""
    import cvxpy as cp

    k = M.shape[0]
    X = cp.Variable((k, k), symmetric=True)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(X - M)), [X - floor * np.eye(k) >> 0])
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL
    return X.value, np.sqrt(prob.value)


def test_perturbed_costs_valid_and_correction_right():
    # singular Q (as identified Q often are) and a small R: the noise makes them invalid
    T = 4
    costs = QuadraticCosts(
        [np.diag([1.0, 0.0, 0.0]), np.zeros((3, 3))],
        [np.ones(3), np.zeros(3)],
        [np.array([[0.01]]), 2 * np.eye(2)],
        horizon=T,
    )
    eps, r_min = 0.05, 1e-3
    res = perturb_costs(costs, eps, seed=11, r_min=r_min)
    assert res.n_projected > 0 and res.max_correction > 0
    for i in range(2):
        dQ = res.raw_Q[i] - costs.Q[i]
        np.testing.assert_array_equal(dQ, np.swapaxes(dQ, -1, -2))
        assert np.all(np.abs(dQ) <= eps) and np.any(dQ != 0)
        dl = res.costs.l[i] - costs.l[i]
        assert np.all(np.abs(dl) <= eps) and np.any(dl != 0)
        assert np.linalg.eigvalsh(res.costs.Q[i]).min() >= -1e-12
        assert np.linalg.eigvalsh(res.costs.R[i]).min() >= r_min * (1 - 1e-9)
        for k in range(T):
            for raw, valid, corr, floor in (
                (res.raw_Q[i][k], res.costs.Q[i][k], res.correction_Q[i, k], 0.0),
                (res.raw_R[i][k], res.costs.R[i][k], res.correction_R[i, k], r_min),
            ):
                assert corr == pytest.approx(np.linalg.norm(valid - raw), rel=1e-9, abs=1e-15)
                if corr == 0:
                    np.testing.assert_array_equal(valid, raw)  # valid ones are left untouched
                    assert np.linalg.eigvalsh(raw).min() >= floor
                else:
                    X, dist = nearest_psd_cvxpy(raw, floor)
                    assert corr == pytest.approx(dist, rel=1e-4, abs=1e-7)
                    np.testing.assert_allclose(valid, X, atol=1e-5)
    assert res.theta_epsilon == pytest.approx(costs_epsilon(res.costs, costs), rel=1e-12)


def test_perturb_costs_parts_and_seed():
    g = random_game(2, 3, 1, 5, seed=4)
    full = perturb_costs(g.costs, 0.01, seed=5)
    only_q = perturb_costs(g.costs, 0.01, seed=5, parts="Q")
    for i in range(2):
        np.testing.assert_array_equal(only_q.costs.Q[i], full.costs.Q[i])
        np.testing.assert_array_equal(only_q.costs.l[i], g.costs.l[i])
        np.testing.assert_array_equal(only_q.costs.R[i], g.costs.R[i])
        assert np.any(full.costs.R[i] != g.costs.R[i])
    np.testing.assert_array_equal(perturb_costs(g.costs, 0.01, seed=5).costs.l[1], full.costs.l[1])
    g_inv = perturb_costs(g.costs, 0.01, seed=5, per_step=False).costs
    dq = g_inv.Q[0] - g.costs.Q[0]
    np.testing.assert_allclose(dq, np.broadcast_to(dq[0], dq.shape), atol=1e-15)


def test_perturb_costs_errors():
    c = random_game(1, 2, 1, 3).costs
    with pytest.raises(
        ConfigError,
        match=r"parts: expected a non-empty combination of the letters 'Q', 'l', 'R', found 'QX'",
    ):
        perturb_costs(c, 0.1, parts="QX")
    with pytest.raises(ConfigError, match=r"r_min: expected a finite real number > 0, found 0.0"):
        perturb_costs(c, 0.1, r_min=0)
    with pytest.raises(
        ConfigError, match=r"kind: expected one of \['uniform', 'gaussian'\], found 'direction'"
    ):
        perturb_costs(c, 0.1, kind="direction")
    with pytest.raises(ConfigError, match=r"epsilon: expected a real number >= 0, found 'big'"):
        perturb_costs(c, "big")


# ---------------------------------------------------------------------------------------------
# cost_value_perturbation


def test_zero_when_identified_costs_reproduce_the_policy():
    g = random_game(3, 4, [1, 2, 1], 12, seed=5)
    ident = scaled_costs(g.costs, [0.5, 3.0, 1.7])
    scale = np.abs(il.expected_costs(g, il.solve_nash(g).strategy)).max()
    r0 = cost_value_perturbation(g, ident)  # epsilon = 0: the expert's own dynamics
    np.testing.assert_allclose(r0.per_player, 0.0, atol=1e-10 * scale)
    assert r0.policy_gap_K < 1e-10 and r0.policy_gap_alpha < 1e-10
    # a per-player scale leaves the Nash policy unchanged on *any* dynamics
    d = perturb_dynamics(g.dynamics, 0.05, seed=1)
    r = cost_value_perturbation(g, ident, d)
    np.testing.assert_allclose(r.per_player, 0.0, atol=1e-9 * scale)
    exact = cost_value_perturbation(g, g.costs, d)
    assert np.all(exact.per_player == 0.0) and exact.total == 0.0


def perturbation_curve(game, epsilons, seed=0):
    """Definition 2 on (A', B') = perturb(A, B) and theta_hat = perturb(theta) with one fixed seed."""
    out = []
    for eps in epsilons:
        d = perturb_dynamics(game.dynamics, eps, seed=seed)
        c = perturb_costs(game.costs, eps, seed=seed + 1).costs
        out.append(cost_value_perturbation(game, c, d))
    return out


def test_grows_with_epsilon_and_is_linear_for_small_epsilon():
    g = random_game(2, 3, [1, 2], 10, seed=1)
    eps = np.array([1e-5, 1e-4, 1e-3, 1e-2, 5e-2])
    res = perturbation_curve(g, eps)
    mag = np.array([r.abs_total for r in res])
    assert np.all(np.diff(mag) > 0)
    ratio = mag / eps
    dev = np.abs(ratio / ratio[0] - 1)
    assert np.all(np.diff(dev[1:]) > 0)  # departures from linear growth increase with epsilon
    assert dev[1] < 0.01 and dev[2] < 0.05  # and vanish as epsilon -> 0 (a constant ratio)
    # policy gap grows linearly too (Proposition 2's O(eps))
    gaps = np.array([r.policy_gap_K for r in res]) / eps
    assert abs(gaps[1] / gaps[0] - 1) < 0.01


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_single_player_is_nonpositive_and_second_order(seed):
    # One player: the expert's policy is optimal for theta_E on (A', B'), so Definition 2's
    # difference is <= 0, and it is quadratic in the policy error (stationarity at the optimum).
    g = random_game(1, 3, 2, 8, seed=seed)
    eps = np.array([1e-3, 2e-3, 4e-3])
    vals = np.array([r.per_player[0] for r in perturbation_curve(g, eps, seed=seed)])
    assert np.all(vals <= 0) and np.all(vals < 0)
    q = vals / eps**2
    assert abs(q[1] / q[0] - 1) < 0.1 and abs(q[2] / q[0] - 1) < 0.2


def test_monte_carlo_agrees_with_exact():
    g = paper_linear_game(constrained=False, horizon=10, noise=0.05)
    d = perturb_dynamics(g.dynamics, 0.1, seed=3)
    c = perturb_costs(g.costs, 0.1, seed=4).costs
    exact = cost_value_perturbation(g, c, d)
    world = LQGame(d, g.costs)
    R = 4000
    e = il.simulate(world, exact.expert_strategy, R, seed=9).costs
    i = il.simulate(world, exact.identified_strategy, R, seed=9).costs  # same seed: paired samples
    mc = cost_value_perturbation_mc(e, i, paired=True)
    assert np.all(np.abs(mc.per_player - exact.per_player) < 4 * mc.per_player_se)
    assert abs(mc.total - exact.total) < 4 * mc.total_se
    unpaired = cost_value_perturbation_mc(
        e, il.simulate(world, exact.identified_strategy, R, seed=10).costs
    )
    assert abs(unpaired.total - exact.total) < 4 * unpaired.total_se
    assert mc.total_se < unpaired.total_se  # common random numbers pay off


def test_monte_carlo_helper_by_hand():
    E = np.array([[1.0, 0.0], [2.0, 1.0], [3.0, 2.0]])
    I = np.zeros((3, 2))
    p = cost_value_perturbation_mc(E, I, paired=True)
    np.testing.assert_allclose(p.per_player, [2.0, 1.0])
    np.testing.assert_allclose(p.per_player_se, [1 / np.sqrt(3)] * 2)
    assert p.total == pytest.approx(3.0) and p.total_se == pytest.approx(2 / np.sqrt(3))
    u = cost_value_perturbation_mc(E, np.array([[1.0, 1.0], [1.0, 3.0]]))
    np.testing.assert_allclose(u.per_player, [1.0, -1.0])
    np.testing.assert_allclose(u.per_player_se, [np.sqrt(1 / 3), np.sqrt(1 / 3 + 2 / 2)])
    assert u.total == pytest.approx(0.0, abs=1e-12)
    assert u.total_se == pytest.approx(np.sqrt(4 / 3 + 2 / 2))
    with pytest.raises(
        InsufficientDataError,
        match=r"expert_samples: expected at least 2 samples for a standard error, found 1",
    ):
        cost_value_perturbation_mc(E[:1], I)
    with pytest.raises(
        GameDimensionError,
        match=r"identified_samples: paired=True needs 3 samples \(as expert_samples\), found 2",
    ):
        cost_value_perturbation_mc(E, I[:2], paired=True)
    with pytest.raises(
        GameDimensionError,
        match=r"identified_samples: expected 2 players \(as expert_samples\), found 1",
    ):
        cost_value_perturbation_mc(E, I[:, :1])


def test_cost_value_perturbation_errors():
    g = paper_linear_game(constrained=True, horizon=5)
    with pytest.raises(ConstrainedGameError, match=r"expert_game: has 10 shared constraints"):
        cost_value_perturbation(g, g.costs)
    gu = g.replace(constraints=None)
    other = random_game(2, 3, 1, 5).costs
    with pytest.raises(GameDimensionError, match=r"identified_costs: expected 3 players, found 2"):
        cost_value_perturbation(gu, other)
    with pytest.raises(
        GameDimensionError,
        match=r"perturbed_dynamics: expected T = 5, n = 3, input sizes \(1, 1, 1\)",
    ):
        cost_value_perturbation(gu, gu.costs, paper_linear_game(horizon=6).dynamics)
    with pytest.raises(
        GameDimensionError, match=r"identified_costs: expected QuadraticCosts, found LQGame"
    ):
        cost_value_perturbation(gu, gu)


# ---------------------------------------------------------------------------------------------
# xi and Theorem 1's bound


def scalar_lqr_gain(q, r, T):
    """K_t of the scalar LQR x+ = x + u, cost sum q x_{k+1}^2 + r u_k^2, written from scratch."""
    s, K = q, []
    for t in range(T - 1, -1, -1):
        k = s / (r + s)
        K.append(k)
        s = (q if t else 0.0) + s * (1 - k)
    return np.array(K[::-1])


def test_xi_of_the_paper_game_by_hand():
    T = 6
    g = paper_linear_game(constrained=False, horizon=T, noise=0.02)
    nb = uniform_norm_bound(g, il.solve_nash(g).strategy)
    # A = I, B^i = e_i: each player is a scalar LQR on its own state, K_t = diag(k^1_t, k^2_t, k^3_t)
    k = np.array(
        [scalar_lqr_gain(g.costs.Q[i][0, i, i], g.costs.R[i][0, 0, 0], T) for i in range(3)]
    )
    assert nb.terms["K"] == pytest.approx(k.max(), rel=1e-10)
    assert nb.terms["A"] == pytest.approx(1.0) and nb.terms["B"] == pytest.approx(1.0)
    assert nb.terms["W"] == pytest.approx(0.02) and nb.terms["Sigma0"] == pytest.approx(1.0)
    assert (
        nb.terms["mu0"] == pytest.approx(np.sqrt(2.0))
        and nb.terms["alpha"] == 0.0
        and nb.terms["l"] == 0.0
    )
    assert nb.terms["Q"] == pytest.approx(max(np.diag(q[0]).max() for q in g.costs.Q))
    assert nb.terms["R"] == pytest.approx(max(r[0, 0, 0] for r in g.costs.R))
    assert nb.xi == nb.raw == max(nb.terms.values()) > 1


def test_xi_uses_the_stacked_gain_and_offset():
    g = random_game(3, 4, [1, 2, 1], 6, seed=8)
    st = il.solve_nash(g).strategy
    nb = uniform_norm_bound(g, st)
    K_all = np.concatenate(st.K, axis=1)  # (T, M, n): rows of all players
    spectral = np.sqrt(max(np.linalg.eigvalsh(k.T @ k).max() for k in K_all))
    assert nb.terms["K"] == pytest.approx(spectral, rel=1e-10)
    assert nb.terms["K"] > max(
        np.sqrt(np.linalg.eigvalsh(k[t].T @ k[t]).max()) for k in st.K for t in range(6)
    )
    alpha_all = np.concatenate(st.alpha, axis=1)
    assert nb.terms["alpha"] == pytest.approx(np.sqrt((alpha_all**2).sum(axis=1)).max(), rel=1e-12)
    assert nb.terms["l"] == pytest.approx(
        max(np.sqrt((v**2).sum(axis=1)).max() for v in g.costs.l), rel=1e-12
    )


def test_xi_is_kept_above_one():
    dyn = LinearGaussianDynamics(
        0.5 * np.eye(2), [0.5 * np.eye(2)[:, [0]]], mu0=[0.1, 0.0], horizon=3
    )
    g = LQGame(dyn, QuadraticCosts([0.5 * np.eye(2)], None, [0.5 * np.eye(1)]))
    nb = uniform_norm_bound(g, il.solve_nash(g).strategy)
    assert nb.raw <= 0.5 + 1e-12 and nb.xi > 1.0 and nb.xi - 1.0 < 1e-15


def test_bound_by_hand_for_small_sizes():
    # T = 1, N = 2, xi = 2, eps = 1e-3, every O-constant one, in plain floats
    T, N, xi, eps = 1, 2, 2.0, 1e-3
    dK = N ** ((T + 2) ** 2) * xi ** (2 * (T + 2) ** 2) * eps
    da = N ** ((T + 2) ** 2 / 2) * xi ** (2 * (T + 2) ** 2) * eps
    Fbar = 2 * np.sqrt(N) * xi**2
    trace = T**3 * 4**T * N ** (T * T + 5 * T + 4.5) * xi ** (2 * T * T + 12 * T + 13) * eps
    nu = T**6 * N * Fbar ** (2 * T) * xi**7 * (np.sqrt(N) * xi * dK + da) + trace
    b = transfer_bound_log10(eps, T, N, xi)
    assert b.log10_delta_K == pytest.approx(np.log10(dK), rel=1e-12)
    assert b.log10_delta_alpha == pytest.approx(np.log10(da), rel=1e-12)
    assert b.log10_trace == pytest.approx(np.log10(trace), rel=1e-12)
    assert b.log10_F_bar == pytest.approx(np.log10(Fbar), rel=1e-12)
    assert b.log10_nu == pytest.approx(np.log10(nu), rel=1e-12)
    assert b.nu == pytest.approx(nu, rel=1e-10) and b.total == pytest.approx(N * nu, rel=1e-10)
    printed = eps * T**6 * N ** (T * T + 5 * T + 5.5) * xi ** (2 * T * T + 12 * T + 16)
    assert b.log10_nu_printed == pytest.approx(np.log10(printed), rel=1e-12)


def test_bound_is_monotone_and_does_not_overflow():
    eps = np.array([1e-4, 1e-3, 1e-2, 1e-1])
    b = transfer_bound_log10(eps, 20, 3, 2.0)
    assert np.all(np.isfinite(b.log10_nu)) and np.all(np.diff(b.log10_nu) > 0)
    np.testing.assert_allclose(np.diff(b.log10_nu), 1.0, rtol=1e-12)  # linear in epsilon
    assert np.all(np.isinf(b.nu))  # > 1e308: that is why it is in log10
    by_T = [transfer_bound_log10(1e-3, T, 3, 1.5).log10_nu for T in range(1, 30)]
    assert np.all(np.diff(by_T) > 0)
    by_N = [transfer_bound_log10(1e-3, 5, N, 1.5).log10_nu for N in range(1, 6)]
    assert np.all(np.diff(by_N) > 0)
    by_xi = [transfer_bound_log10(1e-3, 5, 2, xi).log10_nu for xi in (1.01, 1.5, 3.0)]
    assert np.all(np.diff(by_xi) > 0)
    assert transfer_bound_log10(0.0, 5, 2, 1.5).nu == 0.0
    # through games of growing horizon (xi from each game)
    games = [paper_linear_game(constrained=False, horizon=T) for T in (3, 5, 10, 20)]
    assert np.all(np.diff([transfer_bound(gm, None, 1e-2).log10_nu for gm in games]) > 0)


def test_bound_exceeds_the_measured_perturbation():
    for g in (paper_linear_game(constrained=False, horizon=20), random_game(2, 3, 1, 3, seed=2)):
        for eps, r in zip((1e-3, 1e-2, 1e-1), perturbation_curve(g, (1e-3, 1e-2, 1e-1), seed=4)):
            d = perturb_dynamics(g.dynamics, eps, seed=4)
            c = perturb_costs(g.costs, eps, seed=5)
            e_bound = max(dynamics_epsilon(d, g.dynamics), c.theta_epsilon)
            b = transfer_bound(g, None, e_bound)
            assert np.log10(r.abs_per_player.max()) < b.log10_nu
            assert np.log10(r.sum_abs) < b.log10_total


def test_bound_errors():
    with pytest.raises(
        ConfigError, match=r"xi: expected a finite real number > 1 \(eq. \(14\)\), found 1.0"
    ):
        transfer_bound_log10(1e-3, 5, 2, 1.0)
    with pytest.raises(ConfigError, match=r"T: expected an integer >= 1, found 0"):
        transfer_bound_log10(1e-3, 0, 2, 2.0)
    with pytest.raises(ConfigError, match=r"epsilon: expected finite real numbers >= 0"):
        transfer_bound_log10([1e-3, -1.0], 5, 2, 2.0)
    with pytest.raises(ConstrainedGameError, match=r"game: has 10 shared constraints"):
        transfer_bound(paper_linear_game(horizon=5), None, 1e-3)
    with pytest.raises(
        GameDimensionError, match=r"strategy: expected an AffineStrategy, found int"
    ):
        uniform_norm_bound(paper_linear_game(constrained=False, horizon=5), 3)


def test_bench_script_quick(capsys):
    from baselines.experiments import bench_transfer

    bench_transfer.main(["--quick"])
    out = capsys.readouterr().out
    assert "cost value perturbation [ms]" in out and "paper linear" in out


def test_identify_then_transfer_on_the_paper_game():
    inverse = pytest.importorskip("ilqg_envs.core.inverse")
    g = paper_linear_game(constrained=False)
    ident = inverse.identify(g.dynamics, il.solve_nash(g).strategy)
    assert ident.success, ident.message
    # the identified costs reproduce the expert's policy on the expert's dynamics: zero at epsilon = 0
    scale = np.abs(il.expected_costs(g, il.solve_nash(g).strategy)).max()
    r0 = cost_value_perturbation(g, ident.costs)
    np.testing.assert_allclose(r0.per_player, 0.0, atol=1e-8 * scale)
    eps = np.array([1e-4, 1e-3, 1e-2, 1e-1])
    res = []
    for e in eps:
        d = perturb_dynamics(g.dynamics, e, seed=1)
        c = perturb_costs(ident.costs, e, seed=2)
        res.append(
            (
                cost_value_perturbation(g, c.costs, d),
                max(dynamics_epsilon(d, g.dynamics), c.theta_epsilon),
            )
        )
    mag = np.array([r.abs_total for r, _ in res])
    assert np.all(np.diff(mag) > 0)
    ratio = mag / eps
    assert abs(ratio[1] / ratio[0] - 1) < 0.05  # linear for small epsilon
    for r, e_bound in res:
        assert np.log10(r.abs_per_player.max()) < transfer_bound(g, None, e_bound).log10_nu
