"""Intersection scenario and its linear / nonlinear envs, against independent oracles.

Oracles: the closed-form solution of the unicycle under constant inputs, central finite differences
of the RK4 step and of the true cost along nonlinear rollouts, a fine-step integration of the
frozen linear ODE, the game's own Q, l, R written out, and collision-free crossing on the nonlinear
model.
"""

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test
from scipy.integrate import solve_ivp

from ilqg_envs.envs.intersection_env import (
    IntersectionNonlinearEnv,
    lq_action_fn,
    make_intersection_linear_env,
)
from ilqg_envs.envs.registry import make
from ilqg_envs.errors import ConfigError, GameDimensionError, InvalidActionError
from ilqg_envs.scenarios.intersection import (
    IntersectionConfig,
    expm_jacobians,
    intersection_game,
    intersection_scenario,
    pair_distances,
    rk4_jacobians,
    rk4_step,
    rollout,
    stage_costs,
)

DT = 0.2


@pytest.fixture(scope="module")
def sc():
    return intersection_scenario()


def random_states(rng, k):
    s = np.column_stack(
        [
            rng.uniform(-3, 3, k),
            rng.uniform(-3, 3, k),
            rng.uniform(-np.pi, np.pi, k),
            rng.uniform(-0.5, 2.5, k),
        ]
    )
    u = np.column_stack([rng.uniform(-1.5, 1.5, k), rng.uniform(-2, 2, k)])
    return s, u


def exact_flow(s, u, h):
    """Closed-form unicycle solution for constant (omega, a) != 0 over time h (independent of RK4)."""
    px, py, th, v = s
    w, a = u
    prim = lambda t: np.exp(1j * (th + w * t)) * ((v + a * t) / (1j * w) + a / w**2)  # noqa: E731
    z = prim(h) - prim(0.0)
    return np.array([px + z.real, py + z.imag, th + w * h, v + a * h])


# ------------------------------------------------------------------------------------------------
# the model


def test_rk4_step_matches_closed_form_flow_to_fifth_order():
    rng = np.random.default_rng(0)
    s, u = random_states(rng, 40)
    u[:, 0] = np.where(np.abs(u[:, 0]) < 0.05, 0.3, u[:, 0])
    for h, tol in ((DT, 2e-4), (DT / 2, 2e-4 / 32)):
        errs = [
            np.abs(rk4_step(s[k], u[k], h) - exact_flow(s[k], u[k], h)).max() for k in range(40)
        ]
        assert max(errs) < tol, (h, max(errs))
    # and against a tight adaptive integrator of the ODE itself
    k = 3
    sol = solve_ivp(
        lambda t, y: [y[3] * np.cos(y[2]), y[3] * np.sin(y[2]), u[k, 0], u[k, 1]],
        (0, DT),
        s[k],
        rtol=1e-12,
        atol=1e-12,
    )
    assert np.allclose(sol.y[:, -1], exact_flow(s[k], u[k], DT), atol=1e-10)
    assert np.allclose(rk4_step(s[k], u[k], DT), sol.y[:, -1], atol=2e-4)


def test_rk4_jacobians_match_central_finite_differences():
    rng = np.random.default_rng(1)
    s, u = random_states(rng, 10)
    A, B = rk4_jacobians(s, u, DT)
    eps = 1e-6
    for k in range(10):
        for j in range(4):
            e = np.zeros(4)
            e[j] = eps
            fd = (rk4_step(s[k] + e, u[k], DT) - rk4_step(s[k] - e, u[k], DT)) / (2 * eps)
            assert np.allclose(A[k][:, j], fd, atol=1e-8)
        for j in range(2):
            e = np.zeros(2)
            e[j] = eps
            fd = (rk4_step(s[k], u[k] + e, DT) - rk4_step(s[k], u[k] - e, DT)) / (2 * eps)
            assert np.allclose(B[k][:, j], fd, atol=1e-8)


def test_expm_jacobians_are_the_exact_zero_order_hold_of_the_frozen_linearisation():
    rng = np.random.default_rng(2)
    s, u = random_states(rng, 5)
    A, B = expm_jacobians(s, u, DT)
    for k in range(5):
        th, v = s[k, 2], s[k, 3]
        J = np.zeros((4, 4))
        J[0, 2], J[0, 3], J[1, 2], J[1, 3] = -v * np.sin(th), np.cos(th), v * np.cos(th), np.sin(th)
        Bc = np.zeros((4, 2))
        Bc[2, 0] = Bc[3, 1] = 1.0
        y0, du = rng.standard_normal(4), rng.standard_normal(2)
        sol = solve_ivp(lambda t, y: J @ y + Bc @ du, (0, DT), y0, rtol=1e-12, atol=1e-12)
        assert np.allclose(A[k] @ y0 + B[k] @ du, sol.y[:, -1], atol=1e-9)
    # the two discretisations agree to O(dt^2) of the input size
    A2, B2 = rk4_jacobians(s, u, DT)
    assert np.abs(A - A2).max() < 0.1 and np.abs(B - B2).max() < 0.05


