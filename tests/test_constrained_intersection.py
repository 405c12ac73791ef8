"""The chance-constrained intersection (the paper's Example 1), against independent oracles.

Oracles: the constraint rows recomputed from the cars' positions; the feedback Nash gains of the
unconstrained game (the dual does not enter them); Monte Carlo rollouts of the linear game under
the generalized equilibrium (violation rate of the linearised collision constraint vs delta).
"""

import numpy as np
import pytest
from scipy.stats import norm

from ilqg_envs import solve_gne
from ilqg_envs.core.evaluate import propagate
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.envs.intersection_env import IntersectionNonlinearEnv, lq_action_fn
from ilqg_envs.envs.registry import make
from ilqg_envs.errors import ConfigError
from ilqg_envs.scenarios import check_bounded_below, intersection_game, intersection_scenario

DELTA = 0.05


@pytest.fixture(scope="module")
def sc():
    return intersection_scenario(constrained=True, delta=DELTA, radius=1.0)


@pytest.fixture(scope="module")
def gne(sc):
    return solve_gne(sc.game)


def _margins(sc, states):
    """n_k'(p^i_k - p^j_k) - r for absolute states (..., T+1, 12), rows pair-major, written out here."""
    lin = sc.linearisation_states.reshape(sc.T + 1, 3, 4)[1:, :, :2]
    x = states[..., 1:, :].reshape(states.shape[:-2] + (sc.T, 3, 4))
    out = []
    for i, j in ((0, 1), (0, 2), (1, 2)):
        nv = lin[:, i] - lin[:, j]
        nv = nv / np.linalg.norm(nv, axis=-1, keepdims=True)
        out.append(np.sum((x[..., i, :2] - x[..., j, :2]) * nv, axis=-1) - 1.0)
    return np.concatenate(out, axis=-1)


def test_configuration(sc):
    g = sc.game
    assert g.is_constrained and g.constraints.n_constraints == 3 * 50
    assert sc.config.proximity_weight == 0.0  # the soft collision cost is off by default
    assert (
        intersection_scenario(constrained=True, proximity_weight=100.0).config.proximity_weight
        == 100.0
    )
    assert intersection_scenario().config.proximity_weight == 500.0
    check_bounded_below(g)
    nz = np.abs(g.constraints.C).sum(axis=2) > 0  # (O, T): row p T + k acts on x_{k+1} only
    assert np.array_equal(nz, np.tile(np.eye(50, dtype=bool), (3, 1)))
    assert np.array_equal(intersection_game(constrained=True).constraints.C, g.constraints.C)
    with pytest.raises(ConfigError, match=r"delta: expected a number in \(0, 0.5\), found 0.7"):
        intersection_scenario(constrained=True, delta=0.7)
    with pytest.raises(ConfigError, match="radius: expected a finite number > 0"):
        intersection_scenario(constrained=True, radius=-1.0)


def test_rows_are_the_tightened_halfplane_of_the_position_difference(sc):
    """g_o(E z) = r + z_{1-delta} sigma_o - n'E[p^i - p^j] for any mean trajectory (here the unconstrained
    equilibrium's), sigma_o from the closed-loop covariance of the Nash gains, both written out."""
    g = sc.game
    un = g.replace(constraints=None)
    st = solve_nash(un).strategy
    mean_z = propagate(un, st).mean_states
    vals = g.constraints.values(mean_z)
    d = g.dynamics
    S = d.Sigma0.copy()
    sig = np.zeros((3, 50))
    lin = sc.linearisation_states.reshape(51, 3, 4)[1:, :, :2]
    for k in range(50):
        F = d.A[k] - d.B_all[k] @ st.K_all[k]
        S = F @ S @ F.T + d.W[k]
        for p, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
            a = np.zeros(12)
            nv = (lin[k, i] - lin[k, j]) / np.linalg.norm(lin[k, i] - lin[k, j])
            a[4 * i : 4 * i + 2], a[4 * j : 4 * j + 2] = nv, -nv
            sig[p, k] = np.sqrt(a @ S @ a)
    want = norm.ppf(1 - DELTA) * sig.reshape(-1) - _margins(sc, sc.to_absolute(slice(None), mean_z))
    np.testing.assert_allclose(vals, want, atol=1e-9)
    np.testing.assert_allclose(sc.chance.sigma, sig, rtol=1e-9)


def test_equilibrium_gains_do_not_depend_on_the_dual(sc, gne):
    st = solve_nash(sc.game.replace(constraints=None)).strategy
    np.testing.assert_allclose(gne.strategy.K_all, st.K_all, atol=1e-9 * np.abs(st.K_all).max())
    assert np.any(gne.active) and np.all(gne.lam[gne.active] > 0)
    assert gne.feasibility_residual < 1e-6 and gne.complementarity_residual < 1e-6 * max(
        1.0, gne.lam.max()
    )


