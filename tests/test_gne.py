"""Generalized Nash equilibria with shared constraints: solve_gne and the constrained Nash gap.

Independent checks: each player's constrained best response (a cvxpy QP in its mean inputs plus
single-player LQR for the covariance part) gains nothing at the GNE; the KKT conditions hold (the
strategy is the Nash equilibrium of the augmented game, checked by LQR best responses;
lambda >= 0, g <= 0, lambda'g = 0); C~ and d~ agree with finite differences of re-solved games.
"""

import numpy as np
import pytest

from ilqg_envs.core.best_response import (
    best_response_costs,
    constrained_best_response_costs,
    nash_gap,
)
from ilqg_envs.core.evaluate import expected_costs, propagate
from ilqg_envs.core.game import (
    AffineStrategy,
    LinearGaussianDynamics,
    LQGame,
    QuadraticCosts,
    SharedConstraints,
)
from ilqg_envs.core.gne import augmented_linear_terms, gne_linearization, solve_gne
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.errors import ConfigError, GameDimensionError, InfeasibleConstraintsError
from ilqg_envs.scenarios.linear_gaussian import paper_linear_game, random_game

RANDOM_CASES = [  # (N, n, m, T, O, seed)
    (1, 2, 1, 4, 2, 0),
    (2, 3, 1, 6, 3, 1),
    (2, 3, [1, 2], 5, 4, 2),
    (3, 4, [1, 2, 1], 8, 5, 3),
    (3, 3, 1, 10, 6, 4),
    (2, 5, 2, 7, 5, 5),
    (4, 4, 1, 6, 4, 6),
    (3, 5, [2, 1, 1], 9, 7, 7),
]


def random_constrained(case):
    N, n, m, T, O, seed = case
    return random_game(N, n, m, T, seed=seed, constrained=True, n_constraints=O)


def assert_kkt(game, sol, tol=1e-9):
    lam, g = sol.lam, sol.constraint_values
    scale = 1.0 + np.abs(game.constraints.d).max()
    assert np.all(lam >= 0)
    assert g.max() <= tol * scale
    assert np.max(np.abs(lam * g)) <= tol * scale * (1 + lam.max())
    # the strategy is the feedback Nash of the game with lbar = l + C'lambda (LQR best responses)
    aug = game.replace(
        costs=game.costs.replace(l=augmented_linear_terms(game.costs, game.constraints, lam)),
        constraints=None,
    )
    gap = expected_costs(aug, sol.strategy) - best_response_costs(aug, sol.strategy)
    assert np.all(np.abs(gap) <= 1e-9 * (1 + np.abs(expected_costs(aug, sol.strategy))))


def test_paper_example_gne_kkt_and_no_profitable_deviation():
    game = paper_linear_game(seed=0)
    sol = solve_gne(game)
    assert sol.lcp.status == "solved" and sol.lam.shape == (40,)
    assert sol.feasibility_residual <= 1e-12 and sol.complementarity_residual <= 1e-12
    assert_kkt(game, sol)
    J = expected_costs(game, sol.strategy)
    np.testing.assert_allclose(sol.expected_costs, J, rtol=1e-12)
    gap = nash_gap(game, sol.strategy)
    assert np.all(np.abs(gap) <= 1e-8 * (1 + np.abs(J)))
    # the unconstrained equilibrium violates the ordering constraints
    free = solve_nash(game.replace(constraints=None)).strategy
    assert game.constraints.values(propagate(game, free).mean_states).max() > 0.1


@pytest.mark.parametrize("case", RANDOM_CASES)
def test_random_gne_kkt_active_set_and_constrained_best_responses(case):
    game = random_constrained(case)
    sol = solve_gne(game)
    assert_kkt(game, sol)
    lam, g = sol.lam, sol.constraint_values
    scale = 1.0 + np.abs(game.constraints.d).max()
    # strict complementarity (no ties in these generic games): active rows are those with lambda > 0
    assert np.array_equal(sol.active, lam > 1e-10 * (1 + lam.max()))
    assert np.all(np.abs(g[lam > 0]) <= 1e-9 * scale)
    assert np.all(lam[g < -1e-9 * scale] == 0)
    assert sol.active.any()  # random_game makes at least one row violated without the dual
    J = expected_costs(game, sol.strategy)
    gap = J - constrained_best_response_costs(game, sol.strategy)
    assert np.all(np.abs(gap) <= 1e-8 * (1 + np.abs(J))), gap


def test_constrained_gap_detects_a_non_equilibrium():
    game = random_constrained(RANDOM_CASES[3])
    sol = solve_gne(game)
    K = [np.array(k) for k in sol.strategy.K]
    K[0][2] += 0.2  # player 0 changes one gain: a covariance (and mean) cost it can undo
    alpha = [np.array(a) for a in sol.strategy.alpha]
    alpha[1][-1] += 0.3  # player 1 moves its last offset, which only moves E[x_T]
    perturbed = AffineStrategy(K, alpha)
    gap = nash_gap(game, perturbed)
    assert gap[0] > 1e-4 and gap[1] > 1e-4