def test_theta_and_v_rows_are_exact_integrators(sc):
    """theta and v are pure integrators of the inputs in the linearised model (as in the nonlinear one)."""
    A, B = sc.game.dynamics.A, sc.game.dynamics.B
    for i in range(3):
        rows = [4 * i + 2, 4 * i + 3]
        want_A = np.zeros((2, 12))
        want_A[0, rows[0]] = want_A[1, rows[1]] = 1.0
        assert np.allclose(A[:, rows], want_A, atol=1e-14)
        assert np.allclose(B[i][:, rows], DT * np.eye(2), atol=1e-14)


def test_stage_costs_written_out():
    cfg = IntersectionConfig()
    s = np.array([[3.9, -1.0, np.pi, 1.0], [3.0, -0.5, 0.0, 0.5], [-1.0, 4.2, -np.pi / 2, 2.0]])
    u = np.array([[0.1, -0.2], [0.0, 0.3], [0.5, 0.0]])
    c = stage_costs(cfg, 25, s, u)
    g = np.array(cfg.goals)
    w = np.array([100.0, 100.0, 80.0, 1.0])
    d01 = np.hypot(0.9, 0.5)
    assert np.isclose(c["goal"][0], np.sum(w * (s[0] - g[0]) ** 2))
    assert np.isclose(c["input"][2], 200 * 0.25)
    assert np.isclose(c["speed"][2], 50 * 4.0)
    assert np.isclose(c["wall"][0], 0.04 * 0.4**2) and np.isclose(c["wall"][2], 0.04 * 0.7**2)
    assert np.isclose(c["proximity"][0], 500 * (2.0 - d01) ** 2)  # car 2 is 4+ m away
    assert np.isclose(c["proximity"][1], 500 * (2.0 - d01) ** 2)
    assert np.isclose(
        c["total"][1],
        c["goal"][1] + c["input"][1] + c["speed"][1] + c["wall"][1] + c["proximity"][1],
    )
    assert np.all(stage_costs(cfg, 20, s, u)["goal"] == 0.0)  # goal tracking only for k > 20


# ------------------------------------------------------------------------------------------------
# the LQ game


def test_game_is_in_a_form_the_core_accepts(sc):
    g = sc.game
    assert (g.T, g.n_states, g.n_players, g.input_dims) == (50, 12, 3, (2, 2, 2))
    assert not g.is_constrained
    np.testing.assert_allclose(
        g.dynamics.mu0, -sc.shift[0], atol=1e-12
    )  # the starts: x_bar_0 + s_0 + mu0
    assert np.allclose(g.dynamics.Sigma0, 0.01 * np.eye(12))
    assert np.allclose(g.dynamics.W, 1e-4 * np.eye(12))
    for i in range(3):
        assert np.linalg.eigvalsh(g.costs.Q[i]).min() > -1e-9
        assert np.allclose(g.costs.R[i], 200 * np.eye(2))
    info = sc.reference_info
    assert info.converged and info.residual < 1e-5
    assert np.allclose(sc.linearisation_car_states[0], np.array(IntersectionConfig().starts))
    np.testing.assert_allclose(
        sc.to_absolute(0, g.dynamics.mu0), np.ravel(IntersectionConfig().starts), atol=1e-12
    )
    # the linearisation trajectory is a rollout of its inputs on the nonlinear model
    assert np.allclose(
        rollout(sc.linearisation_car_states[0], sc.linearisation_car_inputs, DT),
        sc.linearisation_car_states,
        atol=1e-12,
    )
    # the game's coordinates are re-centred: origin x_bar + s, inputs absolute
    np.testing.assert_allclose(sc.reference_states, sc.linearisation_states + sc.shift, atol=1e-12)
    assert not sc.reference_inputs.any()


def _lq_cost_gradient(game, i, z, v):
    """d/dv of player i's LQ cost along the game trajectory (z (T+1, n), v (T, M)), via an adjoint:
    the cost is sum_k z_{k+1}'Q_k z_{k+1} + l_k'z_{k+1} + v^i_k'R v^i_k."""
    A, B_all = game.dynamics.A, game.dynamics.B_all
    Q, l, R = game.costs.Q[i], game.costs.l[i], game.costs.R[i]
    sl = game.dynamics.input_slices[i]
    T = game.T
    grad = np.zeros((T, B_all.shape[-1]))
    lam = np.zeros(game.n_states)
    for k in range(T - 1, -1, -1):
        lam = lam + l[k] + 2.0 * Q[k] @ z[k + 1]  # d cost / d z_{k+1}
        grad[k] = B_all[k].T @ lam
        grad[k, sl] += 2.0 * R[k] @ v[k, sl]
        lam = A[k].T @ lam
    return grad


