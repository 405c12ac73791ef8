"""Unicycle robots: model, linearisation vs finite differences, surface epsilons (Table I), the nonlinear env."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from ilqg_envs.core.evaluate import expected_costs
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.envs import UnicycleRobotsEnv
from ilqg_envs.envs.registry import make
from ilqg_envs.errors import ConfigError, GameDimensionError, InvalidActionError
from ilqg_envs.scenarios import paper_linear_game
from ilqg_envs.scenarios.unicycle import (
    AXLE_LENGTH,
    COUPLING_WEIGHT,
    DT,
    GOAL_WEIGHT,
    HEADING_WEIGHT,
    INPUT_WEIGHT,
    LAB_FLOOR_GAIN,
    SURFACE_GAINS,
    SURFACE_SLIP_PROFILE,
    SURFACES,
    TABLE_I_EPSILON,
    TERMINAL_GOAL_WEIGHT,
    WHEEL_RADIUS,
    calibrate_surface_gains,
    dynamics_epsilon,
    epsilon_from_gains,
    linearize,
    surface_gains,
    unicycle_game,
    unicycle_scenario,
    unicycle_step,
)

ENV_ID = "ilqg/UnicycleRobots-v0"


def fd_jacobians(f, x, u, h=1e-6):
    n, m = x.size, u.size
    Jx, Ju = np.empty((n, n)), np.empty((n, m))
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        Jx[:, k] = (f(x + e, u) - f(x - e, u)) / (2 * h)
    for k in range(m):
        e = np.zeros(m)
        e[k] = h
        Ju[:, k] = (f(x, u + e) - f(x, u - e)) / (2 * h)
    return Jx, Ju


# --- model -------------------------------------------------------------------------------------------


def test_wheel_kinematics_match_the_paper_formulas():
    # one robot, written out by hand: v = R/2 (kr ur + kl ul), omega = R/L (kr ur - kl ul)
    gains = np.array([[30.0, 40.0]])
    x, u = np.array([0.3, -0.2, 0.7]), np.array([0.5, -0.25])
    v = WHEEL_RADIUS / 2 * (40.0 * -0.25 + 30.0 * 0.5)
    om = WHEEL_RADIUS / AXLE_LENGTH * (40.0 * -0.25 - 30.0 * 0.5)
    expect = x + DT * np.array([v * np.cos(0.7), v * np.sin(0.7), om])
    np.testing.assert_allclose(unicycle_step(x, u, gains), expect, rtol=1e-14)


def test_rk4_matches_the_exact_arc_of_constant_wheel_speeds():
    gains = np.array([[37.5, 37.5]])
    x, u = np.array([0.1, 0.2, 0.4]), np.array([0.3, 0.6])
    v = WHEEL_RADIUS / 2 * 37.5 * 0.9
    om = WHEEL_RADIUS / AXLE_LENGTH * 37.5 * 0.3
    phi1 = 0.4 + om * DT
    exact = np.array(
        [
            0.1 + v / om * (np.sin(phi1) - np.sin(0.4)),
            0.2 - v / om * (np.cos(phi1) - np.cos(0.4)),
            phi1,
        ]
    )
    np.testing.assert_allclose(
        unicycle_step(x, u, gains, integrator="rk4", substeps=8), exact, atol=1e-9
    )
    assert np.abs(unicycle_step(x, u, gains) - exact).max() > 1e-3  # Euler is only first order


def test_linearisation_matches_finite_differences_of_the_euler_model():
    rng = np.random.default_rng(0)
    T, N = 6, 3
    gains = rng.uniform(10.0, 40.0, (N, 2))
    xbar = rng.uniform(-1, 1, (T + 1, 3 * N))
    xbar[:, 2::3] = rng.uniform(-np.pi, np.pi, (T + 1, N))
    ubar = rng.uniform(-0.8, 0.8, (T, 2 * N))
    A, B = linearize(xbar, ubar, gains, gains)
    Ball = np.concatenate(B, axis=-1)
    for t in range(T):
        Jx, Ju = fd_jacobians(lambda x, u: unicycle_step(x, u, gains), xbar[t], ubar[t])
        np.testing.assert_allclose(A[t], Jx, atol=1e-8)
        np.testing.assert_allclose(Ball[t], Ju, atol=1e-8)


def test_games_linearise_the_lab_model_along_its_own_nominal_and_surfaces_change_only_b():
    lab = unicycle_scenario("lab_floor")
    xbar, ubar = lab.reference_states, lab.reference_inputs
    for t in range(lab.T):  # the nominal is a trajectory of the lab-floor model
        np.testing.assert_allclose(lab.nonlinear_step(t, xbar[t], ubar[t]), xbar[t + 1], atol=1e-13)
    np.testing.assert_allclose(xbar[-1].reshape(3, 3)[:, :2], lab.goals, atol=1e-13)
    for s in SURFACES:
        sc = unicycle_scenario(s)
        np.testing.assert_array_equal(sc.game.dynamics.A, lab.game.dynamics.A)
        for t in (0, 7, lab.T - 1):
            Jx, _ = fd_jacobians(lambda x, u: lab.nonlinear_step(t, x, u), xbar[t], ubar[t])
            _, Ju = fd_jacobians(lambda x, u: sc.nonlinear_step(t, x, u), xbar[t], ubar[t])
            np.testing.assert_allclose(sc.game.dynamics.A[t], Jx, atol=1e-8)
            np.testing.assert_allclose(sc.game.dynamics.B_all[t], Ju, atol=1e-8)
        for a, b in ((sc.game.costs.Q, lab.game.costs.Q), (sc.game.costs.l, lab.game.costs.l)):
            for qa, qb in zip(a, b):
                np.testing.assert_array_equal(qa, qb)


# --- surfaces ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("surface", SURFACES)
def test_surface_epsilon_reproduces_table_i(surface):
    eps = dynamics_epsilon(unicycle_game(surface), unicycle_game("lab_floor"))
    assert abs(eps - TABLE_I_EPSILON[surface]) < 1e-4, eps


def test_epsilon_closed_form_is_heading_free_and_scales_as_documented():
    # other starts and goals (other headings) give the same epsilon for the same gains
    rng = np.random.default_rng(1)
    starts = np.column_stack([rng.uniform(-1, 1, (3, 2)), np.zeros(3)])
    goals = rng.uniform(-1, 1, (3, 2))
    kw = dict(starts=starts, goals=goals, horizon=7)
    for s in SURFACES[1:]:
        eps = dynamics_epsilon(unicycle_game(s, **kw), unicycle_game("lab_floor", **kw))
        np.testing.assert_allclose(
            eps, epsilon_from_gains(SURFACE_GAINS[s], (LAB_FLOOR_GAIN,) * 2), rtol=1e-10
        )
    # even slip delta: epsilon = dt R_w sqrt(2) / L_a * delta
    np.testing.assert_allclose(
        epsilon_from_gains((30.0, 30.0), (37.5, 37.5)),
        DT * WHEEL_RADIUS * np.sqrt(2) / AXLE_LENGTH * 7.5,
        rtol=1e-12,
    )


def test_presets_are_the_calibrated_gains():
    for s in SURFACES:
        k = calibrate_surface_gains(TABLE_I_EPSILON[s], SURFACE_SLIP_PROFILE[s])
        np.testing.assert_allclose(k, SURFACE_GAINS[s], atol=5e-5)
    assert (
        SURFACE_GAINS["wet_floor"][0] < 0.01 * LAB_FLOOR_GAIN
    )  # the robots barely move on the wet floor


def test_calibration_errors():
    with pytest.raises(ConfigError, match=r"epsilon: 5.0 needs a wheel gain below zero"):
        calibrate_surface_gains(5.0)
    with pytest.raises(ConfigError, match=r"profile: expected two non-negative numbers"):
        calibrate_surface_gains(0.1, (0.0, 0.0))


def test_surface_and_scenario_errors():
    with pytest.raises(
        ConfigError,
        match=r"surface: expected one of \['lab_floor', 'paper', 'fabric', 'wet_floor'\]",
    ):
        unicycle_scenario("ice")
    with pytest.raises(
        ConfigError, match=r"surface: expected gains of shape \(3, 2\) or \(2,\), found \(3,\)"
    ):
        surface_gains([1.0, 2.0, 3.0])
    with pytest.raises(GameDimensionError, match=r"goals: expected shape \(3, 2\), found \(2, 2\)"):
        unicycle_scenario(goals=np.zeros((2, 2)))
    with pytest.raises(ConfigError, match=r"input_weight: expected a finite number > 0, found 0"):
        unicycle_scenario(input_weight=0)
    with pytest.raises(
        GameDimensionError, match=r"dynamics_b: expected n = 9 states \(as dynamics_a\), found 3"
    ):
        dynamics_epsilon(unicycle_game(), paper_linear_game())


def test_custom_gains_and_on_surface():
    sc = unicycle_scenario([30.0, 31.0])
    assert sc.surface == "custom" and sc.gains.shape == (3, 2)
    fab = sc.on_surface("fabric")
    np.testing.assert_array_equal(fab.gains, surface_gains("fabric"))
    np.testing.assert_array_equal(fab.reference_states, sc.reference_states)


# --- the env -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs", [{}, dict(surface="wet_floor", integrator="rk4", coordinates="deviation")]
)
def test_parallel_api_and_seed_tests_pass_without_warnings(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(make(ENV_ID, **kwargs), num_cycles=100)
        parallel_seed_test(lambda: make(ENV_ID, **kwargs), num_cycles=100)


def nash_episode(env, strategy, seed):
    env.reset(seed=seed)
    total = np.zeros(3)
    while env.agents:
        u = env.scenario.absolute_inputs(strategy, env.t, env.trajectory()[0][-1])
        _, rew, _, _, info = env.step(
            {a: u[2 * i : 2 * i + 2] for i, a in enumerate(env.possible_agents)}
        )
        total += [rew[a] for a in env.possible_agents]
    return total, info


def test_returns_are_minus_the_lq_costs_in_deviation_coordinates():
    env = UnicycleRobotsEnv("fabric", integrator="rk4", dtype=np.float64)
    sc, game = env.scenario, env.scenario.game
    strategy = solve_nash(game).strategy
    total, _ = nash_episode(env, strategy, seed=4)
    X, U = env.trajectory()
    cost = np.zeros(3)
    for i in range(3):
        Q, l, R = game.costs.Q[i], game.costs.l[i], game.costs.R[i]
        for k in range(sc.T):
            dx = X[k + 1] - sc.reference_states[k + 1]
            dx[2::3] = np.angle(np.exp(1j * dx[2::3]))
            du = U[k, 2 * i : 2 * i + 2] - sc.reference_inputs[k, 2 * i : 2 * i + 2]
            cost[i] += dx @ Q[k] @ dx + l[k] @ dx + du @ R[k] @ du
    np.testing.assert_allclose(total, -cost, rtol=1e-10)
    # the documented cost on absolute quantities, written out, = the game's cost + the dropped constants
    absolute = np.zeros(3)
    for k in range(sc.T):
        x1 = X[k + 1].reshape(3, 3)
        dp = (X[k + 1] - sc.reference_states[k + 1]).reshape(3, 3)[:, :2]
        dphi = np.angle(np.exp(1j * (x1[:, 2] - sc.reference_states[k + 1].reshape(3, 3)[:, 2])))
        du = (U[k] - sc.reference_inputs[k]).reshape(3, 2)
        w_goal = TERMINAL_GOAL_WEIGHT if k == sc.T - 1 else GOAL_WEIGHT
        for i in range(3):
            absolute[i] += (
                w_goal * np.sum((x1[i, :2] - sc.goals[i]) ** 2)
                + HEADING_WEIGHT * dphi[i] ** 2
                + COUPLING_WEIGHT * sum(np.sum((dp[i] - dp[j]) ** 2) for j in range(3) if j != i)
                + INPUT_WEIGHT * np.sum(du[i] ** 2)
            )
    np.testing.assert_allclose(cost + sc.stage_cost_offsets.sum(0), absolute, rtol=1e-10)


def test_noise_free_lab_floor_nash_run_has_the_linear_games_cost_and_reaches_the_goals():
    # without noise the symmetric robots stay on their straight edges, where the Euler model is
    # exactly linear in the deviation: the nonlinear return equals the LQ game's value
    env = UnicycleRobotsEnv("lab_floor", initial_std=0.0, process_std=0.0, dtype=np.float64)
    strategy = solve_nash(env.scenario.game).strategy
    total, info = nash_episode(env, strategy, seed=0)
    np.testing.assert_allclose(total, -expected_costs(env.scenario.game, strategy), rtol=1e-9)
    assert all(info[a]["distance_to_goal"] < 0.05 for a in env.possible_agents)
    assert not any(info[a]["clipped"] for a in env.possible_agents)


def test_on_the_wet_floor_the_robots_barely_move():
    env = UnicycleRobotsEnv("wet_floor", dtype=np.float64)
    strategy = solve_nash(env.scenario.game).strategy
    _, info = nash_episode(env, strategy, seed=0)
    edge = np.linalg.norm(env.scenario.goals[0] - env.scenario.starts[0, :2])
    assert all(info[a]["distance_to_goal"] > 0.9 * edge for a in env.possible_agents)


def test_initial_state_is_around_the_nominal_start_and_seeded():
    env = UnicycleRobotsEnv()
    a = env.reset(seed=3)[0]["agent_0"]
    b = env.reset(seed=3)[0]["agent_0"]
    c = env.reset(seed=4)[0]["agent_0"]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert np.abs(a[:9] - env.scenario.reference_states[0]).max() < 0.3 and a[9] == 0
    dev = UnicycleRobotsEnv(coordinates="deviation").reset(seed=3)[0]["agent_0"]
    np.testing.assert_allclose(dev[:9], a[:9] - env.scenario.reference_states[0], atol=1e-6)


def test_wheel_commands_are_clipped_and_bad_actions_raise():
    env = UnicycleRobotsEnv(dtype=np.float64)
    env.reset(seed=0)
    ok = {a: np.zeros(2) for a in env.possible_agents}
    _, _, _, _, info = env.step({**ok, "agent_1": np.array([3.0, -0.5])})
    assert info["agent_1"]["clipped"] and not info["agent_0"]["clipped"]
    np.testing.assert_array_equal(info["agent_1"]["applied_action"], [1.0, -0.5])
    x, t = env.state().copy(), env.t
    with pytest.raises(
        InvalidActionError, match=r"actions\['agent_2'\]: expected shape \(2,\), found \(3,\)"
    ):
        env.step({**ok, "agent_2": np.zeros(3)})
    with pytest.raises(
        InvalidActionError, match=r"actions\['agent_0'\]: expected finite values, found nan"
    ):
        env.step({**ok, "agent_0": np.array([0.0, np.nan])})
    np.testing.assert_array_equal(env.state(), x)
    assert env.t == t


def test_env_config_errors():
    with pytest.raises(ConfigError, match=r"integrator: expected 'euler' or 'rk4', found 'rk2'"):
        UnicycleRobotsEnv(integrator="rk2")
    with pytest.raises(
        ConfigError, match=r"coordinates: expected 'absolute' or 'deviation', found 'polar'"
    ):
        UnicycleRobotsEnv(coordinates="polar")
    with pytest.raises(
        ConfigError, match=r"scenario_kwargs: expected none when scenario= is given"
    ):
        UnicycleRobotsEnv(scenario=unicycle_scenario(), horizon=5)


def test_rgb_frames_show_the_robots_moving_and_the_surface():
    env = UnicycleRobotsEnv(render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(5):
        env.step({a: np.array([0.8, 0.8], dtype=np.float32) for a in env.agents})
    f1 = env.render()
    assert f0.shape == (320, 320, 3) and f0.dtype == np.uint8
    assert len(np.unique(f0.reshape(-1, 3), axis=0)) > 5
    assert (f0 != f1).any()
    wet = UnicycleRobotsEnv("wet_floor", render_mode="rgb_array")
    wet.reset(seed=0)
    assert (wet.render()[0, 0] != f0[0, 0]).any()  # another floor colour
