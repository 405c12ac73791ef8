"""The intersection in highway-env: PettingZoo API, frames, the coordinate and control maps.

The oracle for the control map is highway-env's own ``Vehicle`` (kinematic bicycle) stepped
directly; highway-env does about 200 env-steps/s here, so episodes are kept short.
"""

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test
from test_intersection import check_frames_change

from ilqg_envs.envs.highway_intersection import (
    HighwayIntersectionEnv,
    bicycle_steering,
    from_highway,
    to_highway,
)
from ilqg_envs.envs.intersection_env import lq_action_fn
from ilqg_envs.envs.registry import make
from ilqg_envs.errors import ConfigError, InvalidActionError
from ilqg_envs.scenarios.intersection import intersection_scenario, pair_distances, rk4_step

ENV_ID = "ilqg/IntersectionHighway-v0"


@pytest.fixture(scope="module")
def quiet():
    """The default scenario's reference, without initial or process noise."""
    sc = intersection_scenario()
    return intersection_scenario(
        reference=(sc.linearisation_states, sc.linearisation_inputs), initial_std=0.0, noise_std=0.0
    )


def test_pettingzoo_api_and_seed_tests():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(make(ENV_ID), num_cycles=8)
        parallel_seed_test(lambda: make(ENV_ID), num_cycles=6)
    assert not [w for w in caught if "pettingzoo" in w.filename], [str(w.message) for w in caught]


def test_frames_are_not_black_and_change():
    env = make(ENV_ID, render_mode="rgb_array", render_size=300)
    check_frames_change(env, 300, steps=6)
    env.close()


def test_coordinate_map_roundtrip_and_straight_motion():
    from highway_env.vehicle.kinematics import Vehicle

    s = np.array([1.3, -0.7, 2.1, 1.4])
    assert np.allclose(from_highway(to_highway(s, 2.0), 2.0), s)
    # zero steering, zero acceleration: highway-env's vehicle moves exactly as our unicycle
    X, Y, psi, speed = to_highway(s, 2.0)
    v = Vehicle(None, np.array([X, Y]), heading=psi, speed=speed)
    v.act({"steering": 0.0, "acceleration": 0.0})
    v.step(0.2)
    moved = from_highway(np.array([*v.position, v.heading, v.speed]), 2.0)
    assert np.allclose(moved, rk4_step(s, np.zeros(2), 0.2), atol=1e-12)


@pytest.mark.parametrize(
    "rate, speed, length", [(0.3, 2.0, 1.6), (-0.9, 3.0, 1.6), (0.2, -1.0, 5.0), (1.0, 4.0, 0.8)]
)
def test_bicycle_steering_gives_the_commanded_heading_rate(rate, speed, length):
    from highway_env.vehicle.kinematics import Vehicle

    car = type("Car", (Vehicle,), {"LENGTH": length})(None, np.zeros(2), heading=0.4, speed=speed)
    delta = float(bicycle_steering(rate, speed, length))
    car.act({"steering": delta, "acceleration": 0.0})
    h = 1e-3
    car.step(h)
    assert np.isclose((car.heading - 0.4) / h, rate, rtol=1e-9)
    assert bicycle_steering(0.5, 0.0, 1.6) == 0.0  # no heading rate is reachable at rest