@pytest.mark.parametrize("player", [0, 2])
def test_lq_game_is_the_first_order_expansion_of_the_nonlinear_game(sc, player):
    """The gradient of player i's true cost along the RK4 rollout, w.r.t. every input, equals the
    LQ game's at the same trajectory in its coordinates, z = x_bar - (x_bar + s) = -s and v = u_bar
    (this checks A_t, B_t, Q, every linear cost term and the re-centring)."""
    cfg = sc.config
    T = cfg.horizon
    eps = 1e-5
    M = 6
    base = sc.linearisation_inputs
    E = np.eye(T * M).reshape(T * M, T, M) * eps
    U = np.concatenate([base + E, base - E]).reshape(2 * T * M, T, 3, 2)
    X = rollout(
        np.broadcast_to(sc.linearisation_car_states[0], (2 * T * M, 3, 4)),
        np.moveaxis(U, 1, 0),
        cfg.dt,
    )
    total = np.zeros(2 * T * M)
    for k in range(T):
        total += stage_costs(cfg, k + 1, X[k + 1], np.moveaxis(U, 1, 0)[k])["total"][:, player]
    fd = ((total[: T * M] - total[T * M :]) / (2 * eps)).reshape(T, M)
    lq = _lq_cost_gradient(
        sc.game,
        player,
        sc.to_deviation(slice(None), sc.linearisation_states),
        sc.to_input_deviation(slice(None), sc.linearisation_inputs),
    )
    assert np.abs(fd - lq).max() < 1e-4 * max(1.0, np.abs(lq).max())


