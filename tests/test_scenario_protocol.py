"""The scenario protocol: every built-in scenario offers the same names, and its maps are consistent
with its world (finite-difference Jacobians of the world are the game's dynamics)."""

import numpy as np
import pytest

from ilqg_envs.core.game import AffineStrategy, QuadraticCosts
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.envs.intersection_env import IntersectionNonlinearEnv, make_intersection_linear_env
from ilqg_envs.envs.lq_env import make_paper_linear_env
from ilqg_envs.envs.unicycle_env import UnicycleRobotsEnv
from ilqg_envs.errors import ConfigError, InvalidGameError
from ilqg_envs.scenarios import (
    SCENARIOS,
    LinearScenario,
    Scenario,
    check_bounded_below,
    is_scenario,
    make_scenario,
)
from ilqg_envs.wrappers.policies import game_view

NAMES = sorted(SCENARIOS)


@pytest.fixture(scope="module", params=NAMES)
def scenario(request):
    return make_scenario(request.param)


def test_every_builtin_scenario_offers_the_protocol(scenario):
    assert isinstance(scenario, Scenario) and is_scenario(scenario)
    g = scenario.game
    T, n, M = g.T, g.n_states, sum(g.input_dims)
    assert scenario.reference_states.shape == (T + 1, n)
    assert scenario.reference_inputs.shape == (T, M)
    assert isinstance(scenario.is_linear, bool)


def test_coordinate_maps_are_inverse(scenario):
    g = scenario.game
    rng = np.random.default_rng(0)
    for t in (0, g.T // 2, g.T - 1):
        dx = 0.1 * rng.standard_normal((5, g.n_states))
        du = 0.1 * rng.standard_normal((5, sum(g.input_dims)))
        np.testing.assert_allclose(
            scenario.to_deviation(t, scenario.to_absolute(t, dx)), dx, atol=1e-12
        )
        np.testing.assert_allclose(
            scenario.to_input_deviation(t, scenario.to_absolute_inputs(t, du)), du, atol=1e-12
        )


def test_absolute_inputs_apply_the_strategy_in_deviation_coordinates(scenario):
    g = scenario.game
    rng = np.random.default_rng(1)
    K = [rng.standard_normal((g.T, m, g.n_states)) for m in g.input_dims]
    a = [rng.standard_normal((g.T, m)) for m in g.input_dims]
    st = AffineStrategy(K, a)
    t = g.T // 2
    dx = 0.1 * rng.standard_normal(g.n_states)
    x = scenario.to_absolute(t, dx)
    du = -st.K_all[t] @ dx - st.alpha_all[t]
    np.testing.assert_allclose(
        scenario.absolute_inputs(st, t, x), scenario.to_absolute_inputs(t, du), atol=1e-12
    )


def _jacobians(f, x, u, h=1e-6):
    n, M = x.size, u.size
    Jx = np.stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(n)], axis=1)
    Ju = np.stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(M)], axis=1)
    return Jx, Ju


