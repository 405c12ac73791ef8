"""Property tests (hypothesis) over random games."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ilqg_envs as il
from ilqg_envs.scenarios import random_game

games = st.builds(
    lambda N, n, m, T, seed: random_game(
        N, n, [1 + (seed + i) % m for i in range(N)], T, seed=seed
    ),
    N=st.integers(1, 4),
    n=st.integers(1, 5),
    m=st.integers(1, 2),
    T=st.integers(1, 12),
    seed=st.integers(0, 10_000),
)
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def permuted(game, perm):
    d, c = game.dynamics, game.costs
    dyn = d.replace(B=[d.B[i] for i in perm])
    costs = il.QuadraticCosts(
        [c.Q[i] for i in perm], [c.l[i] for i in perm], [c.R[i] for i in perm]
    )
    return il.LQGame(dyn, costs)


@SETTINGS
@given(game=games, data=st.data())
def test_costs_invariant_to_player_order(game, data):
    perm = data.draw(st.permutations(range(game.n_players)))
    J = il.solve_nash(game).expected_costs
    Jp = il.solve_nash(permuted(game, perm)).expected_costs
    np.testing.assert_allclose(Jp, J[list(perm)], rtol=1e-8, atol=1e-8)


@SETTINGS
@given(game=games, seed=st.integers(0, 1000))
def test_nash_gap_nonnegative_for_any_strategy(game, seed):
    rng = np.random.default_rng(seed)
    sol = il.solve_nash(game).strategy
    K = [k + 0.2 * rng.standard_normal(k.shape) for k in sol.K]
    a = [x + 0.2 * rng.standard_normal(x.shape) for x in sol.alpha]
    s = il.AffineStrategy(K, a)
    gap = il.nash_gap(game, s)
    assert np.all(gap >= -1e-8 * (1 + np.abs(il.expected_costs(game, s))))


@settings(max_examples=15, deadline=None)
@given(game=games, suffix=st.sampled_from([".npz", ".json"]))
def test_save_load_round_trip(tmp_path_factory, game, suffix):
    p = tmp_path_factory.mktemp("rt") / f"g{suffix}"
    il.save_game(p, game)
    g2 = il.load_game(p)
    for a, b in zip(
        game.costs.Q + game.costs.l + game.dynamics.B, g2.costs.Q + g2.costs.l + g2.dynamics.B
    ):
        assert np.array_equal(a, b)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(N=st.integers(1, 3), n=st.integers(2, 4), T=st.integers(2, 8), seed=st.integers(0, 10_000))
def test_solve_identify_resolve_reproduces_the_policy(N, n, T, seed):
    game = random_game(N, n, 1, T, seed=seed)
    expert = il.solve_nash(game).strategy
    ident = il.identify(game.dynamics, expert)
    assert ident.success, ident.message
    again = il.solve_nash(ident.game()).strategy
    for a, b in zip(expert.K + expert.alpha, again.K + again.alpha):
        np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-6 * (1 + np.abs(a).max()))


@settings(max_examples=20, deadline=None)
@given(game=games, seed=st.integers(0, 1000))
def test_zero_perturbation_is_the_identity(game, seed):
    d = il.perturb_dynamics(game.dynamics, 0.0, seed=seed)
    c = il.perturb_costs(game.costs, 0.0, seed=seed).costs
    for a, b in zip(
        (game.dynamics.A, *game.dynamics.B, *game.costs.Q, *game.costs.l, *game.costs.R),
        (d.A, *d.B, *c.Q, *c.l, *c.R),
    ):
        assert np.array_equal(a, b)