def test_quadratic_terms_are_half_the_hessian_and_gauss_newton_for_proximity():
    """Q = (1/2) Hessian of the stage cost for the quadratic terms; for the proximity term Q is the
    Gauss-Newton part r r' of the residual r(x) = sqrt(w) (d - |p_i - p_j|) (finite differences)."""
    cfg = IntersectionConfig()
    base = intersection_scenario()
    k = 30  # weights x_31: goal tracking on; find a time where a proximity term is active
    ref = base.linearisation_car_states
    X = ref[k + 1]
    no_prox = intersection_scenario(
        reference=(ref, base.linearisation_inputs), proximity_weight=0.0
    )
    f = lambda x: stage_costs(no_prox.config, k + 1, x.reshape(3, 4), np.zeros((3, 2)))["total"]  # noqa: E731
    x0 = X.reshape(-1)
    h = 1e-4
    H = np.zeros((3, 12, 12))
    for a in range(12):
        for b in range(12):
            ea, eb = np.eye(12)[a] * h, np.eye(12)[b] * h
            H[:, a, b] = (f(x0 + ea + eb) - f(x0 + ea - eb) - f(x0 - ea + eb) + f(x0 - ea - eb)) / (
                4 * h * h
            )
    for i in range(3):
        assert np.allclose(no_prox.game.costs.Q[i][k], 0.5 * H[i], atol=1e-3)
    # proximity: a time and car i with exactly one active proximity term (with car j)
    pairs = [(0, 1), (0, 2), (1, 2)]
    D = cfg.proximity_distance
    d = pair_distances(ref[1:])  # (T, 3)
    hits = [
        (kk, p)
        for kk in range(cfg.horizon)
        for p in range(3)
        if d[kk, p] < D
        and d[kk, [q for q in range(3) if pairs[p][0] in pairs[q] and q != p][0]] >= D
    ]
    assert hits
    kk, p = hits[len(hits) // 2]
    i, j = pairs[p]
    xk = ref[kk + 1].reshape(-1)

    def resid(x):
        s = x.reshape(3, 4)
        return np.sqrt(cfg.proximity_weight) * (D - np.linalg.norm(s[i, :2] - s[j, :2]))

    g = np.array([(resid(xk + e) - resid(xk - e)) / 2e-6 for e in np.eye(12) * 1e-6])
    Q_prox = base.game.costs.Q[i][kk] - no_prox.game.costs.Q[i][kk]
    assert np.allclose(Q_prox, np.outer(g, g), atol=1e-5 * np.abs(Q_prox).max())
    assert np.abs(Q_prox).max() > 1.0


def test_nash_crosses_without_collision_on_the_nonlinear_model(sc):
    cfg = sc.config
    goals = np.array(cfg.goals)
    x = sc.rollout_strategy()  # noise-free, from the starts
    assert pair_distances(x).min() > cfg.collision_distance + 0.3
    assert np.abs(x[-1, :, :2] - goals[:, :2]).max() < 0.1
    # every car crosses the others' lanes: car 3 passes from y > 1 to y < -1, cars 1/2 pass x = -1
    assert (
        x[0, 2, 1] > 1
        and x[-1, 2, 1] < -1
        and x[0, 0, 0] > -1 > x[-1, 0, 0]
        and x[0, 1, 0] < -1 < x[-1, 1, 0]
    )
    noisy = sc.rollout_strategy(n_rollouts=300, seed=5)  # x_0 std 0.1, process noise 0.01
    assert pair_distances(noisy).min() > cfg.collision_distance
    assert np.abs(noisy[:, -1, :, :2] - goals[:, :2]).max() < 0.6


def test_expm_discretisation_also_crosses():
    sc = intersection_scenario(discretisation="expm")
    assert sc.reference_info.converged
    x = sc.rollout_strategy()
    assert pair_distances(x).min() > sc.config.collision_distance + 0.3


def test_linear_prediction_error_is_second_order_in_the_initial_deviation(sc):
    """Closed loop under the Nash policy from x_0 = start + delta z: the linear game predicts the
    nonlinear trajectory's deviation to O(delta^2)."""
    strat = sc.nash_strategy()
    K, alpha = strat.K_all, strat.alpha_all
    A, B = sc.game.dynamics.A, sc.game.dynamics.B_all
    z = np.random.default_rng(3).standard_normal(12)
    errs = []
    for delta in (0.04, 0.02):
        x = sc.linearisation_states[0] + delta * z
        dx = sc.to_deviation(0, x)  # the game's state
        err = 0.0
        for t in range(sc.T):
            x = rk4_step(x.reshape(3, 4), sc.controller(strat)(t, x.reshape(3, 4)), DT).reshape(-1)
            dx = (A[t] - B[t] @ K[t]) @ dx - B[t] @ alpha[t]
            err = max(err, np.abs(x - sc.to_absolute(t + 1, dx)).max())
        errs.append(err)
    assert 3.0 < errs[0] / errs[1] < 5.0


def test_config_and_reference_validation():
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['proximity_wieght'\]"):
        intersection_scenario(proximity_wieght=1.0)
    with pytest.raises(
        ConfigError, match="discretisation: expected 'rk4' or 'expm', found 'euler'"
    ):
        IntersectionConfig(discretisation="euler")
    with pytest.raises(ConfigError, match="dt: expected a finite number > 0, found -0.1"):
        IntersectionConfig(dt=-0.1)
    with pytest.raises(
        ConfigError, match=r"goals: expected shape \(3, 4\) \(as starts\), found \(2, 4\)"
    ):
        IntersectionConfig(goals=[[0, 0, 0, 0]] * 2)
    with pytest.raises(ConfigError, match="pass either config= or keyword overrides"):
        intersection_scenario(config=IntersectionConfig(), dt=0.1)
    with pytest.raises(
        GameDimensionError,
        match=r"reference states: expected shape \(51, 3, 4\) or \(51, 12\), found \(50, 3, 4\)",
    ):
        intersection_scenario(reference=(np.zeros((50, 3, 4)), np.zeros((50, 3, 2))))
    assert intersection_game() is intersection_scenario().game  # cached per configuration


def test_non_convergence_is_reported():
    with pytest.warns(RuntimeWarning, match="did not converge in 2 iterations"):
        sc = intersection_scenario(ilq_max_iterations=2)
    assert not sc.reference_info.converged and sc.reference_info.residual > 1e-3


# ------------------------------------------------------------------------------------------------
# the envs

ENV_IDS = ["ilqg/IntersectionLinear-v0", "ilqg/IntersectionNonlinear-v0"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pettingzoo_api_and_seed_tests(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports problems as warnings
        parallel_api_test(make(env_id), num_cycles=60)
        parallel_seed_test(lambda: make(env_id), num_cycles=60)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_episode_different_seed_differs(env_id):
    def episode(seed):
        env = make(env_id)
        obs, _ = env.reset(seed=seed)
        env.action_space("agent_0").seed(0)
        out = [obs["agent_1"]]
        for _ in range(10):
            obs, rew, *_ = env.step({a: np.full(2, 0.1, np.float32) for a in env.agents})
            out.append(np.r_[obs["agent_1"], rew["agent_2"]])
        return np.concatenate(out)

    assert np.array_equal(episode(7), episode(7))
    assert not np.allclose(episode(7), episode(8))


def test_nonlinear_env_transition_is_the_rk4_step_and_rewards_are_the_stage_costs(sc):
    env = IntersectionNonlinearEnv(scenario=sc, reward="true")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    x = env.trajectory()[0][-1]
    for t in range(8):
        u = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        _, rew, _, _, info = env.step({f"agent_{i}": u[i] for i in range(3)})
        x1 = env.trajectory()[0][-1]
        w = env._w[t]  # the episode's noise draw (common random numbers)
        assert np.allclose(
            x1, rk4_step(x.reshape(3, 4), u.astype(float), DT).reshape(-1) + w, atol=1e-12
        )
        c = stage_costs(sc.config, t + 1, x1.reshape(3, 4), u.astype(float))
        for i in range(3):
            assert np.isclose(rew[f"agent_{i}"], -c["total"][i], rtol=1e-12)
            assert np.isclose(info[f"agent_{i}"]["proximity_cost"], c["proximity"][i])
        x = x1


def test_nonlinear_env_lq_reward_is_the_game_stage_cost_of_the_deviation(sc):
    env = IntersectionNonlinearEnv(scenario=sc)  # reward="lq"
    env.reset(seed=1)
    g = sc.game
    ref_x, ref_u = sc.reference_states.reshape(51, 12), sc.reference_inputs.reshape(50, 6)
    rng = np.random.default_rng(1)
    for t in range(5):
        u = (ref_u[t] + 0.1 * rng.standard_normal(6)).astype(np.float32)
        _, rew, *_ = env.step({f"agent_{i}": u[2 * i : 2 * i + 2] for i in range(3)})
        dx, du = env.trajectory()[0][-1] - ref_x[t + 1], u.astype(float) - ref_u[t]
        for i in range(3):
            want = (
                dx @ g.costs.Q[i][t] @ dx
                + g.costs.l[i][t] @ dx
                + du[2 * i : 2 * i + 2] @ g.costs.R[i][t] @ du[2 * i : 2 * i + 2]
            )
            assert np.isclose(-rew[f"agent_{i}"], want, rtol=1e-10, atol=1e-10)


def test_lq_policy_in_both_envs_follows_the_reference_without_noise(sc):
    """Noise-free: the Nash policy keeps the linear env at dx = 0 and the nonlinear env on the
    reference (which is a nonlinear rollout), with no collision reported."""
    quiet = intersection_scenario(
        reference=(sc.linearisation_states, sc.linearisation_inputs), initial_std=0.0, noise_std=0.0
    )
    lin = make_intersection_linear_env(scenario=quiet)
    nl = IntersectionNonlinearEnv(scenario=quiet)
    for env in (lin, nl):
        obs, _ = env.reset(seed=0)
        act = lq_action_fn(env)
        while env.agents:
            obs, rew, term, trunc, info = env.step(act(obs))
            assert not any(i["collision"] for i in info.values()) if env is nl else True
    xs_lin = lin.trajectory()[0]
    xs_nl = nl.trajectory()[0]
    assert np.abs(quiet.to_absolute(slice(None), xs_lin) - sc.linearisation_states).max() < 1e-4
    assert np.abs(xs_nl - sc.linearisation_states).max() < 1e-4
    # and the scenario's own rollout of the same policy agrees
    assert np.abs(quiet.rollout_strategy().reshape(51, 12) - xs_nl).max() < 1e-4


def test_initial_state_is_drawn_around_the_starts_for_any_reference(sc):
    shifted = sc.linearisation_car_states + np.array([0.3, -0.2, 0.05, 0.1])
    other = intersection_scenario(reference=(shifted, sc.linearisation_inputs), noise_std=0.0)
    starts = np.array(other.config.starts).reshape(-1)
    np.testing.assert_allclose(other.to_absolute(0, other.game.dynamics.mu0), starts, atol=1e-12)
    env = IntersectionNonlinearEnv(scenario=other)
    x0 = np.array([env.reset(seed=s)[0]["agent_0"][:12] for s in range(400)])
    assert np.abs(x0.mean(axis=0) - starts).max() < 4 * 0.1 / np.sqrt(400)
    assert np.allclose(x0.std(axis=0), 0.1, rtol=0.15)


def test_nash_policy_in_the_noisy_nonlinear_env_never_collides(sc):
    env = IntersectionNonlinearEnv(scenario=sc)
    act = lq_action_fn(env)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        dmin = np.inf
        while env.agents:
            obs, _, _, _, info = env.step(act(obs))
            dmin = min(dmin, min(i["min_distance"] for i in info.values()))
        assert dmin > sc.config.collision_distance


@pytest.mark.parametrize("maker", [make_intersection_linear_env, IntersectionNonlinearEnv])
@pytest.mark.parametrize(
    "bad, match",
    [
        ({"agent_0": np.zeros(2), "agent_1": np.zeros(2)}, "missing action for agent 'agent_2'"),
        (
            {
                "agent_0": np.zeros(2),
                "agent_1": np.zeros(2),
                "agent_2": np.zeros(2),
                "agent_9": np.zeros(2),
            },
            "unknown agent 'agent_9'",
        ),
        (
            {"agent_0": np.zeros(3), "agent_1": np.zeros(2), "agent_2": np.zeros(2)},
            r"expected shape \(2,\), found \(3,\)",
        ),
        (
            {"agent_0": np.zeros(2), "agent_1": np.array([0.0, np.nan]), "agent_2": np.zeros(2)},
            "expected finite values, found nan",
        ),
    ],
)
def test_bad_actions_raise_before_any_state_change(sc, maker, bad, match):
    env = maker(scenario=sc)
    env.reset(seed=3)
    env.step({a: np.zeros(2, np.float32) for a in env.agents})
    before, t = env.state().copy(), env.t
    with pytest.raises(InvalidActionError, match=match):
        env.step(bad)
    assert env.t == t and np.array_equal(env.state(), before)
    env.step({a: np.zeros(2, np.float32) for a in env.agents})  # still usable
    assert env.t == t + 1


def check_frames_change(env, size, steps=10):
    """Frames at reset and after ``steps`` Nash steps: (size, size, 3) uint8, not black or blank, different."""
    env.reset(seed=0)
    f0 = env.render()
    act = lq_action_fn(env)
    for _ in range(steps):
        env.step(act())
    f1 = env.render()
    for f in (f0, f1):
        assert f.shape == (size, size, 3) and f.dtype == np.uint8
        assert f.mean() > 40 and f.std() > 10
    assert np.abs(f1.astype(int) - f0).sum() > 1000


@pytest.mark.parametrize("maker", [make_intersection_linear_env, IntersectionNonlinearEnv])
def test_rgb_frames_are_images_that_change(sc, maker):
    check_frames_change(maker(scenario=sc, render_mode="rgb_array", render_size=200), 200)


def test_env_option_errors(sc):
    with pytest.raises(
        ConfigError, match=r"reward: expected one of \['lq', 'true'\], found 'cost'"
    ):
        IntersectionNonlinearEnv(scenario=sc, reward="cost")
    with pytest.raises(ConfigError, match="scenario: given together with scenario options"):
        IntersectionNonlinearEnv(scenario=sc, noise_std=0.0)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['colour'\]"):
        make_intersection_linear_env(colour="red")
    with pytest.raises(ConfigError, match="env: expected an intersection env"):
        lq_action_fn(make("ilqg/LinearGaussian-v0"))


# ------------------------------------------------------------------------------------------------
# costs bounded below (the re-centred expansion)


def test_costs_are_bounded_below_for_every_player_and_time(sc):
    from ilqg_envs.scenarios import check_bounded_below

    rep = check_bounded_below(sc.game)
    assert rep.bounded and np.all(np.isfinite(rep.lower_bound))
    for i in range(3):  # independently: Q PSD, and l = Q y solvable (least squares residual ~ 0)
        for t in range(sc.T):
            Q, l = sc.game.costs.Q[i][t], sc.game.costs.l[i][t]
            assert np.linalg.eigvalsh(Q).min() > -1e-9
            y = np.linalg.lstsq(Q, l, rcond=None)[0]
            assert np.linalg.norm(Q @ y - l) <= 1e-8 * max(1.0, np.linalg.norm(l))


def _best_response_with_linear_input_term(A, B, slices, i, K_all, alpha_all, Q, l, R, r):
    """Player i's best response (K, a), du^i = -K dx - a, to the others' affine strategies, for the
    cost sum_k dx_{k+1}'Q_k dx_{k+1} + l_k'dx_{k+1} + du_k'R_k du_k + 2 r_k'du_k on
    dx_{k+1} = A_k dx_k + sum_j B^j_k du^j_k: a dynamic programme written out here (the oracle)."""
    T, n = A.shape[0], A.shape[1]
    si = slices[i]
    P, p = np.zeros((n, n)), np.zeros(n)
    K, a = np.zeros((T, si.stop - si.start, n)), np.zeros((T, si.stop - si.start))
    for k in range(T - 1, -1, -1):
        others = [s_ for j, s_ in enumerate(slices) if j != i]
        Abar = A[k] - sum(B[k][:, s_] @ K_all[k][s_] for s_ in others)
        c = -sum(B[k][:, s_] @ alpha_all[k][s_] for s_ in others)
        Bi = B[k][:, si]
        S, q = Q[k] + P, l[k] + p
        H = R[k] + Bi.T @ S @ Bi
        K[k] = np.linalg.solve(H, Bi.T @ S @ Abar)
        a[k] = np.linalg.solve(H, Bi.T @ S @ c + 0.5 * Bi.T @ q + r[k])
        F, e = Abar - Bi @ K[k], c - Bi @ a[k]
        P = F.T @ S @ F + K[k].T @ R[k] @ K[k]
        p = 2.0 * F.T @ S @ e + F.T @ q + 2.0 * K[k].T @ R[k] @ a[k] - 2.0 * K[k].T @ r[k]
    return K, a


def test_equilibrium_is_a_best_response_under_the_true_expanded_cost(sc):
    """The equilibrium of the re-centred game, written in (dx, du) = (x - x_bar, u - u_bar), is every
    player's best response for the second-order model of its true cost in (dx, du), which keeps the
    linear input term 2 u_bar'R du that eq. (2) cannot hold."""
    from ilqg_envs.scenarios.intersection import cost_expansion

    Q, l, R = cost_expansion(sc.config, sc.linearisation_car_states, sc.linearisation_car_inputs)
    st = sc.deviation_strategy()
    d = sc.game.dynamics
    B = d.B_all
    for i, s_ in enumerate(d.input_slices):
        r = np.einsum("tab,tb->ta", R[i], sc.linearisation_inputs[:, s_])
        K, a = _best_response_with_linear_input_term(
            d.A, B, d.input_slices, i, st.K_all, st.alpha_all, Q[i], l[i], R[i], r
        )
        np.testing.assert_allclose(K, st.K_all[:, s_], atol=1e-7 * max(1.0, np.abs(K).max()))
        np.testing.assert_allclose(a, st.alpha_all[:, s_], atol=1e-7 * max(1.0, np.abs(a).max()))
    assert (
        np.abs(st.alpha_all).max() < 1e-5
    )  # at the converged reference the deviation feed-forward vanishes


def _folded_game(sc):
    """The former expansion (for contrast): the linear input term folded into theta, v through the
    integrator identity du_k = (dy_{k+1} - dy_k) / dt, in (dx, du) coordinates."""
    from ilqg_envs.core.game import QuadraticCosts
    from ilqg_envs.scenarios.intersection import cost_expansion

    cfg = sc.config
    Q, l, R = cost_expansion(cfg, sc.linearisation_car_states, sc.linearisation_car_inputs)
    l = l.copy()
    us = sc.linearisation_car_inputs
    for i in range(3):
        g = 2.0 * cfg.input_weight * us[:, i] / cfg.dt
        l[i][:, 4 * i + 2 : 4 * i + 4] += g
        l[i][:-1, 4 * i + 2 : 4 * i + 4] -= g[1:]
    return sc.game.replace(costs=QuadraticCosts(list(Q), list(l), list(R)))


def _true_model_cost(sc, dyn, dx_strategy):
    """Expected cost-model value (cost_expansion with the input cost 200 |u_bar + du|^2 kept exactly)
    of a strategy du = -K dx - alpha on dynamics dx_{k+1} = A dx + B du in (dx, du), per player,
    from an exact mean/covariance propagation written out here (constants c_x(x_bar) included)."""
    from ilqg_envs.scenarios.intersection import cost_expansion

    cfg = sc.config
    Q, l, R = cost_expansion(cfg, sc.linearisation_car_states, sc.linearisation_car_inputs)
    ubar = sc.linearisation_inputs
    K, al = dx_strategy.K_all, dx_strategy.alpha_all
    m = np.ravel(cfg.starts) - sc.linearisation_states[0]
    S = dyn.Sigma0.copy()
    J = np.zeros(3)
    for k in range(sc.T):
        mu_u, Su = -K[k] @ m - al[k], K[k] @ S @ K[k].T
        F = dyn.A[k] - dyn.B_all[k] @ K[k]
        m = dyn.A[k] @ m + dyn.B_all[k] @ mu_u
        S = F @ S @ F.T + dyn.W[k]
        cx = stage_costs(cfg, k + 1, sc.linearisation_car_states[k + 1], np.zeros((3, 2)))["total"]
        for i in range(3):
            s_ = slice(2 * i, 2 * i + 2)
            uu = ubar[k, s_] + mu_u[s_]
            J[i] += (
                cx[i]
                + l[i][k] @ m
                + m @ Q[i][k] @ m
                + np.trace(Q[i][k] @ S)
                + uu @ R[i][k] @ uu
                + np.trace(R[i][k] @ Su[s_, s_])
            )
    return J


def test_equilibrium_resolved_on_perturbed_dynamics_gains_nothing_fake(sc):
    """On perturbed dynamics (epsilon = 0.1, uniform) the re-centred game's cost of its re-solved
    equilibrium is the cost model's value of that behaviour (up to the known offsets): the game's
    return is a true return.  The former folded expansion's reported cost of its own re-solved
    equilibrium is off the cost model's value by hundreds (its fold identity needs the nominal
    dynamics), and its costs are not bounded below."""
    from ilqg_envs.core.evaluate import expected_costs
    from ilqg_envs.core.nash import solve_nash
    from ilqg_envs.core.transfer import perturb_dynamics
    from ilqg_envs.scenarios import check_bounded_below

    g = sc.game
    old = _folded_game(sc)
    assert not check_bounded_below(old, raise_error=False).bounded
    lower = check_bounded_below(g).lower_bound.sum(axis=1)
    offsets = sc.stage_cost_offsets.sum(axis=0)
    # nominal dynamics: both formulations are exact for their equilibria (old up to a constant)
    st = solve_nash(g).strategy
    gap_new0 = (
        _true_model_cost(sc, g.dynamics, sc.deviation_strategy(st))
        - expected_costs(g, st)
        - offsets
    )
    st_old = solve_nash(old).strategy
    const_old = _true_model_cost(sc, old.dynamics, st_old) - expected_costs(old, st_old)
    np.testing.assert_allclose(gap_new0, 0.0, atol=1e-6 * np.abs(offsets).max())
    fake = []
    for seed in range(3):
        dyn = perturb_dynamics(g.dynamics, 0.1, kind="uniform", seed=seed)
        gp = g.replace(dynamics=dyn)
        stp = solve_nash(gp).strategy
        Jp = expected_costs(gp, stp)
        assert np.all(Jp >= lower)
        # evaluate in z directly: the game's cost plus the offsets is the cost model's value
        true_new = _true_model_cost_z(sc, gp, stp)
        np.testing.assert_allclose(Jp + offsets, true_new, rtol=1e-9, atol=1e-6)
        op = old.replace(dynamics=dyn)
        stp_old = solve_nash(op).strategy
        fake.append(
            float(
                (expected_costs(op, stp_old) + const_old - _true_model_cost(sc, dyn, stp_old)).sum()
            )
        )
    assert np.mean(np.abs(fake)) > 100.0, fake


def _true_model_cost_z(sc, game, strategy):
    """Expected cost-model value of a strategy of the re-centred game on its dynamics, evaluated on
    absolute quantities: x = x_bar + s + z, u = v (cost_expansion's model around x_bar)."""
    from ilqg_envs.core.evaluate import propagate
    from ilqg_envs.scenarios.intersection import cost_expansion

    cfg = sc.config
    Q, l, R = cost_expansion(cfg, sc.linearisation_car_states, sc.linearisation_car_inputs)
    prop = propagate(game, strategy)
    mz, Sz = prop.mean_states, prop.covariances
    K, al = strategy.K_all, strategy.alpha_all
    J = np.zeros(3)
    for k in range(sc.T):
        m = mz[k + 1] + sc.shift[k + 1]  # E[dx_{k+1}]
        S = Sz[k + 1]
        mu_u, Su = -K[k] @ mz[k] - al[k], K[k] @ Sz[k] @ K[k].T
        cx = stage_costs(cfg, k + 1, sc.linearisation_car_states[k + 1], np.zeros((3, 2)))["total"]
        for i in range(3):
            s_ = slice(2 * i, 2 * i + 2)
            J[i] += (
                cx[i]
                + l[i][k] @ m
                + m @ Q[i][k] @ m
                + np.trace(Q[i][k] @ S)
                + mu_u[s_] @ R[i][k] @ mu_u[s_]
                + np.trace(R[i][k] @ Su[s_, s_])
            )
    return J


def test_game_stage_cost_plus_offset_is_the_true_cost_when_the_cost_is_quadratic(sc):
    """With the non-quadratic terms off (proximity, wall), the true stage cost is exactly quadratic:
    the linear env's reward plus the scenario's offset is minus the true stage cost."""
    exact = intersection_scenario(
        reference=(sc.linearisation_states, sc.linearisation_inputs),
        proximity_weight=0.0,
        wall_weight=0.0,
    )
    env = make_intersection_linear_env(scenario=exact, dtype=np.float64)
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    for t in range(exact.T):
        v = exact.linearisation_inputs[t] + 0.2 * rng.standard_normal(6)  # absolute inputs
        _, rew, *_ = env.step({f"agent_{i}": v[2 * i : 2 * i + 2] for i in range(3)})
        x1 = exact.to_absolute(t + 1, env.state().astype(float))
        c = stage_costs(exact.config, t + 1, x1.reshape(3, 4), v.reshape(3, 2))["total"]
        for i in range(3):
            assert np.isclose(
                -rew[f"agent_{i}"] + exact.stage_cost_offsets[t, i], c[i], rtol=1e-9, atol=1e-7
            )
