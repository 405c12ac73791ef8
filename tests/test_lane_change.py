"""The lane-change scenario and ``ilqg/LaneChange-v0``.

Oracles: the authors' raw arrays; the RK4 step (tested against the closed-form flow elsewhere)
and central finite differences of it; the linear LQ env of the same game driven with the same
seeds (common random numbers), whose mean is the exact ``propagate``; PettingZoo's API and seed
tests.
"""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import ilqg_envs as ig
from ilqg_envs.envs.lane_change_env import LaneChangeEnv, nash_episode_frames
from ilqg_envs.envs.lq_env import LQGameParallelEnv
from ilqg_envs.errors import ConfigError, InvalidActionError
from ilqg_envs.scenarios import is_scenario, lane_change_scenario, make_scenario
from ilqg_envs.scenarios.authors import load_authors_arrays
from ilqg_envs.scenarios.checks import check_bounded_below
from ilqg_envs.scenarios.intersection import rk4_step

DT = 0.2


def world(x, u):
    """The RK4 world (rk4_step is checked against the closed-form unicycle flow in test_intersection)."""
    return rk4_step(x.reshape(3, 4), u.reshape(3, 2), DT).reshape(12)


def test_scenario_is_registered_bounded_below_and_follows_the_authors_reference():
    sc = make_scenario("lane_change")
    assert is_scenario(sc) and not sc.is_linear and sc.T == 49
    check_bounded_below(sc.game)  # raises if not
    raw = load_authors_arrays("lane_change")
    np.testing.assert_allclose(sc.reference_states.reshape(50, 3, 4), raw["xs"].transpose(1, 0, 2))
    for t in (0, 20, 48):
        np.testing.assert_allclose(
            world(sc.reference_states[t], sc.reference_inputs[t]),
            sc.reference_states[t + 1],
            atol=1e-12,
        )
    for i in range(3):  # their costs in our convention (Q, 2 l projected, R)
        np.testing.assert_allclose(sc.game.costs.Q[i], raw["Q"][i, 1:])
        np.testing.assert_allclose(sc.game.costs.R[i], raw["R"][i, :49])


def test_default_game_is_the_rk4_linearisation_the_authors_option_theirs():
    sc = lane_change_scenario()
    h = 1e-6
    for t in (0, 24, 48):
        xb, ub = sc.reference_states[t], sc.reference_inputs[t]
        Jx = np.stack(
            [(world(xb + h * e, ub) - world(xb - h * e, ub)) / (2 * h) for e in np.eye(12)], axis=1
        )
        Ju = np.stack(
            [(world(xb, ub + h * e) - world(xb, ub - h * e)) / (2 * h) for e in np.eye(6)], axis=1
        )
        np.testing.assert_allclose(sc.game.dynamics.A[t], Jx, atol=1e-7)
        np.testing.assert_allclose(sc.game.dynamics.B_all[t], Ju, atol=1e-7)
    theirs = lane_change_scenario(linearisation="authors")
    raw = load_authors_arrays("lane_change")
    np.testing.assert_allclose(theirs.game.dynamics.A, raw["A"][:49])
    # theirs is the Euler Jacobian, visibly not the RK4 world's
    assert np.abs(theirs.game.dynamics.A - sc.game.dynamics.A).max() > 0.03
    with pytest.raises(ConfigError, match="linearisation"):
        lane_change_scenario(linearisation="euler")
    with pytest.raises(ConfigError, match="noise_std"):
        lane_change_scenario(noise_std=-0.1)


def test_parallel_api_and_seeding():
    parallel_api_test(LaneChangeEnv(), num_cycles=60)
    parallel_seed_test(lambda: LaneChangeEnv())


def test_registry_makes_the_env_and_actions_are_validated():
    env = ig.make("ilqg/LaneChange-v0", noise_std=0.0)
    assert isinstance(env.unwrapped if hasattr(env, "unwrapped") else env, LaneChangeEnv)
    env.reset(seed=0)
    with pytest.raises(InvalidActionError):
        env.step({"agent_0": np.zeros(2), "agent_1": np.zeros(2)})
    with pytest.raises(InvalidActionError):
        env.step({a: np.array([np.nan, 0.0]) for a in env.possible_agents})
    with pytest.raises(ConfigError, match="scenario"):
        LaneChangeEnv(scenario=lane_change_scenario(), noise_std=0.1)


