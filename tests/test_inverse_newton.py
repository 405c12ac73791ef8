"""The Newton stage solver of identify (ilqg_envs.core.inverse.newton_psd, newton_pass).

Oracles: finite differences of the stage residual (the Newton matrix), an independent cvxpy/SCS
formulation of the exact stage problem written from its definition, the conic path of identify
(stage_solver="conic", the previous default) on the same games, and re-solving the identified
game (the observed policy must come back within 1e-9).
"""

import numpy as np
import pytest

import ilqg_envs.core.inverse.newton_pass as newton_pass
from ilqg_envs.core.evaluate import closed_loop
from ilqg_envs.core.gne import solve_gne
from ilqg_envs.core.inverse import identify, reproduction_errors, stage_matrix
from ilqg_envs.core.inverse import newton_psd as newton
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.scenarios.linear_gaussian import random_game

TOL = 1e-9
#: Clarabel's interior point stops ~1e-8 from the optimum's objective; the optimum is degenerate
#: (Q singular, R at tau I), so its costs lie up to ~2e-4 (relative) from the exact minimiser.
CONIC_TOL = 5e-4


def _stage_data(game, strategy, t):
    """(B (N, n, m), Ft, X (N, m, n+1), C (N, m, n+1), Ms) of stage t with the expert's own later
    values: a feasible stage problem (the expert's costs solve it), and its stage matrices."""
    dyn, costs = game.dynamics, game.costs
    sol = solve_nash(game)
    F, beta = closed_loop(dyn, strategy)
    Ft = newton_pass.augmented_closed_loop(F, beta)
    n, k = dyn.n_states, t - 1
    Bs, Xs, Cs, Ms = [], [], [], []
    for i in range(dyn.n_players):
        if t == dyn.T:
            Delta, Omega = np.zeros((n, n)), np.zeros(n)
        else:
            K, a, R = strategy.K[i][t], strategy.alpha[i][t], costs.R[i][t]
            P, z = sol.P[i][t + 1], sol.zeta[i][t + 1]
            Delta = F[t].T @ P @ F[t] + K.T @ R @ K
            Omega = F[t].T @ (z - 2 * P @ beta[t]) + 2 * K.T @ R @ a
        B, K, a = dyn.B[i][k], strategy.K[i][k], strategy.alpha[i][k]
        D = np.concatenate([Delta, 0.5 * Omega[:, None]], axis=1)
        Bs.append(B)
        Xs.append(np.concatenate([K, a[:, None]], axis=1))
        Cs.append(B.T @ D @ Ft[k])
        Ms.append(stage_matrix(F[k], beta[k], K, a, B, Delta, Omega))
    return np.stack(Bs), Ft[k], np.stack(Xs), np.stack(Cs), Ms


@pytest.mark.parametrize("seed", range(4))
def test_newton_matrix_is_the_derivative_of_the_stage_residual(seed):
    """Away from the projections' kinks E dPi E* is the Jacobian of the residual E(Y)."""
    rng = np.random.default_rng(seed)
    p, n, m = 3, 4, 2
    B = rng.standard_normal((p, n, m))
    Ft = np.eye(n + 1)
    Ft[:n] = rng.standard_normal((n, n + 1))
    X, C = rng.standard_normal((p, m, n + 1)), rng.standard_normal((p, m, n + 1))
    d = newton._Data(B, Ft, X, C, 0.5)
    Y = rng.standard_normal((p, m, n + 1))
    H = newton._newton_matrix(d, newton._Point(d, Y))
    h, k = 1e-6, m * (n + 1)
    fd = np.empty_like(H)
    for j in range(k):
        dY = np.zeros((p, k))
        dY[:, j] = h
        dY = dY.reshape(Y.shape)
        Ep, Em = newton._Point(d, Y + dY).E, newton._Point(d, Y - dY).E
        fd[:, :, j] = ((Ep - Em) / (2 * h)).reshape(p, k)
    np.testing.assert_allclose(H, fd, atol=1e-6 * np.abs(H).max())
    assert np.abs(H - np.swapaxes(H, 1, 2)).max() <= 1e-14 * np.abs(H).max()


