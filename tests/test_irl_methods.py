"""The benchmark's methods, each on a case with a known answer, and the max-likelihood gradient."""

import dataclasses

import numpy as np
import pytest

import ilqg_envs.irl as irl
from ilqg_envs.core.game import LinearGaussianDynamics, LQGame, QuadraticCosts
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.errors import DatasetError, GameDimensionError, InvalidGameError
from ilqg_envs.irl.basis import cost_basis, diagonal_basis, scenario_basis
from ilqg_envs.irl.methods import kkt_residual, max_likelihood
from ilqg_envs.scenarios import random_game


def test_method_names():
    assert set(irl.METHODS) == {"algorithm1", "behaviour_cloning", "kkt_residual", "max_likelihood"}
    for fit in irl.METHODS.values():
        with pytest.raises(DatasetError, match="Dataset"):
            fit("not a dataset")


def test_hand_edited_datasets_are_checked():
    ds = irl.make_dataset("paper_linear_game", "full_state", 6, seed=0)
    bad = ds.observations.copy()
    bad[2, 3, 1] = np.nan
    for fit in irl.METHODS.values():
        with pytest.raises(InvalidGameError, match="observations"):
            fit(dataclasses.replace(ds, observations=bad))
    with pytest.raises(GameDimensionError, match="inputs"):
        irl.METHODS["behaviour_cloning"](dataclasses.replace(ds, inputs=ds.inputs[:, :-1]))
    with pytest.raises(GameDimensionError, match="observations"):
        irl.score(dataclasses.replace(ds, observations=ds.observations[0]), ds.true_costs)


@pytest.mark.parametrize("regime", ["policy", "full_state"])
def test_algorithm1_reproduces_exact_data(regime):
    ds = irl.make_dataset("paper_linear_game", regime, 30, seed=0)
    s = irl.score(ds, irl.METHODS["algorithm1"](ds))
    assert s.policy_deviation < 1e-8
    assert abs(s.nominal_regret) < 1e-9


def test_behaviour_cloning_recovers_the_exact_policy():
    """Noise-free inputs are an exact affine function of the states: n + 1 spread episodes suffice."""
    ds = irl.make_dataset("random_game", "full_state", 12, seed=4)
    st = irl.METHODS["behaviour_cloning"](ds)
    np.testing.assert_allclose(st.K_all, ds.true_strategy.K_all, atol=1e-6)
    np.testing.assert_allclose(st.alpha_all, ds.true_strategy.alpha_all, atol=1e-6)


def _open_loop_nash(dyn, costs, x0):
    """Oracle: the open-loop Nash inputs of a deterministic LQ game by one stacked linear solve.

    x = Phi x0 + G u over the whole horizon; player i's first-order condition for its inputs is
    G_i'(2 Qbar x + lbar) + 2 Rbar_i u_i = 0.
    """
    T, n, M = dyn.T, dyn.n_states, sum(dyn.input_dims)
    Phi = np.zeros((T * n, n))
    G = np.zeros((T * n, T * M))
    X = np.eye(n)
    for k in range(T):
        X = dyn.A[k] @ X
        Phi[k * n : (k + 1) * n] = X
        for j in range(k + 1):
            Mj = dyn.B_all[j]
            for s in range(j + 1, k + 1):
                Mj = dyn.A[s] @ Mj
            G[k * n : (k + 1) * n, j * M : (j + 1) * M] = Mj
    rows, rhs = [], []
    for i, sl in enumerate(dyn.input_slices):
        cols = np.concatenate([np.arange(k * M + sl.start, k * M + sl.stop) for k in range(T)])
        Qb = np.kron(np.eye(T), costs.Q[i][0])
        lb = np.tile(costs.l[i][0], T)
        Rb = np.kron(np.eye(T), costs.R[i][0])
        Gi = G[:, cols]
        E = np.zeros((len(cols), T * M))
        E[np.arange(len(cols)), cols] = 1.0
        rows.append(2 * Gi.T @ Qb @ G + 2 * Rb @ E)
        rhs.append(-(2 * Gi.T @ Qb @ Phi @ x0 + Gi.T @ lb))
    u = np.linalg.solve(np.vstack(rows), np.concatenate(rhs)).reshape(T, M)
    xs = [x0]
    for k in range(T):
        xs.append(dyn.A[k] @ xs[-1] + dyn.B_all[k] @ u[k])
    return np.array(xs), u