def test_env_applies_heading_rate_and_acceleration_exactly_over_a_step(quiet):
    """End to end: the commanded (theta_dot, v_dot) changes theta and v by dt times them."""
    env = HighwayIntersectionEnv(scenario=quiet)
    env.reset(seed=0)
    x0 = env.state().astype(float).reshape(3, 4)
    assert np.allclose(x0, np.array(quiet.config.starts), atol=1e-6)
    u = np.array([[0.3, 0.0], [0.0, 0.5], [-0.4, 0.0]])
    _, _, _, _, info = env.step({f"agent_{i}": u[i].astype(np.float32) for i in range(3)})
    x1 = env.trajectory()[0][-1].reshape(3, 4)
    assert np.allclose(x1[:, 2] - x0[:, 2], 0.2 * u[:, 0], atol=1e-6)
    assert np.allclose(x1[:, 3] - x0[:, 3], 0.2 * u[:, 1], atol=1e-6)
    # car 2 (index 1) drove straight east, accelerating: highway-env's explicit Euler over 3 substeps h
    h, a_hw, v_hw = 1 / 15, 2.0 * 0.5, 2.0 * x0[1, 3]
    assert np.isclose(
        x1[1, 0] - x0[1, 0], (v_hw * 0.2 + a_hw * h * h * (0 + 1 + 2)) / 2.0, atol=1e-6
    )
    assert np.isclose(x1[1, 1], x0[1, 1], atol=1e-9)
    assert np.isclose(info["agent_1"]["acceleration"], 2.0 * 0.5, rtol=1e-6)
    assert info["agent_1"]["steering"] == 0.0 and not info["agent_0"]["saturated"]
    env.close()


def test_nash_policy_crosses_without_crash_in_highway_env():
    env = make(ENV_ID)
    sc = env.scenario
    obs, _ = env.reset(seed=1)
    act = lq_action_fn(env)
    crashed = False
    while env.agents:
        obs, _, _, _, info = env.step(act(obs))
        crashed |= any(i["crashed"] or i["collision"] for i in info.values())
    xs = env.trajectory()[0].reshape(-1, 3, 4)
    assert not crashed and pair_distances(xs).min() > sc.config.collision_distance
    assert np.abs(xs[-1, :, :2] - np.array(sc.config.goals)[:, :2]).max() < 0.5
    env.close()


def test_bad_action_and_option_errors(quiet):
    env = HighwayIntersectionEnv(scenario=quiet)
    env.reset(seed=0)
    before = env.state().copy()
    with pytest.raises(InvalidActionError, match="missing action for agent 'agent_1'"):
        env.step({"agent_0": np.zeros(2), "agent_2": np.zeros(2)})
    assert np.array_equal(env.state(), before) and env.t == 0
    env.close()
    with pytest.raises(ConfigError, match="scale: expected a finite number > 0, found 0"):
        HighwayIntersectionEnv(scenario=quiet, scale=0)
    with pytest.raises(
        ConfigError,
        match=r"simulation_frequency: expected an integer multiple of 1/dt = 5 Hz, found 7",
    ):
        HighwayIntersectionEnv(scenario=quiet, simulation_frequency=7)


def test_constrained_highway_world_reports_the_chance_constraints_on_game_coordinates():
    """constrained=True: info carries the chance constraints' values sum_k C[o,k] z_{k+1} + d[o] of the
    realised (highway-env) states in the game's coordinates, as in the linear and RK4 envs."""
    env = HighwayIntersectionEnv(constrained=True, dtype=np.float64)
    sc = env.scenario
    assert env.game.is_constrained and env.game.constraints.n_constraints == 150
    obs, _ = env.reset(seed=0)
    act = lq_action_fn(env)
    got = {}
    for _ in range(5):
        obs, rew, term, trunc, info = env.step(act(obs))
        due = info["agent_0"]["constraint_due"]
        for o, v in zip(np.flatnonzero(due), info["agent_0"]["constraint_values"][due]):
            got[int(o)] = float(v)
    x = env.trajectory()[0]
    z = sc.to_deviation(slice(0, x.shape[0]), x)
    C, d = sc.game.constraints.C, sc.game.constraints.d
    for o, v in got.items():
        k = int(
            np.flatnonzero(np.abs(C[o]).sum(axis=1))[0]
        )  # the row's time index: it weighs z_{k+1}
        assert np.isclose(v, C[o, k] @ z[k + 1] + d[o], atol=1e-9)
    assert len(got) == 3 * 5
    env.close()
