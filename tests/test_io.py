"""Saving and loading games and strategies: exact round trips, and bad files give typed errors."""

import json
import zipfile

import numpy as np
import pytest

import ilqg_envs as il
from ilqg_envs.errors import FileFormatError, GameDimensionError, InvalidGameError
from ilqg_envs.scenarios import paper_linear_game, random_game


def same_game(a, b):
    def arrs(g):
        return [
            g.dynamics.A,
            g.dynamics.W,
            g.dynamics.mu0,
            g.dynamics.Sigma0,
            *g.dynamics.B,  # noqa: E731
            *g.costs.Q,
            *g.costs.l,
            *g.costs.R,
        ] + ([g.constraints.C, g.constraints.d] if g.constraints else [])

    return all(np.array_equal(x, y) for x, y in zip(arrs(a), arrs(b))) and len(arrs(a)) == len(
        arrs(b)
    )


@pytest.mark.parametrize("suffix", [".npz", ".json"])
@pytest.mark.parametrize(
    "make", [lambda: paper_linear_game(seed=4), lambda: random_game(3, 4, [1, 2, 1], 7, seed=2)]
)
def test_game_round_trip_exact(tmp_path, suffix, make):
    g = make()
    p = tmp_path / f"game{suffix}"
    il.save_game(p, g)
    assert same_game(il.load_game(p), g)


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_strategy_round_trip_exact(tmp_path, suffix):
    s = il.solve_nash(random_game(2, 3, [2, 1], 9, seed=1)).strategy
    p = tmp_path / f"s{suffix}"
    il.save_strategy(p, s)
    s2 = il.load_strategy(p)
    assert all(np.array_equal(a, b) for a, b in zip(s.K + s.alpha, s2.K + s2.alpha))


def test_bad_files(tmp_path):
    g = paper_linear_game()
    with pytest.raises(
        FileFormatError, match=r"path: expected a file name ending in .npz or .json, found 'g.txt'"
    ):
        il.save_game(tmp_path / "g.txt", g)
    with pytest.raises(FileFormatError, match=r"path: expected an existing file, found nothing at"):
        il.load_game(tmp_path / "missing.npz")
    # truncated archive
    p = tmp_path / "g.npz"
    il.save_game(p, g)
    raw = p.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FileFormatError, match=r"trunc.npz: could not be read as an ilqg-envs file"):
        il.load_game(tmp_path / "trunc.npz")
    # a strategy file is not a game file
    il.save_strategy(
        tmp_path / "s.npz", il.solve_nash(paper_linear_game(constrained=False)).strategy
    )
    with pytest.raises(
        FileFormatError,
        match=r"s.npz: expected format 'ilqg-envs/game', found 'ilqg-envs/strategy'",
    ):
        il.load_game(tmp_path / "s.npz")
    # a plain npz without our metadata
    np.savez(tmp_path / "plain.npz", A=np.eye(2))
    with pytest.raises(
        FileFormatError, match=r"plain.npz: expected an ilqg-envs file with '__meta__'"
    ):
        il.load_game(tmp_path / "plain.npz")
    # an object (pickled) array is refused, not unpickled
    meta = np.array(json.dumps({"format": "ilqg-envs/game", "version": 1, "n_players": 1}))
    np.savez(tmp_path / "pickle.npz", __meta__=meta, A=np.array([{"evil": 1}], dtype=object))
    with pytest.raises(FileFormatError, match=r"pickle.npz: could not be read"):
        il.load_game(tmp_path / "pickle.npz")
    # JSON garbage, wrong version, absurd player count, missing arrays, wrong sizes, bad values
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(FileFormatError, match=r"bad.json: could not be read"):
        il.load_game(tmp_path / "bad.json")
    il.save_game(tmp_path / "g.json", g)
    payload = json.loads((tmp_path / "g.json").read_text())
    for change, match, err in [
        ({"version": 99}, r"expected format version 1, found 99", FileFormatError),
        (
            {"n_players": 10**9},
            r"expected n_players in \[1, 1000\], found 1000000000",
            FileFormatError,
        ),
        ({"n_players": 4}, r"missing array 'B_3'", FileFormatError),
    ]:
        (tmp_path / "x.json").write_text(json.dumps(dict(payload, **change)))
        with pytest.raises(err, match=match):
            il.load_game(tmp_path / "x.json")
    bad = json.loads(json.dumps(payload))
    bad["arrays"]["A"]["shape"] = [20, 3, 4]
    (tmp_path / "x.json").write_text(json.dumps(bad))
    with pytest.raises(
        FileFormatError, match=r"array 'A' expected 240 values for shape \(20, 3, 4\), found 180"
    ):
        il.load_game(tmp_path / "x.json")
    bad = json.loads(json.dumps(payload))
    bad["arrays"]["Q_0"]["data"][1] = 5.0  # no longer symmetric
    (tmp_path / "x.json").write_text(json.dumps(bad))
    with pytest.raises(InvalidGameError, match=r"Q\[0\]: expected a symmetric matrix"):
        il.load_game(tmp_path / "x.json")
    bad = json.loads(json.dumps(payload))
    bad["arrays"]["mu0"] = {"shape": [2], "data": [0.0, 1.0]}
    (tmp_path / "x.json").write_text(json.dumps(bad))
    with pytest.raises(GameDimensionError, match=r"mu0: expected shape \(3,\), found \(2,\)"):
        il.load_game(tmp_path / "x.json")


def test_save_is_atomic_and_leaves_no_temp_files(tmp_path):
    g = paper_linear_game()
    il.save_game(tmp_path / "g.npz", g)
    il.save_game(tmp_path / "g.npz", g)  # overwrite in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.npz"]
    assert zipfile.is_zipfile(tmp_path / "g.npz")