def test_reference_inputs_drive_the_noise_free_world_along_the_reference_at_zero_cost_offset():
    env = LaneChangeEnv(noise_std=0.0, initial_std=0.0)
    sc = env.scenario
    env.reset(seed=3)
    ret = np.zeros(3)
    while env.agents:
        u = sc.reference_inputs[env.t]
        _, r, _, _, info = env.step(
            {a: u[2 * i : 2 * i + 2] for i, a in enumerate(env.possible_agents)}
        )
        ret += [r[a] for a in env.possible_agents]
        assert np.abs(env.deviation()).max() < 1e-9
    assert np.allclose(ret, 0.0)  # zero deviations cost nothing in the deviation game
    assert not any(info[a]["collision"] for a in env.possible_agents)


def _paired_episodes(scenario, n, linear: bool):
    """Nash-driven episodes with seeds 0..n-1: deviations (n, T+1, 12) and returns (n, 3)."""
    st = scenario.nash_strategy()
    env = LQGameParallelEnv(scenario.game) if linear else LaneChangeEnv(scenario=scenario)
    T = scenario.T
    dev, ret = np.zeros((n, T + 1, 12)), np.zeros((n, 3))
    for k in range(n):
        env.reset(seed=k)
        dev[k, 0] = env.state().astype(float) if linear else env.deviation()
        while env.agents:
            t = env.t
            if linear:
                du = -st.K_all[t] @ env.trajectory()[0][-1] - st.alpha_all[t]
                acts = {a: du[2 * i : 2 * i + 2] for i, a in enumerate(env.possible_agents)}
            else:
                u = scenario.absolute_inputs(st, t, env.deviation() + scenario.reference_states[t])
                acts = {a: u[2 * i : 2 * i + 2] for i, a in enumerate(env.possible_agents)}
            _, r, _, _, _ = env.step(acts)
            dev[k, env.t] = env.trajectory()[0][-1] if linear else env.deviation()
            ret[k] += [r[a] for a in env.possible_agents]
    return dev, ret


@pytest.mark.parametrize("linearisation", ["rk4", "authors"])
def test_nonlinear_world_stays_close_to_the_linear_games_mean_at_small_noise(linearisation):
    """Monte Carlo, common random numbers: the RK4 world vs the linear game, same seeds, Nash strategy.

    The linear env's sample mean is checked against the exact mean (propagate); the nonlinear
    world's mean deviation differs from it only by the linearisation error, a few mm here against
    mean deviations of 0.13 m, and the returns by a few percent.
    """
    sc = lane_change_scenario(noise_std=0.005, initial_std=0.005, linearisation=linearisation)
    n = 40
    d_lin, r_lin = _paired_episodes(sc, n, linear=True)
    d_nl, r_nl = _paired_episodes(sc, n, linear=False)
    exact = ig.propagate(sc.game, sc.nash_strategy()).mean_states
    se = d_lin.std(axis=0) / np.sqrt(n)
    assert np.all(np.abs(d_lin.mean(axis=0) - exact) <= 5 * se + 1e-12)
    gap = np.abs((d_nl - d_lin).mean(axis=0)).max()
    scale = np.abs(exact).max()
    assert scale > 0.1
    tol = {"rk4": 0.005, "authors": 0.01}[linearisation]  # measured 0.0025 (rk4), 0.0064 (Euler A)
    assert gap < tol, gap
    J = ig.expected_costs(sc.game, sc.nash_strategy())
    np.testing.assert_allclose(
        (-r_nl).mean(axis=0), (-r_lin).mean(axis=0), atol=0.05 * np.abs(J).max()
    )


def test_rk4_relinearisation_tracks_the_world_better_than_the_authors_euler_jacobians():
    gaps = {}
    for lin in ("rk4", "authors"):
        sc = lane_change_scenario(noise_std=0.0, initial_std=0.0, linearisation=lin)
        d_nl, _ = _paired_episodes(sc, 1, linear=False)
        exact = ig.propagate(sc.game, sc.nash_strategy()).mean_states
        gaps[lin] = np.abs(d_nl[0] - exact).max()
    assert gaps["rk4"] < 0.6 * gaps["authors"], gaps


def test_rendering_is_headless_and_shows_the_cars():
    env = LaneChangeEnv(render_mode="rgb_array", noise_std=0.0, initial_std=0.0)
    frames = nash_episode_frames(env, seed=0, at=(1, 49))
    assert len(frames) == 2
    for f in frames:
        assert f.shape == (400, 400, 3) and f.dtype == np.uint8
    assert np.abs(frames[0].astype(int) - frames[1].astype(int)).sum() > 0  # the cars moved
