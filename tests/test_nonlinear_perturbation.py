"""DynamicsPerturbation on the nonlinear envs: the hook adds delta_A dx + delta_B du exactly."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import ilqg_envs as il
from ilqg_envs.errors import GameDimensionError
from ilqg_envs.wrappers import DynamicsPerturbation

IDS = ["ilqg/IntersectionNonlinear-v0", "ilqg/UnicycleRobots-v0", "ilqg/IntersectionHighway-v0"]


def rollout(env, steps, seed=3):
    env.reset(seed=seed)
    rng = np.random.default_rng(0)
    xs = [np.array(env.unwrapped.state(), copy=True)]
    for _ in range(steps):
        acts = {
            a: (0.05 * rng.standard_normal(env.action_space(a).shape)).astype(np.float32)
            for a in env.agents
        }
        env.step(acts)
        xs.append(np.array(env.unwrapped.state(), copy=True))
    return np.array(xs)


@pytest.mark.parametrize("env_id", IDS)
def test_zero_epsilon_steps_exactly_like_the_unwrapped_env(env_id):
    steps = 4 if "Highway" in env_id else 10
    plain = rollout(il.make(env_id), steps)
    wrapped = rollout(DynamicsPerturbation(il.make(env_id), 0.0, seed=1), steps)
    assert np.array_equal(plain, wrapped)


@pytest.mark.parametrize("env_id", IDS[:2])
def test_one_step_adds_the_linear_perturbation(env_id):
    env = DynamicsPerturbation(il.make(env_id), 0.05, seed=2)
    base = env.unwrapped
    ref = il.make(env_id)
    for e in (env, ref):
        e.reset(seed=5)
    x0 = base.trajectory()[0][0]
    acts = {a: np.full(env.action_space(a).shape, 0.1, dtype=np.float32) for a in env.agents}
    u = np.concatenate([acts[a].astype(np.float64) for a in env.possible_agents])
    env.step(acts)
    ref.step(acts)
    dA = env.perturbed_dynamics.A[0] - env.nominal_game.dynamics.A[0]
    dB = env.perturbed_dynamics.B_all[0] - env.nominal_game.dynamics.B_all[0]
    dx, du = base._linear_coords(0, x0, u)
    diff = base.trajectory()[0][1] - ref.unwrapped.trajectory()[0][1]
    np.testing.assert_allclose(diff, dA @ dx + dB @ du, rtol=1e-10, atol=1e-14)
    assert env.perturbation["epsilon"] == 0.05 and env.perturbation["dynamics_epsilon"] > 0


def test_perturbed_nonlinear_env_passes_the_api_and_seed_tests():
    parallel_api_test(
        DynamicsPerturbation(il.make("ilqg/IntersectionNonlinear-v0"), 0.01, seed=0), num_cycles=60
    )
    parallel_seed_test(
        lambda: DynamicsPerturbation(il.make("ilqg/UnicycleRobots-v0"), 0.01, seed=0)
    )


def test_hook_validates_shapes():
    env = il.make("ilqg/IntersectionNonlinear-v0")
    with pytest.raises(
        GameDimensionError,
        match=r"delta_A: expected finite values of shape \(50, 12, 12\), found \(3, 3\)",
    ):
        env.set_dynamics_perturbation(np.zeros((3, 3)), None)
    with pytest.raises(
        GameDimensionError, match=r"delta_B: expected 3 arrays \(one per player\), found 1"
    ):
        env.set_dynamics_perturbation(None, [np.zeros((50, 12, 2))])