def _linear_rollouts(game, strategy, R, seed):
    """R rollouts (R, T+1, n) of the linear game under an affine strategy, noise from ``seed``."""
    d = game.dynamics
    rng = np.random.default_rng(seed)
    L0, Lw = np.linalg.cholesky(d.Sigma0), np.linalg.cholesky(d.W[0])
    z = d.mu0 + rng.standard_normal((R, game.n_states)) @ L0.T
    out = [z]
    for k in range(game.T):
        u = -z @ strategy.K_all[k].T - strategy.alpha_all[k]
        z = z @ d.A[k].T + u @ d.B_all[k].T + rng.standard_normal(z.shape) @ Lw.T
        out.append(z)
    return np.stack(out, axis=1)


def test_monte_carlo_violation_rate_is_at_most_delta(sc, gne):
    """Over many noisy rollouts of the GNE in the linear game, each row's linearised collision
    constraint n'(p^i - p^j) >= r fails with frequency <= delta (up to 4 standard errors); on the
    active rows, where the tightened constraint holds with equality, the frequency is delta itself
    (the tightening is exact for the halfplane)."""
    R = 40000
    z = _linear_rollouts(sc.game, gne.strategy, R, seed=7)
    viol = (_margins(sc, sc.to_absolute(slice(None), z)) < 0).mean(axis=0)  # (O,)
    se = np.sqrt(DELTA * (1 - DELTA) / R)
    assert viol.max() <= DELTA + 4 * se, (viol.max(), np.argmax(viol))
    act = gne.active
    assert act.sum() >= 1
    np.testing.assert_allclose(viol[act], DELTA, atol=4 * se)


def test_union_bound_bounds_the_joint_violation_probability():
    sc = intersection_scenario(constrained=True, delta=DELTA, radius=1.0, union_bound=True)
    sol = solve_gne(sc.game)
    assert np.isclose(sc.chance.delta_row, DELTA / 150)
    R = 20000
    z = _linear_rollouts(sc.game, sol.strategy, R, seed=8)
    any_viol = (_margins(sc, sc.to_absolute(slice(None), z)) < 0).any(axis=1).mean()
    assert any_viol <= DELTA + 4 * np.sqrt(DELTA * (1 - DELTA) / R)


def test_linear_env_reports_the_constraint_values(sc, gne):
    env = make("ilqg/IntersectionConstrained-v0", dtype=np.float64)
    assert env.game.is_constrained
    obs, _ = env.reset(seed=3)
    act = lq_action_fn(env)
    vals = np.full(150, np.nan)
    while env.agents:
        obs, rew, term, trunc, info = env.step(act(obs))
        due = info["agent_0"]["constraint_due"]  # rows that fell due at this step
        vals[due] = info["agent_0"]["constraint_values"][due]
    z = env.trajectory()[0]
    np.testing.assert_allclose(vals, sc.game.constraints.values(z), atol=1e-9)


def test_nonlinear_env_reports_the_same_constraints_on_game_coordinates(sc):
    env = IntersectionNonlinearEnv(constrained=True, dtype=np.float64)
    obs, _ = env.reset(seed=4)
    act = lq_action_fn(env)
    vals = np.full(150, np.nan)
    while env.agents:
        obs, rew, term, trunc, info = env.step(act(obs))
        due = info["agent_0"]["constraint_due"]
        vals[due] = info["agent_0"]["constraint_values"][due]
    x = env.trajectory()[0]  # absolute
    np.testing.assert_allclose(
        vals, sc.game.constraints.values(sc.to_deviation(slice(None), x)), atol=1e-9
    )
    # and they are the tightened halfplane margins of the realised positions
    np.testing.assert_allclose(
        vals, sc.chance.quantile * sc.chance.sigma.reshape(-1) - _margins(sc, x), atol=1e-9
    )


def test_example1_experiment_recovers_the_active_rows_and_lambda(tmp_path):
    """reproduce_example1 --quick: with the cost features known, identification recovers the feature
    weights, lambda and its support (the active rows) from the policy alone, and attributes each
    car's deviation from its goal-only path to the constraints as the true game does; identify
    (general costs) reproduces the policy but its lambda is not the true one."""
    import json

    from baselines.experiments.reproduce_example1 import main

    s = main(["--quick", "--out", str(tmp_path)])
    assert (tmp_path / "example1.png").stat().st_size > 10_000 and (
        tmp_path / "lambda.csv"
    ).exists()
    assert (
        json.loads((tmp_path / "example1.json").read_text())["summary"]["active_rows"]
        == s["active_rows"]
    )
    assert s["active_match"] and len(s["active_rows"]) >= 1
    assert s["lambda_rel_error"] < 1e-6 and s["structured_residual"] < 1e-9
    w, tw = np.array(s["weights"]), np.array(s["true_weights"])
    np.testing.assert_allclose(
        w[:, :5], tw[:, :5], rtol=1e-6
    )  # goal and speed weights (the wall term is
    np.testing.assert_allclose(
        w[2, 5], tw[2, 5], rtol=1e-6
    )  # active for car 3 only, so only its weight shows)
    assert s["turned_by_constraint_structured"] == s["turned_by_constraint_true"]
    assert s["identify_success"]
    assert s["violation_linear_max"] <= s["delta"] + 4 * s["violation_se"]


def test_constrained_env_passes_the_pettingzoo_api_test():
    from pettingzoo.test import parallel_api_test

    parallel_api_test(make("ilqg/IntersectionConstrained-v0"), num_cycles=10)