def test_constrained_best_response_matches_lqr_without_constraints():
    game = random_game(3, 4, [1, 2, 1], 7, seed=11)
    rng = np.random.default_rng(0)
    strat = solve_nash(game).strategy
    strat = AffineStrategy(
        [k + 0.1 * rng.standard_normal(k.shape) for k in strat.K],
        [a + 0.1 * rng.standard_normal(a.shape) for a in strat.alpha],
    )
    np.testing.assert_allclose(
        constrained_best_response_costs(game, strat), best_response_costs(game, strat), rtol=1e-9
    )


@pytest.mark.parametrize("case", [RANDOM_CASES[1], RANDOM_CASES[3], RANDOM_CASES[6]])
def test_linearization_matches_finite_differences(case):
    game = random_constrained(case)
    lin = gne_linearization(game)
    O = game.constraints.n_constraints

    def g_of(lam):
        aug = game.replace(
            costs=game.costs.replace(l=augmented_linear_terms(game.costs, game.constraints, lam)),
            constraints=None,
        )
        return game.constraints.values(propagate(game, solve_nash(aug).strategy).mean_states)

    g0 = g_of(np.zeros(O))
    np.testing.assert_allclose(lin.d_tilde, g0, atol=1e-12)
    # g is affine in lambda, so unit differences are exact up to round-off
    C_fd = np.stack([g_of(np.eye(O)[o]) - g0 for o in range(O)], axis=1)
    np.testing.assert_allclose(lin.C_tilde, C_fd, atol=1e-11 * (1 + np.abs(C_fd).max()))


def test_paper_example_c_tilde_is_not_symmetric_in_coupled_games():
    lin = gne_linearization(random_constrained(RANDOM_CASES[3]))
    assert np.abs(lin.C_tilde - lin.C_tilde.T).max() > 1e-3  # Remark 1: a QP would not do


def test_milp_agrees_with_lemke():
    game = random_constrained(RANDOM_CASES[2])
    a, b = solve_gne(game, method="lemke"), solve_gne(game, method="milp")
    assert a.lcp.method == "lemke" and b.lcp.method == "milp"
    np.testing.assert_allclose(a.lam, b.lam, atol=1e-8)


def test_milp_node_limit_gives_a_solver_error_naming_the_status():
    """solve_gne's MILP is bounded by nodes: too few make it fail the same way on any machine."""
    from ilqg_envs.errors import SolverError
    from ilqg_envs.scenarios.linear_gaussian import paper_linear_game

    with pytest.raises(SolverError, match="LCP milp status 'node_limit' after 20 nodes"):
        solve_gne(paper_linear_game(seed=0), method="milp", milp_node_limit=20)


def test_unconstrained_game_gives_nash_with_empty_dual():
    game = random_game(2, 3, 1, 5, seed=3)
    sol = solve_gne(game)
    assert sol.lam.shape == (0,) and sol.constraint_values.shape == (0,)
    np.testing.assert_array_equal(sol.strategy.K_all, solve_nash(game).strategy.K_all)
    assert sol.lcp is None and sol.complementarity_residual == 0.0


def test_contradictory_constraints_raise_naming_the_rows():
    game = random_game(2, 3, 1, 5, seed=4)
    C = np.zeros((3, 5, 3))
    C[0, 2, 0], C[1, 2, 0], C[2, 4, 1] = (
        -1.0,
        1.0,
        1.0,
    )  # x1 >= 1 and x1 <= 0 at t = 3; a harmless row
    d = np.array([1.0, 0.0, -100.0])
    with pytest.raises(
        InfeasibleConstraintsError, match=r"rows \[0, 1\] cannot hold together"
    ) as info:
        solve_gne(game.replace(constraints=SharedConstraints(C, d)))
    assert info.value.rows == [0, 1]


def test_constant_violated_row_is_named():
    game = random_game(2, 3, 1, 4, seed=5)
    C = np.zeros((2, 4, 3))
    C[0, 1, 2] = 1.0
    with pytest.raises(InfeasibleConstraintsError, match=r"rows \[1\]") as info:
        solve_gne(game.replace(constraints=SharedConstraints(C, np.array([-50.0, 0.5]))))
    assert info.value.rows == [1]


def _unreachable_constraint_game():
    """Player 0 moves x1 only, player 1 moves x2 only; a constraint on x2 that player 1's policy
    violates (player 0 cannot repair it)."""
    dyn = LinearGaussianDynamics(
        np.eye(2),
        [np.array([[1.0], [0.0]]), np.array([[0.0], [1.0]])],
        mu0=np.array([0.0, 1.0]),
        horizon=3,
    )
    costs = QuadraticCosts([np.eye(2), np.eye(2)], None, [np.eye(1), np.eye(1)], horizon=3)
    C = np.zeros((1, 3, 2))
    C[0, 2, 1] = 1.0  # E[x2_3] <= -5
    game = LQGame(dyn, costs, SharedConstraints(C, np.array([5.0])))
    return game, solve_nash(game.replace(constraints=None)).strategy


