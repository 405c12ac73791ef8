"""Wrappers (DynamicsPerturbation, SurfaceSwitch, IdentifiedReward) and the game-coordinate views.

Oracles: the PettingZoo API and seed tests; the unwrapped env with the same seed and actions
(epsilon = 0 must be bit-identical); the perturbed transition written out by hand from
``perturb_dynamics``' matrices and the noise recovered from the nominal env (the envs draw an
episode's noise at reset); numpy's spectral norm; the paper's Table I column; the robots model
stepped by hand with the surface's gains; eq. (2) written out term by term; the env authors' own
strategy-to-action functions."""

import warnings

import numpy as np
import pytest
from pettingzoo import ParallelEnv
from pettingzoo.test import parallel_api_test, parallel_seed_test

from ilqg_envs.core.game import QuadraticCosts
from ilqg_envs.core.transfer import perturb_dynamics
from ilqg_envs.envs import make_paper_linear_env, make_random_game_env
from ilqg_envs.envs.intersection_env import IntersectionNonlinearEnv, lq_action_fn
from ilqg_envs.envs.unicycle_env import UnicycleRobotsEnv
from ilqg_envs.errors import ConfigError, GameDimensionError
from ilqg_envs.scenarios.unicycle import TABLE_I_EPSILON, surface_gains, unicycle_step
from ilqg_envs.wrappers import (
    DynamicsPerturbation,
    IdentifiedReward,
    StrategyPolicy,
    SurfaceSwitch,
    game_view,
)
from ilqg_envs.wrappers.policies import equilibrium_strategy


class Foreign(ParallelEnv):
    """A ParallelEnv outside the suite (no LQ game)."""

    metadata = {"name": "foreign_v0"}
    possible_agents = ["a"]


def linear_env(**kw):
    return make_paper_linear_env(constrained=False, **kw)


def rollout(env, seed, n_steps=None, action_seed=0):
    """Observations, rewards, infos of one episode under seeded random actions."""
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, None, info)]
    k = 0
    while env.agents and (n_steps is None or k < n_steps):
        acts = {
            a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents
        }
        obs, rew, _, _, info = env.step(acts)
        out.append((obs, rew, info))
        k += 1
    return out


def strip(info, keys=("perturbation", "surface", "true_reward", "identified_cost")):
    return {a: {k: v for k, v in d.items() if k not in keys} for a, d in info.items()}


def assert_same_episodes(e1, e2):
    assert len(e1) == len(e2)
    for (o1, r1, i1), (o2, r2, i2) in zip(e1, e2):
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])
        assert r1 == r2
        s1, s2 = strip(i1), strip(i2)
        assert s1.keys() == s2.keys()
        for a in s1:
            assert s1[a].keys() == s2[a].keys()
            for k in s1[a]:
                np.testing.assert_array_equal(s1[a][k], s2[a][k])


# ---------------------------------------------------------------------------------------------
# PettingZoo API and seed tests


WRAPPED = {
    "dynamics": lambda: DynamicsPerturbation(linear_env(), 0.05, seed=1),
    "dynamics_B_gaussian": lambda: DynamicsPerturbation(
        make_random_game_env(), 0.02, kind="gaussian", seed=2, parts="B"
    ),
    "surface": lambda: SurfaceSwitch(UnicycleRobotsEnv(), "fabric"),
    "identified": lambda: IdentifiedReward(linear_env(), linear_env().game.costs),
    "identified_robots": lambda: IdentifiedReward(
        UnicycleRobotsEnv(), UnicycleRobotsEnv().game.costs
    ),
    "stacked": lambda: IdentifiedReward(
        DynamicsPerturbation(linear_env(), 0.1, seed=3), linear_env().game.costs
    ),
}


