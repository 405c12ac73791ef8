"""The authors' published games (ilqg_envs.scenarios.authors), against independent oracles.

Oracles: the raw arrays read straight from the packaged files with numpy; a classical RK4 step
written here; a single-player affine LQR (plain backward Riccati on the value x'Px + z'x, written
here, not the library's); the goal-gradient identity the files obey; identification re-solved.
"""

import io
import zipfile
from importlib import resources

import numpy as np
import pytest

import ilqg_envs as ig
from ilqg_envs.errors import ConfigError, FileFormatError
from ilqg_envs.scenarios import authors_game
from ilqg_envs.scenarios.authors import AUTHORS_FILES, FILE_SHAPES, load_authors_arrays

NAMES = ("intersection", "lane_change")
DT = 0.2


def raw(name):
    with resources.as_file(resources.files("ilqg_envs").joinpath("data", AUTHORS_FILES[name])) as p:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}


def unicycle_rk4(s, u, h):
    def f(s):
        return np.stack(
            [s[..., 3] * np.cos(s[..., 2]), s[..., 3] * np.sin(s[..., 2]), u[..., 0], u[..., 1]],
            axis=-1,
        )

    k1 = f(s)
    k2 = f(s + h / 2 * k1)
    k3 = f(s + h / 2 * k2)
    k4 = f(s + h * k3)
    return s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def best_response(game, strategy, i):
    """Player i's optimal affine policy with the others fixed: backward Riccati on V = x'Px + z'x."""
    dyn, c = game.dynamics, game.costs
    T = game.T
    A = dyn.A.copy()
    d = np.zeros((T, game.n_states))
    for j in range(game.n_players):
        if j != i:
            A = A - np.einsum("tnm,tmk->tnk", dyn.B[j], strategy.K[j])
            d = d - np.einsum("tnm,tm->tn", dyn.B[j], strategy.alpha[j])
    B, Q, l, R = dyn.B[i], c.Q[i], c.l[i], c.R[i]
    P, z = Q[T - 1].copy(), l[T - 1].copy()
    K = np.zeros((T,) + B.shape[2:] + (game.n_states,))
    alpha = np.zeros((T, B.shape[2]))
    for t in range(T - 1, -1, -1):
        H = R[t] + B[t].T @ P @ B[t]
        K[t] = np.linalg.solve(H, B[t].T @ P @ A[t])
        alpha[t] = np.linalg.solve(H, B[t].T @ (P @ d[t] + 0.5 * z))
        if t == 0:
            break
        F = A[t] - B[t] @ K[t]
        e = d[t] - B[t] @ alpha[t]
        P, z = (
            Q[t - 1] + F.T @ P @ F + K[t].T @ R[t] @ K[t],
            l[t - 1] + F.T @ (2 * P @ e + z) + 2 * K[t].T @ R[t] @ alpha[t],
        )
        P = 0.5 * (P + P.T)
    return K, alpha


# ------------------------------------------------------------------------------------------------
# what the files say, and the mapping into our convention


@pytest.mark.parametrize("name", NAMES)
def test_mapping_to_our_convention_matches_the_raw_arrays(name):
    r, g = raw(name), authors_game(name, bounded=False)
    game = g.game
    assert game.T == 49 and game.n_states == 12 and game.input_dims == (2, 2, 2)
    assert g.ref_states.shape == (50, 12) and g.ref_inputs.shape == (49, 6)
    for i in range(3):
        np.testing.assert_allclose(
            game.costs.Q[i], 0.5 * (r["Q"][i, 1:] + np.swapaxes(r["Q"][i, 1:], -1, -2))
        )
        np.testing.assert_allclose(game.costs.l[i], 2 * r["l"][i, 1:])
        np.testing.assert_allclose(game.costs.R[i], r["R"][i, :49])
        np.testing.assert_allclose(game.dynamics.B[i], r["B"][i, :49])
        np.testing.assert_allclose(g.ref_states[:, 4 * i : 4 * i + 4], r["xs"][i])
        np.testing.assert_allclose(g.ref_inputs[:, 2 * i : 2 * i + 2], r["us"][i, :49])
        for j in range(3):  # the cross input costs are zero, the own ones equal R
            np.testing.assert_array_equal(r["R_cross"][i, j], r["R"][i] if i == j else 0.0)
    np.testing.assert_allclose(game.dynamics.A, r["A"][:49])
    np.testing.assert_allclose(game.dynamics.Sigma0, r["sigmas"][0])
    np.testing.assert_allclose(g.ref_states[0].reshape(3, 4), g.starts)


@pytest.mark.parametrize("name", NAMES)
def test_reference_is_an_rk4_rollout_and_A_the_euler_jacobian(name):
    g = authors_game(name)
    X = g.ref_states.reshape(50, 3, 4)
    U = g.ref_inputs.reshape(49, 3, 2)
    assert np.abs(unicycle_rk4(X[:-1], U, DT) - X[1:]).max() < 1e-12
    # A_t = I + dt df/dx at x_t (forward Euler), per car block
    for t in (0, 17, 48):
        for i in range(3):
            th, v = X[t, i, 2], X[t, i, 3]
            J = np.zeros((4, 4))
            J[0, 2], J[0, 3], J[1, 2], J[1, 3] = (
                -v * np.sin(th),
                np.cos(th),
                v * np.cos(th),
                np.sin(th),
            )
            np.testing.assert_allclose(
                g.game.dynamics.A[t][4 * i : 4 * i + 4, 4 * i : 4 * i + 4],
                np.eye(4) + DT * J,
                atol=1e-12,
            )


