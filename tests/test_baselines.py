"""Baselines: PPO learns (threshold from the known LQR optimum), the inverse-LQG expert achieves
its identified game's expected cost by Monte Carlo, the metrics, saved models, and script smoke
tests.

Oracles: the independent single-player LQR (``lqr_affine``), exact expected costs, the policy
the identified costs must reproduce, known affine strategies for the least-squares fit, and
exact Nash gaps."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from baselines.expert import InverseLQGExpert
from baselines.metrics import (
    evaluate_policy,
    fit_affine_strategy,
    mean_se,
    nash_reference,
    run_episodes,
)
from baselines.sb3_agents import (
    TrainedModel,
    joint_policy,
    read_training_curve,
    train_shared,
    train_single_agent,
)
from ilqg_envs.core.best_response import nash_gap
from ilqg_envs.core.evaluate import expected_costs, simulate
from ilqg_envs.core.game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts
from ilqg_envs.core.lqr import lqr_affine
from ilqg_envs.envs import LQGameParallelEnv, make_paper_linear_env
from ilqg_envs.errors import ConfigError, FileFormatError, InsufficientDataError
from ilqg_envs.wrappers import SingleAgentEnv, StrategyPolicy, equilibrium_strategy

torch.set_num_threads(1)


def one_player_game(T=10):
    """A double integrator: position and velocity, force input; reach the origin."""
    dyn = LinearGaussianDynamics(
        np.array([[1.0, 0.2], [0.0, 1.0]]),
        [np.array([[0.0], [0.2]])],
        W=0.01 * np.eye(2),
        mu0=np.array([1.0, 0.0]),
        Sigma0=0.1 * np.eye(2),
        horizon=T,
    )
    return LQGame(dyn, QuadraticCosts([np.eye(2)], None, [0.1 * np.eye(1)], horizon=T))


def model_return(tm, env_fn, n, seed):
    return run_episodes(env_fn(), joint_policy(tm), n, seed).returns[:, 0]


# ---------------------------------------------------------------------------------------------
# learning


def test_ppo_closes_half_the_gap_to_the_lqr_optimum():
    game = one_player_game()
    d, c = game.dynamics, game.costs
    optimum = -lqr_affine(d.A, d.B[0], c.Q[0], c.l[0], c.R[0], d.W, d.mu0, d.Sigma0)[2]
    env_fn = lambda: LQGameParallelEnv(game)  # noqa: E731
    view = SingleAgentEnv(env_fn(), 0)
    untrained = TrainedModel(
        PPO("MlpPolicy", view, seed=0, device="cpu"), "PPO", ("agent_0",), [view.action_map]
    )
    R = 300
    r0 = model_return(untrained, env_fn, R, 10_000)
    tm = train_single_agent(env_fn, 0, algo="PPO", total_timesteps=12_000, n_envs=8, seed=0)
    r1 = model_return(tm, env_fn, R, 10_000)
    m0, m1 = r0.mean(), r1.mean()
    assert m0 < optimum - 3.0  # there is a gap to close
    print(f"untrained {m0:.3f}, trained {m1:.3f}, LQR optimum {optimum:.3f}")
    assert m1 >= m0 + 0.5 * (optimum - m0), (m0, m1, optimum)
    # and no policy beats the optimum in expectation
    assert m1 <= optimum + 4 * r1.std(ddof=1) / np.sqrt(R)


# ---------------------------------------------------------------------------------------------
# the expert


@pytest.mark.parametrize("constrained", [False, True])
def test_expert_monte_carlo_matches_its_identified_game_expected_cost(constrained):
    env = make_paper_linear_env(constrained=constrained, dtype=np.float64)
    expert = InverseLQGExpert.from_strategy(env)
    assert expert.identification.success
    # the identified costs reproduce the observed (true equilibrium) policy
    truth = equilibrium_strategy(env.game)
    np.testing.assert_allclose(expert.strategy.K_all, truth.K_all, atol=1e-6)
    np.testing.assert_allclose(expert.strategy.alpha_all, truth.alpha_all, atol=1e-6)
    R = 1500
    rets = run_episodes(env, expert, R, seed=100).returns
    exact = -expected_costs(env.game, expert.strategy)  # true costs = the env's rewards
    m, se = mean_se(rets)
    assert np.all(np.abs(m - exact) < 4 * se), (m, exact, se)


def test_expert_from_demonstrations_and_its_predict_interface():
    env = make_paper_linear_env(constrained=False)
    expert = InverseLQGExpert.from_demonstrations(env, n_episodes=40, seed=3)
    assert expert.identification.success and expert.estimate.relative_residual.max() < 1e-5
    truth = equilibrium_strategy(env.game)
    np.testing.assert_allclose(expert.strategy.K_all, truth.K_all, atol=1e-4)
    R = 1000
    rets = run_episodes(env, expert, R, seed=7).returns
    m, se = mean_se(rets)
    assert np.all(np.abs(m - (-expected_costs(env.game, expert.strategy))) < 4 * se)
    obs, _ = env.reset(seed=0)
    o = obs["agent_1"]
    joint, state = expert.predict(o)
    assert state is None and joint.shape == (3,) and joint.dtype == np.float32
    a1, _ = expert.agent_policy("agent_1").predict(np.stack([o, o]))
    assert a1.shape == (2, 1) and a1[0, 0] == joint[1]
    x, t = o[:3].astype(np.float64), 0
    np.testing.assert_allclose(
        joint, -expert.strategy.K_all[t] @ x - expert.strategy.alpha_all[t], rtol=1e-6
    )
    with pytest.raises(
        ConfigError, match=r"agent: expected one of \['agent_0', 'agent_1', 'agent_2'\], found 'z'"
    ):
        expert.predict(o, agent="z")


def test_expert_acts_in_game_coordinates_on_the_nonlinear_robots():
    from ilqg_envs.envs.unicycle_env import UnicycleRobotsEnv

    env = UnicycleRobotsEnv()
    expert = InverseLQGExpert.from_strategy(env)
    truth = StrategyPolicy(env)
    obs, _ = env.reset(seed=4)
    while env.agents:
        a, b = expert.act(obs), truth.act(obs)
        for k in a:
            np.testing.assert_allclose(a[k], b[k], atol=1e-5)
        obs, *_ = env.step(a)
    # transfer: the identified costs re-solved on the fabric surface's game
    from ilqg_envs.wrappers import SurfaceSwitch

    fab = SurfaceSwitch(UnicycleRobotsEnv(), "fabric")
    moved = expert.transfer(fab)
    np.testing.assert_array_equal(moved.game.dynamics.B_all, fab.game.dynamics.B_all)
    assert moved.game.costs is expert.game.costs
    # an equilibrium of the identified costs on the new dynamics: no player gains by deviating
    assert np.all(
        np.abs(nash_gap(moved.game, moved.strategy))
        < 1e-7 * np.abs(expected_costs(moved.game, moved.strategy))
    )
    # and it differs from the equilibrium on the lab floor (the surface matters)
    assert np.abs(moved.strategy.K_all - expert.strategy.K_all).max() > 1e-3
    # a perturbed nonlinear world keeps its nominal game: the transfer takes the wrapper's perturbed dynamics
    from ilqg_envs.wrappers import DynamicsPerturbation

    pert = DynamicsPerturbation(UnicycleRobotsEnv(), 0.05, seed=1)
    np.testing.assert_array_equal(
        expert.transfer(pert).game.dynamics.B_all, pert.perturbed_dynamics.B_all
    )
    assert expert.transfer(pert).view.coordinates == "deviation"


# ---------------------------------------------------------------------------------------------
# metrics


def test_mean_se_and_errors():
    x = np.array([[1.0, 2.0], [3.0, 6.0], [5.0, 10.0]])
    m, se = mean_se(x)
    np.testing.assert_allclose(m, [3.0, 6.0])
    np.testing.assert_allclose(se, [2.0 / np.sqrt(3), 4.0 / np.sqrt(3)])
    with pytest.raises(InsufficientDataError, match=r"x: expected at least 2 samples along axis 0"):
        mean_se(np.ones((1, 2)))


def test_affine_fit_recovers_a_known_strategy():
    game = make_paper_linear_env(constrained=False).game
    rng = np.random.default_rng(0)
    T, n = game.T, game.n_states
    s = AffineStrategy(
        [rng.standard_normal((T, 1, n)) * 0.3 for _ in range(3)],
        [rng.standard_normal((T, 1)) for _ in range(3)],
    )
    ro = simulate(game, s, 12, seed=1)
    fit = fit_affine_strategy(ro.states, np.concatenate(ro.inputs, axis=-1), game.input_dims)
    np.testing.assert_allclose(fit.strategy.K_all, s.K_all, atol=1e-8)
    np.testing.assert_allclose(fit.strategy.alpha_all, s.alpha_all, atol=1e-8)
    assert fit.relative_residual.max() < 1e-10
    with pytest.raises(
        InsufficientDataError, match=r"states: expected at least n \+ 2 = 5 episodes"
    ):
        fit_affine_strategy(ro.states[:4], np.concatenate(ro.inputs, axis=-1)[:4], game.input_dims)


def test_evaluate_policy_reports_gap_and_exact_nash_gap():
    env = make_paper_linear_env(constrained=False, dtype=np.float64)
    game = env.game
    nash = equilibrium_strategy(game)
    rep = evaluate_policy(env, StrategyPolicy(env), "nash", n_episodes=400, seed=0)
    assert np.all(np.abs(rep.gap_to_nash) < 4 * rep.gap_se)
    assert np.all(np.abs(rep.nash_gap) < 1e-6)
    np.testing.assert_allclose(rep.nash_return, -expected_costs(game, nash))
    # a deliberately worse profile: player 0 under-reacts
    worse = AffineStrategy([nash.K[0] * 0.3, nash.K[1], nash.K[2]], nash.alpha)
    rep2 = evaluate_policy(env, StrategyPolicy(env, worse), "worse", n_episodes=50, seed=0)
    np.testing.assert_allclose(rep2.nash_gap, nash_gap(game, worse), rtol=1e-6, atol=1e-9)
    assert rep2.nash_gap[0] > 0.1
    rows = rep2.rows()
    assert len(rows) == 3 and rows[0]["baseline"] == "worse" and rows[0]["agent"] == "agent_0"


def test_evaluate_policy_never_reports_a_negative_nash_gap_on_a_constrained_game():
    """A best response cannot cost more than the policy: a solver failure must surface as an error note."""
    env = make_paper_linear_env(constrained=True)
    rep = evaluate_policy(env, StrategyPolicy(env), "gne", n_episodes=50, seed=0)
    if rep.nash_gap is None:
        assert rep.extra["nash_gap_error"]
    else:
        assert np.all(rep.nash_gap > -1e-6 * np.maximum(1.0, np.abs(rep.return_mean)))


def test_nash_reference_monte_carlo_on_a_nonlinear_env():
    from ilqg_envs.envs.unicycle_env import UnicycleRobotsEnv

    ref = nash_reference(UnicycleRobotsEnv(), n_episodes=50, seed=0)
    assert not ref.exact and np.all(ref.se > 0)
    lin = -expected_costs(UnicycleRobotsEnv().game, equilibrium_strategy(UnicycleRobotsEnv().game))
    assert np.all(
        np.abs(ref.mean - lin) < 0.05 * np.abs(lin)
    )  # the robots are nearly linear on the lab floor


# ---------------------------------------------------------------------------------------------
# models: SAC, shared, saving, logs


def test_sac_shared_saving_and_logs(tmp_path):
    env_fn = lambda: LQGameParallelEnv(one_player_game(T=5))  # noqa: E731
    tm = train_single_agent(
        env_fn,
        "agent_0",
        algo="SAC",
        total_timesteps=120,
        n_envs=1,
        seed=0,
        log_dir=tmp_path / "sac",
        save_path=tmp_path / "sac_model",
        algo_kwargs=dict(learning_starts=50, batch_size=32),
    )
    ts, rew = read_training_curve(tmp_path / "sac")
    assert len(ts) >= 1 and np.all(np.isfinite(rew))
    loaded = TrainedModel.load(tmp_path / "sac_model.zip")
    obs, _ = env_fn().reset(seed=0)
    np.testing.assert_array_equal(
        loaded.act("agent_0", obs["agent_0"]), tm.act("agent_0", obs["agent_0"])
    )
    assert loaded.algo == "SAC" and loaded.agents == ("agent_0",)
    if __import__("importlib").util.find_spec("tensorboard") is not None:
        assert list((tmp_path / "sac").glob("events.out.tfevents.*"))
    sh = train_shared(
        lambda: make_paper_linear_env(constrained=False),
        "PPO",
        192,
        seed=0,
        n_copies=1,
        algo_kwargs=dict(n_steps=32, batch_size=32, n_epochs=1),
    )
    assert sh.agent_index and sh.agents == ("agent_0", "agent_1", "agent_2")
    pol = joint_policy(sh)
    paper_obs, _ = make_paper_linear_env(constrained=False).reset(seed=0)
    assert pol["agent_2"]("agent_2", paper_obs["agent_2"]).shape == (1,)
    with pytest.raises(ConfigError, match=r"algo: expected one of \['PPO', 'SAC'\], found 'DQN'"):
        train_single_agent(env_fn, 0, algo="DQN")
    with pytest.raises(
        FileFormatError,
        match=r"path: expected the sidecar .*nothing.json written by TrainedModel.save",
    ):
        TrainedModel.load(tmp_path / "nothing")
    with pytest.raises(
        FileFormatError, match=r"log_dir: expected .*progress.csv \(an SB3 CSV log\)"
    ):
        read_training_curve(tmp_path / "nowhere")
    with pytest.raises(
        ConfigError, match=r"agents: expected the env's agents together with fallback="
    ):
        joint_policy(tm, fallback=lambda a, o, t: 0.0)


# ---------------------------------------------------------------------------------------------
# scripts (--quick)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["benchmark_reward_recovery", "benchmark_transfer"])
def test_benchmark_scripts_quick(name, tmp_path):
    import importlib
    import json

    mod = importlib.import_module(f"baselines.experiments.{name}")
    rows = mod.main(["--quick", "--no-progress", "--out", str(tmp_path)])
    assert list(tmp_path.glob("*.csv")) and list(tmp_path.glob("*.png"))
    (js,) = tmp_path.glob("*.json")
    data = json.loads(js.read_text())
    assert data["metadata"]["config"]["quick"] is True and data["rows"] == json.loads(
        json.dumps(rows)
    )