def _dataset_from(dyn, costs, X, U):
    ds0 = irl.make_dataset(LQGame(dyn, costs), "full_state", 2, seed=0)
    return dataclasses.replace(ds0, observations=X, inputs=U)


def test_kkt_residual_recovers_open_loop_costs():
    """Known answer: on open-loop Nash trajectories the stationarity residual is zero at the truth."""
    rng = np.random.default_rng(0)
    n, T = 3, 16
    dyn = LinearGaussianDynamics(
        np.eye(n) + 0.1 * rng.standard_normal((n, n)),
        [rng.standard_normal((n, 1)) for _ in range(2)],
        mu0=np.zeros(n),
        Sigma0=np.eye(n),
        horizon=T,
    )
    q = [np.array([1.0, 0.5, 2.0]), np.array([0.3, 1.5, 0.7])]
    lv = [np.array([0.2, -0.4, 0.1]), np.array([-0.3, 0.0, 0.5])]
    r = [np.array([0.8]), np.array([1.2])]
    costs = QuadraticCosts([np.diag(v) for v in q], lv, [np.diag(v) for v in r], horizon=T)
    trajs = [_open_loop_nash(dyn, costs, rng.standard_normal(n)) for _ in range(30)]
    ds = _dataset_from(dyn, costs, np.array([x for x, _ in trajs]), np.array([u for _, u in trajs]))
    theta, basis = kkt_residual.fit_theta(ds)
    assert basis.kind == "diagonal"
    for i in range(2):  # normalisation: the R weights sum to m_i = 1
        truth = np.concatenate([q[i], lv[i], r[i]]) / r[i].sum()
        np.testing.assert_allclose(basis.player(theta, i), truth, atol=1e-6)
    # the same data cut to its first half: the free last costate is projected out.  The truth still
    # has zero residual and so has the fit; here the linear terms are not identified (the projected
    # Gram matrix has a 3-dimensional null space), so only the residual is checked.
    half = dataclasses.replace(ds, observations=ds.observations[:, :9], inputs=ds.inputs[:, :8])
    theta_h, _ = kkt_residual.fit_theta(half)
    for i in range(2):
        G = kkt_residual.residual_matrix(
            dyn, half.observations, half.inputs, basis, i, terminal=False
        )
        truth = np.concatenate([q[i], lv[i], r[i]]) / r[i].sum()
        scale = np.abs(G).max()
        assert truth @ G @ truth < 1e-12 * scale
        assert basis.player(theta_h, i) @ G @ basis.player(theta_h, i) < 1e-9 * scale
        np.testing.assert_allclose(
            basis.player(theta_h, i)[:3], truth[:3], atol=1e-4
        )  # q still identified


def test_ml_riccati_matches_solve_nash():
    """Oracle: the core solver, on a time-varying random game and random diagonal weights."""
    game = random_game(3, 4, [1, 2, 1], 12, seed=5)
    rng = np.random.default_rng(0)
    basis = diagonal_basis(4, (1, 2, 1), 12)
    theta = np.concatenate(
        [
            np.concatenate([rng.uniform(0.1, 2, 4), rng.standard_normal(4), rng.uniform(0.5, 2, m)])
            for m in (1, 2, 1)
        ]
    )
    K, alpha = max_likelihood.riccati(game.dynamics, basis, theta[None])
    st = solve_nash(LQGame(game.dynamics, basis.costs(theta))).strategy
    np.testing.assert_allclose(K[0], st.K_all, atol=1e-11)
    np.testing.assert_allclose(alpha[0], st.alpha_all, atol=1e-11)


def test_scenario_basis_contains_the_truth():
    for name, weights in (
        ("robots", [1.0, 20.0, 0.1, 0.5, 1.0]),
        ("intersection", [100.0, 100.0, 80.0, 1.0, 50.0, 0.04, 500.0, 200.0]),
    ):
        basis, _ = scenario_basis(name)
        game = irl.datasets.resolve_scenario(name)[1]
        theta = np.tile(weights, game.n_players)
        c = basis.costs(theta)
        for i in range(game.n_players):
            np.testing.assert_allclose(c.Q[i], game.costs.Q[i], atol=1e-9)
            np.testing.assert_allclose(c.l[i], game.costs.l[i], atol=1e-9)
            np.testing.assert_allclose(c.R[i], game.costs.R[i], atol=1e-9)