def test_best_response_infeasible_for_a_player_that_cannot_reach_the_constrained_state():
    game, strat = _unreachable_constraint_game()
    with pytest.raises(
        InfeasibleConstraintsError, match=r"player 0 cannot meet the shared constraints.*rows \[0\]"
    ):
        constrained_best_response_costs(game, strat)


def test_infeasible_without_a_certificate_says_so_instead_of_listing_no_rows(monkeypatch):
    import ilqg_envs.core.best_response as br

    game, strat = _unreachable_constraint_game()
    monkeypatch.setattr(br, "infeasible_rows", lambda *a, **k: [])  # no Farkas certificate
    with pytest.raises(InfeasibleConstraintsError) as info:
        constrained_best_response_costs(game, strat)
    text = str(info.value)
    assert "rows []" not in text and info.value.rows == []
    assert "Lemke's method ended on a ray" in text and "no rows can be named" in text


def test_input_validation():
    with pytest.raises(GameDimensionError, match="game: expected an LQGame, found str"):
        solve_gne("game")
    with pytest.raises(ConfigError, match="method: expected 'auto', 'lemke' or 'milp', found 'qp'"):
        solve_gne(paper_linear_game(0), method="qp")
    with pytest.raises(ConfigError, match="game: has no shared constraints"):
        gne_linearization(random_game(2, 2, 1, 3))
    with pytest.raises(GameDimensionError, match="strategy: expected an AffineStrategy, found int"):
        constrained_best_response_costs(paper_linear_game(0), 3)


def test_best_response_on_a_profile_fitted_to_data_is_finite_and_near_zero():
    """Regression: an affine fit of 50 noise-free demonstrations meets the constraints only to ~1e-9;
    an interior-point solve once returned a Nash gap of -3.8e11 here."""
    from ilqg_envs.core.best_response import nash_gap
    from ilqg_envs.core.estimate import estimate_strategy, sample_demonstrations
    from ilqg_envs.core.evaluate import expected_costs

    game = paper_linear_game(0)
    gne = solve_gne(game)
    X, U = sample_demonstrations(game, gne.strategy, 50, seed=0)
    fitted = estimate_strategy(X, U)
    J = expected_costs(game, fitted)
    gap = nash_gap(game, fitted)
    assert (
        np.all(np.isfinite(gap))
        and np.all(gap >= -1e-8 * (1 + J))
        and np.all(gap <= 1e-5 * (1 + J))
    ), gap


@pytest.mark.parametrize("seed", range(6))
def test_exact_best_response_agrees_with_an_interior_point_solve(seed, monkeypatch):
    """The dual-LCP route and cvxpy/Clarabel (independent methods) give the same constrained best
    response on perturbed (non-equilibrium) profiles of random constrained games."""
    from ilqg_envs.core import best_response as G

    game = random_game(3, 3, [1, 2, 1], 6, seed=seed, constrained=True)
    rng = np.random.default_rng(seed)
    s = solve_gne(game).strategy
    s = AffineStrategy(s.K, [a + 0.05 * rng.standard_normal(a.shape) for a in s.alpha])
    exact = G.constrained_best_response_costs(game, s)
    monkeypatch.setattr(
        G, "_convex_qp_value", lambda *a, **k: None
    )  # force the interior-point route
    ipm = G.constrained_best_response_costs(game, s)
    np.testing.assert_allclose(exact, ipm, rtol=1e-7, atol=1e-9)


def test_linearization_of_the_constrained_intersection_matches_re_solved_games():
    """The vectorised column recursion and the time-sparse constraint sum on the game they were sped up
    for (rows that weigh one time step each, several players with 2 inputs): C~ columns and d~ against
    re-solved augmented games (g is affine in lambda, so unit steps are exact to round-off), and the
    GNE's lambda meets the KKT conditions."""
    from ilqg_envs.scenarios.intersection import intersection_game

    game = intersection_game(constrained=True)
    lin = gne_linearization(game)
    cons = game.constraints

    def g_of(lam):
        aug = game.replace(
            costs=game.costs.replace(l=augmented_linear_terms(game.costs, cons, lam)),
            constraints=None,
        )
        return cons.values(propagate(game, solve_nash(aug).strategy).mean_states)

    g0 = g_of(np.zeros(cons.n_constraints))
    np.testing.assert_allclose(lin.d_tilde, g0, atol=1e-10 * (1 + np.abs(g0).max()))
    rows = np.random.default_rng(0).choice(cons.n_constraints, 8, replace=False)
    C_fd = np.stack([g_of(np.eye(cons.n_constraints)[o]) - g0 for o in rows], axis=1)
    np.testing.assert_allclose(lin.C_tilde[:, rows], C_fd, atol=1e-9 * (1 + np.abs(C_fd).max()))
    sol = solve_gne(game)
    assert sol.lcp.method == "lemke" and sol.lcp.status == "solved"
    assert_kkt(game, sol, tol=1e-8)