@pytest.mark.parametrize("name", sorted(WRAPPED))
def test_wrappers_pass_pettingzoo_api_and_seed_tests(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(WRAPPED[name](), num_cycles=30)
        parallel_seed_test(WRAPPED[name], num_cycles=30)


# ---------------------------------------------------------------------------------------------
# DynamicsPerturbation


@pytest.mark.parametrize("kind, parts", [("uniform", "AB"), ("gaussian", "A"), ("uniform", "B")])
def test_zero_epsilon_steps_exactly_like_the_unwrapped_env(kind, parts):
    for seed in (0, 7):
        assert_same_episodes(
            rollout(DynamicsPerturbation(linear_env(), 0.0, kind=kind, seed=4, parts=parts), seed),
            rollout(linear_env(), seed),
        )


def test_perturbed_transition_is_the_perturbed_linear_system():
    eps, seed = 0.08, 5
    nominal = linear_env(dtype=np.float64)
    env = DynamicsPerturbation(linear_env(dtype=np.float64), eps, seed=seed)
    dyn = perturb_dynamics(
        nominal.game.dynamics, eps, seed=seed
    )  # the core function, called directly
    A0, B0 = nominal.game.dynamics.A, nominal.game.dynamics.B_all
    ep_nom, ep = rollout(nominal, 11), rollout(env, 11)
    xs_nom, us = nominal.trajectory()
    xs, us2 = env.unwrapped.trajectory()
    np.testing.assert_array_equal(us, us2)
    for t in range(nominal.T):
        w = xs_nom[t + 1] - A0[t] @ xs_nom[t] - B0[t] @ us[t]  # the episode's noise draw
        np.testing.assert_allclose(
            xs[t + 1], dyn.A[t] @ xs[t] + dyn.B_all[t] @ us[t] + w, rtol=0, atol=1e-12
        )
    assert not np.allclose(xs, xs_nom)
    # rewards are the true costs on the perturbed trajectory (the costs are not perturbed)
    assert ep[1][1] != ep_nom[1][1]


def test_perturbation_is_recorded_in_info_and_attributes():
    eps, seed = 0.05, 9
    env = DynamicsPerturbation(linear_env(), eps, seed=seed, parts="AB")
    dyn = perturb_dynamics(linear_env().game.dynamics, eps, seed=seed)
    g0 = linear_env().game.dynamics
    spectral = max(
        max(np.linalg.norm(dyn.A[t] - g0.A[t], 2) for t in range(g0.T)),
        max(np.linalg.norm(b[t] - b0[t], 2) for b, b0 in zip(dyn.B, g0.B) for t in range(g0.T)),
    )
    rec = env.perturbation
    assert (
        rec["type"] == "dynamics"
        and rec["epsilon"] == eps
        and rec["seed"] == seed
        and rec["parts"] == "AB"
    )
    assert rec["kind"] == "uniform" and rec["env"] == "linear_gaussian_v0"
    assert rec["dynamics_epsilon"] == pytest.approx(spectral, rel=1e-12)
    assert env.metadata["perturbation"] == rec
    _, infos = env.reset(seed=0)
    assert all(i["perturbation"] == rec for i in infos.values())
    _, _, _, _, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
    assert all(i["perturbation"] == rec for i in infos.values())
    infos["agent_0"]["perturbation"]["epsilon"] = -1.0  # a copy: the record stays intact
    assert env.perturbation["epsilon"] == eps
    np.testing.assert_array_equal(env.game.dynamics.A, dyn.A)
    assert env.perturbed_game is env.game
    assert env.nominal_game.dynamics.A is not None and np.array_equal(
        env.nominal_game.dynamics.A, g0.A
    )


class NoHookRobots(UnicycleRobotsEnv):
    """A nonlinear env without the set_dynamics_perturbation hook."""

    set_dynamics_perturbation = None


def test_nonlinear_perturbation_uses_the_hook_and_keeps_the_nominal_game():
    eps, seed = 0.05, 2
    env = DynamicsPerturbation(UnicycleRobotsEnv(), eps, seed=seed)
    dyn = perturb_dynamics(UnicycleRobotsEnv().game.dynamics, eps, seed=seed)
    np.testing.assert_array_equal(env.perturbed_game.dynamics.B_all, dyn.B_all)
    np.testing.assert_array_equal(
        env.game.dynamics.A, UnicycleRobotsEnv().game.dynamics.A
    )  # nominal kept
    assert env.perturbation["dynamics_epsilon"] > 0


def test_dynamics_perturbation_errors():
    with pytest.raises(
        ConfigError,
        match=r"NoHookRobots steps a nonlinear model and has no "
        r"set_dynamics_perturbation\(delta_A, delta_B\) method",
    ):
        DynamicsPerturbation(NoHookRobots(), 0.1)
    with pytest.raises(ConfigError, match=r"seed: expected an int, found 1.5"):
        DynamicsPerturbation(linear_env(), 0.1, seed=1.5)
    with pytest.raises(ConfigError, match=r"epsilon: expected a finite real number >= 0"):
        DynamicsPerturbation(linear_env(), -0.1)
    with pytest.raises(
        ConfigError,
        match=r"DynamicsPerturbation expects an env of the suite over an LQ game "
        r"\(declaring is_linear_game\), found Foreign",
    ):
        DynamicsPerturbation(Foreign(), 0.1)


# ---------------------------------------------------------------------------------------------
# SurfaceSwitch


@pytest.mark.parametrize("surface", ["paper", "fabric", "wet_floor"])
def test_surface_epsilon_matches_table_i(surface):
    env = SurfaceSwitch(UnicycleRobotsEnv(), surface)
    assert env.perturbation["dynamics_epsilon"] == pytest.approx(TABLE_I_EPSILON[surface], abs=1e-3)
    assert env.perturbation["surface"] == surface
    _, infos = env.reset(seed=0)
    assert infos["agent_0"]["surface"]["surface"] == surface


def test_surface_switch_steps_the_robots_with_the_surface_gains():
    env = SurfaceSwitch(UnicycleRobotsEnv(), "fabric")
    lab = UnicycleRobotsEnv()
    _ep, _ep_lab = rollout(env, 3), rollout(lab, 3)
    xs, us = env.unwrapped.trajectory()
    xs_lab, _ = lab.trajectory()
    gains = surface_gains("fabric", 3)
    for t in range(env.unwrapped.T):
        w = xs_lab[t + 1] - unicycle_step(xs_lab[t], us[t], surface_gains("lab_floor", 3))
        np.testing.assert_allclose(
            xs[t + 1], unicycle_step(xs[t], us[t], gains) + w, rtol=0, atol=1e-12
        )
    assert not np.allclose(xs, xs_lab)
    # the lab floor is the unwrapped env exactly
    assert_same_episodes(
        rollout(SurfaceSwitch(UnicycleRobotsEnv(), "lab_floor"), 4), rollout(UnicycleRobotsEnv(), 4)
    )


def test_surface_switch_errors():
    with pytest.raises(
        ConfigError, match=r"SurfaceSwitch expects the robots env \(UnicycleRobotsEnv\)"
    ):
        SurfaceSwitch(linear_env(), "paper")


# ---------------------------------------------------------------------------------------------
# IdentifiedReward


def by_hand_costs(costs, states, inputs, slices):
    """Eq. (2)'s stage costs written out: x_{k+1}'Q[k]x_{k+1} + l[k]'x_{k+1} + u_k'R[k]u_k."""
    T = inputs.shape[0]
    out = np.zeros((T, len(slices)))
    for k in range(T):
        x1 = states[k + 1]
        for i, s in enumerate(slices):
            u = inputs[k, s]
            out[k, i] = x1 @ costs.Q[i][k] @ x1 + costs.l[i][k] @ x1 + u @ costs.R[i][k] @ u
    return out


def test_identified_reward_is_eq2_of_the_given_costs():
    base = linear_env()
    g = base.game
    rng = np.random.default_rng(0)
    T, n = g.T, g.n_states
    Q = []
    for _ in range(3):
        M = rng.standard_normal((T, n, n))
        Q.append(M @ M.transpose(0, 2, 1))
    costs = QuadraticCosts(
        Q, [rng.standard_normal((T, n)) for _ in range(3)], [np.full((T, 1, 1), 0.3)] * 3
    )
    env = IdentifiedReward(base, costs)
    ep = rollout(env, 2)
    xs, us = base.trajectory()
    expect = by_hand_costs(costs, xs, us, g.dynamics.input_slices)
    got = np.array([[r[a] for a in env.possible_agents] for _, r, _ in ep[1:]])
    np.testing.assert_allclose(got, -expect, rtol=1e-12, atol=1e-12)
    true = np.array([[i[a]["true_reward"] for a in env.possible_agents] for _, _, i in ep[1:]])
    np.testing.assert_allclose(
        true, -by_hand_costs(g.costs, xs, us, g.dynamics.input_slices), rtol=1e-12
    )
    assert ep[1][2]["agent_0"]["identified_cost"] == pytest.approx(expect[0, 0], rel=1e-12)


@pytest.mark.parametrize(
    "make_env",
    [linear_env, UnicycleRobotsEnv, lambda: IntersectionNonlinearEnv(reward="lq")],
    ids=["linear", "robots", "intersection"],
)
def test_identified_reward_with_the_true_costs_reproduces_the_lq_rewards(make_env):
    """In game (deviation) coordinates: the nonlinear envs' LQ rewards are recomputed from their states."""
    env = IdentifiedReward(make_env(), make_env().game.costs)
    pol = StrategyPolicy(env)
    obs, _ = env.reset(seed=1)
    diffs, scale = [], []
    while env.agents:
        obs, rew, _, _, info = env.step(pol.act(obs))
        diffs += [rew[a] - info[a]["true_reward"] for a in rew]
        scale += [abs(info[a]["true_reward"]) for a in rew]
    assert max(np.abs(diffs)) <= 1e-9 * max(1.0, max(scale))


def test_identified_reward_scales_with_the_costs():
    g = linear_env().game
    c = 2.5
    scaled = QuadraticCosts(
        [c * q for q in g.costs.Q], [c * v for v in g.costs.l], [c * r for r in g.costs.R]
    )
    ep = rollout(IdentifiedReward(linear_env(), scaled), 3)
    for _, r, i in ep[1:]:
        for a in r:
            assert r[a] == pytest.approx(c * i[a]["true_reward"], rel=1e-12)


def test_identified_reward_errors():
    g = make_random_game_env().game
    with pytest.raises(GameDimensionError, match=r"costs: do not fit the env's game"):
        IdentifiedReward(linear_env(), g.costs)
    with pytest.raises(GameDimensionError, match=r"costs: expected QuadraticCosts, found dict"):
        IdentifiedReward(linear_env(), {})


# ---------------------------------------------------------------------------------------------
# game views and strategy policies


def test_strategy_policy_matches_the_strategy_on_the_linear_env():
    env = linear_env(dtype=np.float64)
    s = equilibrium_strategy(env.game)
    pol = StrategyPolicy(env, s)
    obs, _ = env.reset(seed=0)
    while env.agents:
        x = env.trajectory()[0][-1]
        expect = s.act(env.t, x)
        acts = pol.act(obs)
        for a, u in zip(env.possible_agents, expect):
            np.testing.assert_allclose(acts[a], u, rtol=1e-6, atol=1e-6)
        obs, *_ = env.step(acts)


@pytest.mark.parametrize("layout", ["full_state", "full_state_onehot_time"])
def test_strategy_policy_other_observation_layouts(layout):
    env = linear_env(dtype=np.float64, observation=layout)
    s = equilibrium_strategy(env.game)
    pol = StrategyPolicy(env, s)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        t = env.t
        acts = {a: pol(a, obs[a], t) for a in env.agents}
        for a, u in zip(env.possible_agents, s.act(t, env.trajectory()[0][-1])):
            np.testing.assert_allclose(acts[a], u, rtol=1e-6, atol=1e-6)
        obs, *_ = env.step(acts)
    if layout == "full_state":
        with pytest.raises(
            ConfigError, match=r"the observation layout 'full_state' carries no time; pass t="
        ):
            pol("agent_0", obs["agent_0"])


def test_strategy_policy_matches_the_env_authors_action_functions():
    env = IntersectionNonlinearEnv(dtype=np.float64)
    pol, ref = StrategyPolicy(env), lq_action_fn(env)
    obs, _ = env.reset(seed=2)
    while env.agents:
        a1, a2 = pol.act(obs), ref(obs)
        for a in a1:
            np.testing.assert_allclose(a1[a], a2[a], rtol=1e-5, atol=1e-5)
        obs, *_ = env.step(a2)
    for coords in ("absolute", "deviation"):
        env = UnicycleRobotsEnv(coordinates=coords, dtype=np.float64)
        s = equilibrium_strategy(env.game)
        pol = StrategyPolicy(env, s)
        obs, _ = env.reset(seed=2)
        while env.agents:
            expect = env.scenario.absolute_inputs(s, env.t, env.state())
            u = np.concatenate([pol(a, obs[a]) for a in env.possible_agents])
            np.testing.assert_allclose(u, expect, rtol=1e-5, atol=1e-6)
            obs, *_ = env.step({a: u[2 * i : 2 * i + 2] for i, a in enumerate(env.possible_agents)})


def test_game_view_errors():
    with pytest.raises(
        ConfigError,
        match=r"env: expected an env over an LQ game declaring is_linear_game \(or one "
        r"with a game_view\(\) method\), found Foreign",
    ):
        game_view(Foreign())
    pol = StrategyPolicy(linear_env())
    with pytest.raises(
        GameDimensionError,
        match=r"obs: expected shape \(\.\.\., 4\) for the layout 'full_state_time'",
    ):
        pol("agent_0", np.zeros(3))
    with pytest.raises(
        ConfigError, match=r"agent: expected one of \['agent_0', 'agent_1', 'agent_2'\], found 'x'"
    ):
        pol("x", np.zeros(4))
    with pytest.raises(
        GameDimensionError, match=r"t: expected a decision time in 0..19, found 20..20"
    ):
        pol("agent_0", np.r_[np.zeros(3), 20.0])