@pytest.mark.parametrize("regime", ["partial", "incomplete"])
def test_ml_gradient_matches_finite_differences(regime):
    ds = irl.make_dataset("paper_linear_game", regime, 20, seed=1)
    basis = cost_basis(ds)
    rng = np.random.default_rng(3)
    theta = basis.from_costs(ds.true_costs) * rng.uniform(
        0.7, 1.3, basis.size
    ) + 0.05 * rng.standard_normal(basis.size)
    theta = np.maximum(theta, [b[0] if b[0] is not None else -np.inf for b in basis.bounds()])
    f, g = max_likelihood.value_and_gradient(ds, basis, theta)
    nll = lambda th: max_likelihood.negative_log_likelihood(ds, basis, th[None])[0]  # noqa: E731
    assert abs(nll(theta) - f) < 1e-12 * max(1.0, abs(f))
    h = 1e-6
    fd = np.array([(nll(theta + h * e) - nll(theta - h * e)) / (2 * h) for e in np.eye(basis.size)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7)


def test_ml_likelihood_is_the_exact_gaussian_density():
    """Oracle: the dense joint Gaussian of all observations of one episode (no Kalman filter)."""
    ds = irl.make_dataset("paper_linear_game", "partial", 3, seed=2)
    basis = cost_basis(ds)
    theta = basis.from_costs(ds.true_costs)
    st = solve_nash(ds.true_game()).strategy
    dyn, C = ds.dynamics, ds.observation_matrix
    T, n = ds.T, ds.n_states
    # x = m + L xi with xi = (x0 noise, w_0..w_{T-1}); stack the states' mean and covariance
    F = dyn.A - dyn.B_all @ st.K_all
    beta = np.einsum("tnm,tm->tn", dyn.B_all, st.alpha_all)
    mean = [dyn.mu0]
    Lmaps = [np.hstack([np.linalg.cholesky(dyn.Sigma0), np.zeros((n, T * n))])]
    Wc = np.linalg.cholesky(dyn.W[0])
    for t in range(T):
        mean.append(F[t] @ mean[-1] - beta[t])
        Lm = F[t] @ Lmaps[-1]
        Lm[:, n + t * n : n + (t + 1) * n] += Wc
        Lmaps.append(Lm)
    Cb = np.kron(np.eye(T + 1), C)
    mu = Cb @ np.concatenate(mean)
    L = Cb @ np.vstack(Lmaps)
    sy = max_likelihood.noise_levels(ds)[0]
    S = L @ L.T + np.diag(np.tile(sy**2, T + 1))
    ll = 0.0
    for e in range(ds.n_episodes):
        d = ds.observations[e].ravel() - mu
        ll += -0.5 * (
            d @ np.linalg.solve(S, d) + np.linalg.slogdet(S)[1] + len(d) * np.log(2 * np.pi)
        )
    f = max_likelihood.negative_log_likelihood(ds, basis, theta[None])[0]
    np.testing.assert_allclose(f, -ll / (ds.n_episodes * (T + 1)), rtol=1e-10)


def test_ml_recovers_the_paper_game_from_noisy_observations():
    """Known answer: the paper's costs lie in the diagonal basis; 200 noisy episodes pin the policy down."""
    ds = irl.make_dataset("paper_linear_game", "noisy", 200, seed=0)
    s = irl.score(ds, irl.METHODS["max_likelihood"](ds))
    kkt = irl.score(ds, irl.METHODS["kkt_residual"](ds))
    assert s.policy_deviation < 0.05, s.policy_deviation
    assert s.policy_deviation < 0.5 * kkt.policy_deviation  # better than its initialisation


def test_ml_attains_at_least_the_true_likelihood_on_partial_data():
    """The maximiser is at least as likely as the truth (partial data: the offsets are weakly identified)."""
    ds = irl.make_dataset("paper_linear_game", "partial", 100, seed=0)
    theta, basis, res = max_likelihood.fit_theta(ds)
    truth = max_likelihood._normalise(basis, basis.from_costs(ds.true_costs))
    f = lambda th: max_likelihood.negative_log_likelihood(ds, basis, th[None])[0]  # noqa: E731
    assert f(theta) <= f(truth) + 1e-9
    assert f(theta) < f(max_likelihood._normalise(basis, kkt_residual.fit_theta(ds)[0]))