@pytest.mark.parametrize("seed,t", [(0, 6), (1, 6), (2, 3), (3, 1), (4, 6)])
def test_newton_stage_solution_is_the_minimiser_of_an_independent_formulation(seed, t):
    """min ||theta|| s.t. M [theta; 1] = 0, Q >= 0, R >= tau I written here in cvxpy and solved
    by SCS to high accuracy: Newton reaches the same optimal value, and its solution is
    feasible to round-off (exactly symmetric, in the cones, M theta = 0 to 1e-12 relative)."""
    import cvxpy as cp

    game = random_game(3, 4, [2, 2, 2], 6, seed=seed)  # one input size: one stack
    strategy = solve_nash(game).strategy
    B, Ft, X, C, Ms = _stage_data(game, strategy, t)
    sol = newton.solve_stage_newton(B, Ft, X, C, 1.0)
    assert sol.converged.all() and sol.relative.max() <= newton.NEWTON_TOL
    n = game.n_states
    for i, M in enumerate(Ms):
        Q, lb, R = sol.Q[i], sol.lbar[i], sol.R[i]
        m = R.shape[0]
        theta = np.concatenate([Q.ravel("F"), lb, R.ravel("F"), [1.0]])
        terms = np.abs(theta) @ np.linalg.norm(M, axis=0)
        assert np.linalg.norm(M @ theta) <= 1e-12 * terms
        assert np.array_equal(Q, Q.T) and np.array_equal(R, R.T)
        assert np.linalg.eigvalsh(Q).min() >= -1e-12 * np.abs(Q).max()
        assert np.linalg.eigvalsh(R).min() >= 1.0 - 1e-12
        Qv, lv = cp.Variable((n, n), symmetric=True), cp.Variable(n)
        Rv = cp.Variable((m, m), symmetric=True)
        th = cp.hstack([cp.vec(Qv, order="F"), lv, cp.vec(Rv, order="F")])
        Mn = M / np.linalg.norm(M)
        ref = cp.Problem(
            cp.Minimize(cp.norm(th)), [Mn[:, :-1] @ th + Mn[:, -1] == 0, Qv >> 0, Rv >> np.eye(m)]
        )
        ref.solve(solver="SCS", eps=1e-10, max_iters=500_000)
        assert ref.status == "optimal"
        value = np.linalg.norm(theta[:-1])
        assert value <= ref.value * (1 + 1e-6)  # the minimiser: nothing feasible is smaller
        assert value >= ref.value * (1 - 1e-5)


def _cost_gap(a, b) -> float:
    gaps = []
    for x, y in ((a.costs.Q, b.costs.Q), (a.lbar, b.lbar), (a.costs.R, b.costs.R)):
        x, y = (np.concatenate([np.ravel(v) for v in z]) for z in (x, y))
        gaps.append(np.abs(x - y).max() / np.abs(y).max())
    return float(max(gaps))


def _games():
    """(name, dynamics, observed strategy, constraints): random games of several shapes (the
    PSD set), a constrained one, and the two benchmark games."""
    from ilqg_envs.scenarios.authors import authors_game
    from ilqg_envs.scenarios.intersection import intersection_game

    for N, n, m, T, seed in [(3, 4, [1, 2, 1], 8, 0), (2, 5, [2, 3], 6, 1), (1, 3, [2], 9, 2)]:
        g = random_game(N, n, m, T, seed=seed)
        yield f"random {seed}", g.dynamics, solve_nash(g).strategy, None
    g = random_game(3, 4, [2, 1, 2], 6, seed=5, constrained=True, n_constraints=2)
    yield "random constrained", g.dynamics, solve_gne(g).strategy, g.constraints
    g = authors_game("intersection").game
    yield "authors' intersection", g.dynamics, solve_nash(g).strategy, None
    g = intersection_game(constrained=True)
    yield "constrained intersection", g.dynamics, solve_gne(g).strategy, g.constraints


@pytest.mark.parametrize("case", list(_games()), ids=lambda c: c[0])
def test_newton_identification_reproduces_and_agrees_with_the_conic_path(case):
    """On the test and benchmark games: the identified costs' equilibrium gives back the observed
    policy within 1e-9, and the costs are the conic path's to its solver tolerance."""
    _, dyn, strategy, constraints = case
    fast = identify(dyn, strategy, constraints, constraint_set="psd")
    conic = identify(dyn, strategy, constraints, constraint_set="psd", stage_solver="conic")
    assert fast.success and conic.success, (fast.message, conic.message)
    assert fast.stage_method == conic.stage_method == "backward"
    assert np.all(fast.qp_status == "optimal") and fast.qp_relative_residuals.max() <= 1e-12
    rep = reproduction_errors(fast)
    assert max(rep["policy"], rep["mean_states"], rep["inputs"]) <= TOL, rep
    assert _cost_gap(fast, conic) <= CONIC_TOL
    np.testing.assert_allclose(fast.lam, conic.lam, rtol=CONIC_TOL, atol=1e-9)


def test_the_conic_path_starts_one_thread_pool_per_pass(monkeypatch):
    import ilqg_envs.core.inverse.direct_psd as direct_psd

    started = []
    real = direct_psd.ThreadPoolExecutor

    def counting(*a, **k):
        started.append(1)
        return real(*a, **k)

    monkeypatch.setattr(direct_psd, "ThreadPoolExecutor", counting)
    g = random_game(3, 3, [1, 1, 1], 5, seed=4)
    ident = identify(
        g.dynamics, solve_nash(g).strategy, constraint_set="psd", stage_solver="conic", threads=2
    )
    assert ident.success and len(started) == 1  # 5 stages, one pool