def test_world_linearised_along_the_reference_is_the_games_dynamics(scenario):
    """The oracle: central finite differences of ``nonlinear_step`` at (x_bar_t, u_bar_t)."""
    g = scenario.game
    if getattr(scenario, "surface", "lab_floor") != "lab_floor":
        pytest.skip("the robots on another surface keep the lab-floor A by design")
    for t in (0, g.T // 3, g.T - 1):
        xb, ub = scenario.linearisation_point(t)
        Jx, Ju = _jacobians(lambda x, u: scenario.nonlinear_step(t, x, u), xb, ub)
        np.testing.assert_allclose(Jx, g.dynamics.A[t], atol=1e-6)
        np.testing.assert_allclose(Ju, g.dynamics.B_all[t], atol=1e-6)
        if (
            not scenario.is_linear
        ):  # the linearisation point is a trajectory of the world (noise-free)
            np.testing.assert_allclose(
                scenario.nonlinear_step(t, xb, ub),
                scenario.linearisation_point(t + 1)[0],
                atol=1e-9,
            )


def test_the_game_is_the_worlds_first_order_model_in_its_own_coordinates(scenario):
    """x_{t+1} ~ to_absolute(t+1, A_t dx_t + B_t du_t) for x_t, u_t near the linearisation point
    (exact for linear worlds; second order in the distance otherwise)."""
    g = scenario.game
    rng = np.random.default_rng(4)
    for h in (1e-2, 5e-3):
        errs = []
        for t in (0, g.T // 2, g.T - 1):
            xb, ub = scenario.linearisation_point(t)
            x = xb + h * rng.standard_normal(xb.shape)
            u = ub + h * rng.standard_normal(ub.shape)
            dx, du = scenario.to_deviation(t, x), scenario.to_input_deviation(t, u)
            pred = scenario.to_absolute(t + 1, g.dynamics.A[t] @ dx + g.dynamics.B_all[t] @ du)
            errs.append(np.abs(scenario.nonlinear_step(t, x, u) - pred).max())
        assert max(errs) <= (1e-10 if scenario.is_linear else 50 * h * h), (h, errs)


def test_nonlinear_step_noise_has_the_games_covariance(scenario):
    g = scenario.game
    t = 1
    x = np.broadcast_to(scenario.reference_states[t], (40000, g.n_states))
    u = np.broadcast_to(scenario.reference_inputs[t], (40000, sum(g.input_dims)))
    w = scenario.nonlinear_step(t, x, u, rng=np.random.default_rng(3)) - scenario.nonlinear_step(
        t, x, u
    )
    W = g.dynamics.W[t]
    np.testing.assert_allclose(np.cov(w.T), W, atol=5 * np.sqrt(2.0 / 40000) * np.max(np.diag(W)))


def test_every_builtin_scenario_has_costs_bounded_below(scenario):
    """Q^i_t PSD and l^i_t in range(Q^i_t) for every player and t, checked independently of
    check_bounded_below: the least-squares solution of Q y = l reproduces l."""
    rep = check_bounded_below(scenario.game)
    assert rep.bounded
    g = scenario.game
    for i in range(g.n_players):
        Q, l = g.costs.Q[i], g.costs.l[i]
        assert np.linalg.eigvalsh(Q).min() >= -1e-9 * max(1.0, np.abs(Q).max())
        for t in range(g.T):
            y = np.linalg.lstsq(Q[t], l[t], rcond=None)[0]
            assert np.linalg.norm(Q[t] @ y - l[t]) <= 1e-8 * max(1.0, np.linalg.norm(l[t]))


def test_check_bounded_below_detects_a_null_direction():
    g = make_paper_linear_env(constrained=False).game
    Q = [q.copy() for q in g.costs.Q]
    l = [v.copy() for v in g.costs.l]
    Q[1][4] = np.diag([1.0, 0.0, 1.0])  # e_2 is a null direction of player 1's Q at index 4 ...
    l[1][4] = np.array([0.0, 1.0, 0.0])  # ... and l has a component along it
    bad = g.replace(costs=QuadraticCosts(Q, l, list(g.costs.R)))
    assert not check_bounded_below(bad, raise_error=False).bounded
    with pytest.raises(InvalidGameError, match=r"player 1, array index t = 4 .* null space of Q"):
        check_bounded_below(bad)
    l[1][4] = np.array([2.0, 0.0, -1.0])  # in the range: bounded, min of x'Qx + l'x = -(4 + 1) / 4
    ok = check_bounded_below(g.replace(costs=QuadraticCosts(Q, l, list(g.costs.R))))
    assert ok.bounded and np.isclose(ok.lower_bound[1, 4], -1.25)


def test_linear_scenario_is_identity_coordinates():
    sc = LinearScenario(make_paper_linear_env().game)
    assert sc.is_linear and not sc.reference_states.any() and not sc.reference_inputs.any()
    with pytest.raises(ConfigError, match="name: expected one of"):
        make_scenario("nope")


def test_envs_declare_what_they_are_and_game_view_reads_it():
    lin = make_paper_linear_env()
    assert lin.is_linear_game and lin.scenario is None
    il = make_intersection_linear_env()
    assert il.is_linear_game and is_scenario(il.scenario)
    nl = IntersectionNonlinearEnv()
    rb = UnicycleRobotsEnv()
    for env in (nl, rb):
        assert env.is_linear_game is False and is_scenario(env.scenario)
        env.reset(seed=0)
        view = game_view(env)
        x = env.state().astype(float)
        np.testing.assert_allclose(view.state_to_game(0, x), env.scenario.to_deviation(0, x))
        st = solve_nash(env.game).strategy
        np.testing.assert_allclose(
            view.strategy_inputs(st, 0, view.state_to_game(0, x)),
            env.scenario.absolute_inputs(st, 0, x),
            atol=1e-12,
        )