@pytest.mark.parametrize("name", NAMES)
def test_cost_index_t_weighs_x_t_by_the_goal_gradient(name):
    """Once the goal term is on, l_f[i, t] = Q_f[i, t] (xs_t - goal) holds at xs_t and fails at xs_{t+1}."""
    r, g = raw(name), authors_game(name)
    t0 = g.goal_cost_start
    assert 0 < t0 < 49
    for i in range(3):
        s = slice(4 * i, 4 * i + 4)
        q = np.einsum("tjj->tj", r["Q"][i][:, s, s])
        same = np.abs(r["l"][i][t0:, s] - q[t0:] * (r["xs"][i][t0:] - g.goals[i])).max()
        shifted = np.abs(r["l"][i][t0:-1, s] - q[t0:-1] * (r["xs"][i][t0 + 1 :] - g.goals[i])).max()
        assert same < 1e-9 * np.abs(r["l"][i]).max()
        assert shifted > 1.0


@pytest.mark.parametrize("name", NAMES)
def test_bounded_fix_makes_l_lie_in_the_range_of_Q_and_keeps_the_equilibrium(name):
    fixed, published = authors_game(name), authors_game(name, bounded=False)

    def worst_nullspace_part(game):
        out = 0.0
        for Q, l in zip(game.costs.Q, game.costs.l):
            w, U = np.linalg.eigh(Q)
            assert w.min() >= -1e-9 * max(1.0, w.max())  # PSD
            null = U[..., :, :] * (
                w[..., None, :] <= 1e-9 * np.maximum(1.0, w.max(axis=-1))[..., None, None]
            )
            out = max(out, float(np.abs(np.einsum("tnk,tn->tk", null, l)).max()))
        return out

    assert worst_nullspace_part(fixed.game) < 1e-9
    # the published l has entries on the other cars' states, which Q does not weigh
    assert worst_nullspace_part(published.game) > 100.0
    assert fixed.l_removed == pytest.approx(worst_nullspace_part(published.game), rel=1e-9)
    a, b = ig.solve_nash(fixed.game).strategy, ig.solve_nash(published.game).strategy
    np.testing.assert_allclose(a.K_all, b.K_all, atol=1e-12)
    np.testing.assert_allclose(a.alpha_all, b.alpha_all, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# our equilibrium on their games


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("bounded", (True, False))
def test_nash_gains_equal_each_players_lqr_best_response(name, bounded):
    game = authors_game(name, bounded=bounded).game
    sol = ig.solve_nash(game)
    for i in range(3):
        K, alpha = best_response(game, sol.strategy, i)
        scale = np.abs(sol.strategy.K[i]).max()
        np.testing.assert_allclose(sol.strategy.K[i], K, atol=1e-9 * scale)
        np.testing.assert_allclose(
            sol.strategy.alpha[i], alpha, atol=1e-9 * max(1.0, np.abs(alpha).max())
        )
    gap = ig.nash_gap(game, sol.strategy)
    assert np.all(np.abs(gap) <= 1e-9 * np.abs(sol.expected_costs).max())


def test_a_perturbed_strategy_is_not_a_best_response():
    """The oracle can fail: a 5% gain change of one player shows up in its best response and its gap."""
    game = authors_game("intersection").game
    s = ig.solve_nash(game).strategy
    K = [k.copy() for k in s.K]
    K[1] = 1.05 * K[1]
    bad = ig.AffineStrategy(K, s.alpha)
    Kbr, _ = best_response(game, bad, 1)
    assert np.abs(Kbr - K[1]).max() > 1e-3
    assert ig.nash_gap(game, bad)[1] > 1e-6


# ------------------------------------------------------------------------------------------------
# identification on their games


def _policy_error(game, ident, strategy):
    if not ident.success:
        return np.inf
    hat = ig.solve_nash(ig.LQGame(game.dynamics, ident.costs)).strategy
    a = np.concatenate([strategy.K_all.ravel(), strategy.alpha_all.ravel()])
    b = np.concatenate([hat.K_all.ravel(), hat.alpha_all.ravel()])
    return np.linalg.norm(a - b) / np.linalg.norm(a)


@pytest.mark.parametrize(
    "name", ["intersection", pytest.param("lane_change", marks=pytest.mark.slow)]
)
def test_box_constraint_set_does_not_reproduce_their_policy(name):
    game = authors_game(name).game
    s = ig.solve_nash(game).strategy
    ident = ig.identify(game.dynamics, s, constraint_set="box", joint_fallback=False)
    assert not ident.success
    assert ident.qp_relative_residuals.max() > 1e-2  # measured 0.049 (both games)
    # the policy its costs induce is off by percents, not round-off
    errs = ig.reproduction_errors(ident, s)
    assert errs["policy"] > 1e-2  # measured 0.037 (intersection), 0.038 (lane change)


@pytest.mark.parametrize("name", NAMES)
def test_psd_constraint_set_reproduces_their_policy(name):
    game = authors_game(name).game
    s = ig.solve_nash(game).strategy
    ident = ig.identify(game.dynamics, s, constraint_set="psd")
    assert ident.success and ident.constraint_set == "psd"
    assert (
        _policy_error(game, ident, s) < 1e-6
    )  # measured ~3e-10 (intersection), ~1e-10 (lane change)
    for Q in ident.costs.Q:
        assert np.linalg.eigvalsh(Q).min() >= -1e-7 * np.abs(Q).max()


# ------------------------------------------------------------------------------------------------
# the loader


def _write(path, arrays):
    np.savez(path, **arrays)
    return path


def test_loader_reads_the_packaged_files_with_the_documented_shapes():
    for name in NAMES:
        arrays = load_authors_arrays(name)
        assert {k: v.shape for k, v in arrays.items()} == FILE_SHAPES
        assert not arrays["A"].flags.writeable


def test_loader_errors_name_the_file_and_the_key(tmp_path):
    good = raw("intersection")
    missing = {k: v for k, v in good.items() if k != "lambdas"}
    with pytest.raises(FileFormatError, match=r"missing\.npz.*lambdas"):
        authors_game("intersection", path=_write(tmp_path / "missing.npz", missing))
    wrong = dict(good, B=good["B"][:, :49])
    with pytest.raises(
        FileFormatError,
        match=r"wrong\.npz: key 'B' expected shape \(3, 50, 12, 2\), found \(3, 49, 12, 2\)",
    ):
        authors_game("intersection", path=_write(tmp_path / "wrong.npz", wrong))
    nan = dict(good, Q=np.where(np.eye(12, dtype=bool), np.nan, good["Q"]))
    with pytest.raises(FileFormatError, match=r"nan\.npz: key 'Q' expected finite"):
        authors_game("intersection", path=_write(tmp_path / "nan.npz", nan))
    text = dict(good, l=np.full(good["l"].shape, "x"))
    with pytest.raises(FileFormatError, match=r"text\.npz: key 'l' expected real numbers"):
        authors_game("intersection", path=_write(tmp_path / "text.npz", text))
    cross = {k: v.copy() for k, v in good.items()}
    cross["R_cross"][0, 1] = 1.0
    with pytest.raises(
        FileFormatError, match=r"cross\.npz: key 'R_cross' expected zero off-diagonal"
    ):
        authors_game("intersection", path=_write(tmp_path / "cross.npz", cross))


def test_loader_rejects_pickles_garbage_and_missing_files(tmp_path):
    good = raw("lane_change")
    obj = dict(good, xs=np.array([good["xs"], None], dtype=object))
    with pytest.raises(FileFormatError, match=r"obj\.npz: could not be read"):
        authors_game("lane_change", path=_write(tmp_path / "obj.npz", obj))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("A.npy", b"not an array")
    (tmp_path / "garbage.npz").write_bytes(buf.getvalue()[: len(buf.getvalue()) // 2])
    with pytest.raises(FileFormatError, match=r"garbage\.npz"):
        authors_game("lane_change", path=tmp_path / "garbage.npz")
    with pytest.raises(FileFormatError, match=r"nothing at"):
        authors_game("lane_change", path=tmp_path / "absent.npz")


def test_bad_arguments_are_config_errors():
    with pytest.raises(ConfigError, match="name: expected one of"):
        authors_game("roundabout")
    with pytest.raises(ConfigError, match="noise_std"):
        authors_game("intersection", noise_std=-1.0)
    with pytest.raises(ConfigError, match="initial_std"):
        authors_game("intersection", initial_std=float("nan"))
    with pytest.raises(ConfigError, match="bounded"):
        authors_game("intersection", bounded="yes")


def test_noise_choices_reach_the_game():
    g = authors_game("lane_change", noise_std=0.05, initial_std=0.2)
    np.testing.assert_allclose(g.game.dynamics.W[0], 0.05**2 * np.eye(12))
    np.testing.assert_allclose(g.game.dynamics.Sigma0, 0.04 * np.eye(12))


@pytest.mark.slow
def test_authors_fig5_quick_run_writes_its_figure_and_json(tmp_path):
    import json

    from baselines.experiments import authors_fig5

    out = authors_fig5.main(["--quick", "--out", str(tmp_path)])
    data = json.loads((tmp_path / "authors_fig5.json").read_text())
    assert (tmp_path / "authors_fig5.png").stat().st_size > 10_000
    for name in ("authors", "ours"):
        g = data["games"][name]
        assert g["constraint_set"] == out["games"][name]["constraint_set"]
        assert g["policy_reproduction_error"] < 1e-6
        assert abs(g["zero_epsilon_total"]) < 1e-6 * abs(
            g["expert_total_cost"]
        )  # the re-centred game's costs are negative
        med = g["median_abs_total"]
        assert med[0] < med[-1]  # the perturbation grows with epsilon
