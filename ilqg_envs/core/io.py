"""Saving and loading games and strategies: one ``.npz`` (no pickle) or ``.json`` file each.

Files carry a ``format`` tag ("ilqg-envs/game" or "ilqg-envs/strategy") and a version; loading
validates everything through the public constructors, so a file from an untrusted source can
only yield a valid object or a :class:`~ilqg_envs.errors.FileFormatError` /
``GameDimensionError`` / ``InvalidGameError``.  Writes are atomic (temporary file + rename).
Floats round-trip exactly in both formats (JSON uses ``repr`` of each float).
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ..errors import FileFormatError
from .game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts, SharedConstraints

FORMAT_VERSION = 1
GAME_TAG = "ilqg-envs/game"
STRATEGY_TAG = "ilqg-envs/strategy"
MAX_PLAYERS = 1000

__all__ = ["save_game", "load_game", "save_strategy", "load_strategy", "atomic_write_bytes"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (a reader never sees a half-written file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _game_arrays(game: LQGame) -> dict:
    d, c = game.dynamics, game.costs
    out = {"A": d.A, "W": d.W, "mu0": d.mu0, "Sigma0": d.Sigma0}
    for i in range(game.n_players):
        out[f"B_{i}"], out[f"Q_{i}"], out[f"l_{i}"], out[f"R_{i}"] = d.B[i], c.Q[i], c.l[i], c.R[i]
    if game.constraints is not None:
        out["C"], out["d"] = game.constraints.C, game.constraints.d
    return out


def _strategy_arrays(s: AffineStrategy) -> dict:
    out = {}
    for i in range(s.n_players):
        out[f"K_{i}"], out[f"alpha_{i}"] = s.K[i], s.alpha[i]
    return out


def _write(path, tag: str, n_players: int, arrays: dict) -> None:
    path = Path(path)
    meta = {"format": tag, "version": FORMAT_VERSION, "n_players": n_players}
    if path.is_dir():
        raise FileFormatError(
            f"path: expected a file name ending in .npz or .json, found a folder at {str(path)!r}"
        )
    if path.suffix == ".json":
        payload = dict(
            meta,
            arrays={
                k: {"shape": list(v.shape), "data": np.asarray(v).ravel().tolist()}
                for k, v in arrays.items()
            },
        )
        atomic_write_bytes(path, json.dumps(payload).encode())
    elif path.suffix == ".npz":
        import io as _io

        buf = _io.BytesIO()
        np.savez(
            buf,
            __meta__=np.array(json.dumps(meta)),
            **{k: np.asarray(v) for k, v in arrays.items()},
        )
        atomic_write_bytes(path, buf.getvalue())
    else:
        raise FileFormatError(
            f"path: expected a file name ending in .npz or .json, found {path.name!r}"
        )


def _read(path, tag: str) -> tuple[int, dict]:
    path = Path(path)
    if path.is_dir():
        raise FileFormatError(
            f"path: expected a .npz or .json file, found a folder at {str(path)!r}"
        )
    if not path.is_file():
        raise FileFormatError(f"path: expected an existing file, found nothing at {str(path)!r}")
    if path.suffix == ".npz" and not zipfile.is_zipfile(path):
        # np.load would try the file as a pickle and answer with an allow_pickle hint
        raise FileFormatError(
            f"{path.name}: could not be read as an ilqg-envs file: not an .npz archive "
            "(another kind of file, or truncated; save_game and save_strategy write zip archives)"
        )
    try:
        if path.suffix == ".json":
            payload = json.loads(path.read_text())
            if not isinstance(payload, dict) or not isinstance(payload.get("arrays"), dict):
                raise FileFormatError(
                    f"{path.name}: expected a JSON object with 'arrays', found {type(payload).__name__}"
                )
            meta = payload
            arrays = {}
            for k, v in payload["arrays"].items():
                if (
                    not isinstance(v, dict)
                    or not isinstance(v.get("shape"), list)
                    or not isinstance(v.get("data"), list)
                ):
                    raise FileFormatError(
                        f"{path.name}: array {k!r} expected {{'shape': [...], 'data': [...]}}"
                    )
                shape = tuple(int(s) for s in v["shape"])
                data = np.asarray(v["data"], dtype=np.float64)
                if data.size != int(np.prod(shape)):
                    raise FileFormatError(
                        f"{path.name}: array {k!r} expected {int(np.prod(shape))} values for shape {shape}, found {data.size}"
                    )
                arrays[k] = data.reshape(shape)
        elif path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                if "__meta__" not in z.files:
                    raise FileFormatError(
                        f"{path.name}: expected an ilqg-envs file with '__meta__', found keys {sorted(z.files)[:5]}"
                    )
                meta = json.loads(str(z["__meta__"]))
                arrays = {k: z[k] for k in z.files if k != "__meta__"}
        else:
            raise FileFormatError(
                f"path: expected a file name ending in .npz or .json, found {path.name!r}"
            )
    except FileFormatError:
        raise
    except (ValueError, OSError, zipfile.BadZipFile, EOFError, TypeError, KeyError) as exc:
        raise FileFormatError(
            f"{path.name}: could not be read as an ilqg-envs file ({type(exc).__name__}: {exc})"
        ) from None
    if not isinstance(meta, dict) or meta.get("format") != tag:
        found = meta.get("format") if isinstance(meta, dict) else meta
        raise FileFormatError(f"{path.name}: expected format {tag!r}, found {found!r}")
    if meta.get("version") != FORMAT_VERSION:
        raise FileFormatError(
            f"{path.name}: expected format version {FORMAT_VERSION}, found {meta.get('version')!r}"
        )
    N = meta.get("n_players")
    if not isinstance(N, int) or not 1 <= N <= MAX_PLAYERS:
        raise FileFormatError(f"{path.name}: expected n_players in [1, {MAX_PLAYERS}], found {N!r}")
    return N, arrays


def _get(arrays: dict, key: str, name: str):
    if key not in arrays:
        raise FileFormatError(f"{name}: missing array {key!r}")
    return arrays[key]


def save_game(path, game: LQGame) -> None:
    """Save ``game`` to ``path`` (``.npz`` or ``.json``), atomically."""
    if not isinstance(game, LQGame):
        raise FileFormatError(f"game: expected an LQGame, found {type(game).__name__}")
    _write(path, GAME_TAG, game.n_players, _game_arrays(game))


def load_game(path) -> LQGame:
    """Load and validate a game written by :func:`save_game`."""
    N, a = _read(path, GAME_TAG)
    name = Path(path).name
    g = lambda k: _get(a, k, name)  # noqa: E731
    dyn = LinearGaussianDynamics(
        g("A"), [g(f"B_{i}") for i in range(N)], g("W"), g("mu0"), g("Sigma0")
    )
    costs = QuadraticCosts(
        [g(f"Q_{i}") for i in range(N)],
        [g(f"l_{i}") for i in range(N)],
        [g(f"R_{i}") for i in range(N)],
    )
    cons = SharedConstraints(g("C"), g("d")) if "C" in a else None
    return LQGame(dyn, costs, cons)


def save_strategy(path, strategy: AffineStrategy) -> None:
    """Save ``strategy`` to ``path`` (``.npz`` or ``.json``), atomically."""
    if not isinstance(strategy, AffineStrategy):
        raise FileFormatError(
            f"strategy: expected an AffineStrategy, found {type(strategy).__name__}"
        )
    _write(path, STRATEGY_TAG, strategy.n_players, _strategy_arrays(strategy))


def load_strategy(path) -> AffineStrategy:
    """Load and validate a strategy written by :func:`save_strategy`."""
    N, a = _read(path, STRATEGY_TAG)
    name = Path(path).name
    return AffineStrategy(
        [_get(a, f"K_{i}", name) for i in range(N)], [_get(a, f"alpha_{i}", name) for i in range(N)]
    )
