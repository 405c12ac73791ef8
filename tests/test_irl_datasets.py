"""ilqg_envs.irl.datasets: regimes, seeding, the file format and its validation, held-out dynamics."""

import json

import numpy as np
import pytest

import ilqg_envs.irl as irl
from ilqg_envs.core.evaluate import simulate
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.errors import ConfigError, DatasetError, FileFormatError
from ilqg_envs.scenarios import paper_linear_game, unicycle_scenario


@pytest.mark.parametrize("regime", irl.REGIMES)
def test_regime_shapes(regime):
    ds = irl.make_dataset("paper_linear_game", regime, 12, seed=3)
    T, n = ds.T, ds.n_states
    T_obs = T // 2 if regime == "incomplete" else T
    p = 2 if regime == "partial" else n  # ceil(3/2) = 2 mixtures
    assert ds.observations.shape == (12, T_obs + 1, p)
    assert (ds.inputs is None) == (regime == "partial")
    if ds.inputs is not None:
        assert ds.inputs.shape == (12, T_obs, 3)
    assert (ds.strategy is not None) == (regime == "policy")
    assert ds.full_state == (regime in ("policy", "full_state"))
    noisy = regime in ("noisy", "partial", "incomplete")
    assert bool(np.all(ds.obs_noise_std > 0)) == noisy


def test_full_state_episodes_are_the_seeded_equilibrium_rollouts():
    """Oracle: the same rollouts drawn directly with simulate() from the same seed."""
    game = paper_linear_game(constrained=False)
    ds = irl.make_dataset("paper_linear_game", "full_state", 7, seed=11)
    roll = simulate(game, solve_nash(game).strategy, 7, seed=np.random.default_rng(11))
    np.testing.assert_array_equal(ds.observations, roll.states)
    np.testing.assert_array_equal(ds.inputs, np.concatenate(roll.inputs, axis=2))
    again = irl.make_dataset("paper_linear_game", "full_state", 7, seed=11)
    np.testing.assert_array_equal(again.observations, ds.observations)
    other = irl.make_dataset("paper_linear_game", "full_state", 7, seed=12)
    assert not np.allclose(other.observations, ds.observations)


def test_noise_level_is_relative_to_the_state_scale():
    ds = irl.make_dataset("paper_linear_game", "noisy", 2000, seed=0, noise=0.1)
    clean = irl.make_dataset("paper_linear_game", "full_state", 2000, seed=0)
    # same seed: the same rollouts, then the noise; its empirical std matches the documented one
    v = ds.observations - clean.observations
    np.testing.assert_allclose(v.std(axis=(0, 1)), ds.obs_noise_std, rtol=0.03)
    rms = np.sqrt(np.mean(clean.observations**2, axis=(0, 1)))
    np.testing.assert_allclose(ds.obs_noise_std / rms, 0.1, rtol=0.05)


def test_partial_observes_positions_of_robots():
    ds = irl.make_dataset(unicycle_scenario(), "partial", 3, seed=0)
    assert ds.scenario == "robots"
    C = ds.observation_matrix
    assert C.shape == (6, 9)
    rows = [int(np.argmax(r)) for r in C]
    assert rows == [0, 1, 3, 4, 6, 7]  # (p_x, p_y) of each robot, never the heading


def test_save_load_round_trip(tmp_path):
    for regime in ("policy", "partial"):
        ds = irl.make_dataset("paper_linear_game", regime, 5, seed=1)
        npz, js = irl.save_dataset(ds, tmp_path / f"d_{regime}")
        meta = json.loads(js.read_text())
        assert (
            meta["scenario"] == "paper_linear_game"
            and meta["regime"] == regime
            and meta["seed"] == 1
        )
        assert meta["format"] == "ilqg-envs/irl-dataset"
        back = irl.load_dataset(tmp_path / f"d_{regime}")
        np.testing.assert_array_equal(back.observations, ds.observations)
        np.testing.assert_array_equal(back.true_strategy.K_all, ds.true_strategy.K_all)
        assert (back.inputs is None) == (ds.inputs is None)
        assert back.fingerprint == ds.fingerprint
        with np.load(npz, allow_pickle=False) as z:  # plain arrays only
            assert all(z[k].dtype == np.float64 for k in z.files)


def test_loader_rejects_mismatched_shapes_and_nans(tmp_path):
    ds = irl.make_dataset("paper_linear_game", "full_state", 5, seed=1)
    npz, js = irl.save_dataset(ds, tmp_path / "d")
    meta = json.loads(js.read_text())
    meta["n_episodes"] = 6
    js.write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match="observations"):
        irl.load_dataset(tmp_path / "d")
    npz, js = irl.save_dataset(ds, tmp_path / "e")
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["observations"][0, 0, 0] = np.nan
    np.savez(npz, **arrays)
    with pytest.raises(FileFormatError, match="finite"):
        irl.load_dataset(tmp_path / "e")
    meta = json.loads(js.read_text())
    meta["format_version"] = 99
    js.write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match="format_version"):
        irl.load_dataset(tmp_path / "e")
    with pytest.raises(FileFormatError):
        irl.load_dataset(tmp_path / "missing")


def test_bad_arguments():
    with pytest.raises(ConfigError, match="regime"):
        irl.make_dataset("paper_linear_game", "bogus", 5)
    with pytest.raises(ConfigError, match="game_or_scenario"):
        irl.make_dataset("no_such_scenario", "policy", 5)
    with pytest.raises(ConfigError, match="n_episodes"):
        irl.make_dataset("paper_linear_game", "policy", 0)
    with pytest.raises(ConfigError, match="unknown option"):
        irl.make_dataset("paper_linear_game", "policy", 5, nosie=0.1)
    with pytest.raises(ConfigError, match="noise"):
        irl.make_dataset("paper_linear_game", "noisy", 5, noise=float("nan"))
    with pytest.raises(DatasetError, match="constraints"):
        irl.make_dataset(paper_linear_game(constrained=True), "policy", 5)


def test_held_out_is_fixed_and_tied_to_its_scenario():
    ds = irl.make_dataset("paper_linear_game", "policy", 3, seed=0)
    a, b = irl.held_out_dynamics(ds), irl.held_out_dynamics("paper_linear_game")
    assert len(a) == 9 and a.epsilons == b.epsilons
    for x, y in zip(a.dynamics, b.dynamics):
        np.testing.assert_array_equal(x.A, y.A)
    assert max(np.abs(d.A - ds.dynamics.A).max() for d in a.dynamics) <= max(a.epsilons)
    other = irl.held_out_dynamics("random_game")
    with pytest.raises(DatasetError, match="scenario"):
        other.check(ds)
    with pytest.raises(DatasetError, match="scenario"):
        irl.score(ds, ds.true_costs, held_out=other)
