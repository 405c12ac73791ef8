"""The authors' published three-car LQ games (intersection and lane change), in our convention.

The authors of the paper publish, with their chance-constrained LQG game code (MIT licence,
repository renkai99/safe-CCLQGGame; the notice ships as ``ilqg_envs/data/LICENSE-authors-games``),
two time-varying LQ games with their reference trajectories.  They are packaged as
``ilqg_envs/data/authors_intersection_3car.npz`` and ``authors_lane_change_3car.npz`` and loaded
here with ``allow_pickle=False``.  ``docs/authors-games.md`` gives the evidence behind every
choice below.

**Their arrays** (file horizon T_f = 50, N = 3 cars, car state (p_x, p_y, theta, v), input
(theta_dot, v_dot), joint state car-major, n = 12): ``A`` (50, 12, 12), ``B`` (3, 50, 12, 2),
``Q`` (3, 50, 12, 12), ``l`` (3, 50, 12), ``R`` (3, 50, 2, 2), ``R_cross`` (3, 3, 50, 2, 2),
``xs`` (3, 50, 4), ``us`` (3, 50, 2), ``sigmas`` (50, 12, 12), ``lambdas`` (3, 2).  Their stage
cost is 1/2 x'Qx + l'x + 1/2 u'Ru.

**What the arrays say** (checked by ``tests/test_authors_games.py`` and the doc):

* ``xs[:, t+1]`` is one RK4 step (dt = 0.2 s) of the unicycle from ``xs[:, t]`` under ``us[:, t]``
  (residual ~1e-16), so the 50 states are x_0..x_49; ``A[t]``, ``B[:, t]`` are the forward-Euler
  Jacobians I + dt df/dx, dt df/du at ``xs[:, t]``.
* ``Q[i, t]``, ``l[i, t]`` weigh x_t (not x_{t+1}): from the step where the goal term switches on
  (t = 21 in the intersection, t = 36 in the lane change), car i's own block of ``l[i, t]`` equals
  ``Q[i, t] (xs[i, t] - goal_i)`` to 1e-13, while the same identity with ``xs[i, t+1]`` misses by
  20 to 80.
* ``R_cross[i, j]`` is zero for i != j and ``R_cross[i, i] == R[i]``; Q^i only weighs car i's own
  state; the dynamics are block diagonal.  ``l[i, t]`` also has entries on the *other* cars'
  positions at the steps where their chance constraints bind (their dual terms): those lie in the
  null space of ``Q[i, t]``.
* ``sigmas`` is zero from t = 2 on; only ``sigmas[0]`` = 0.1 I (their initial covariance) is used.

**Our game** (deviation coordinates dx_t = x_t - xs_t, du_t = u_t - us_t; eq. (2), no 1/2, array
index k weighs x_{k+1}): T = 49 transitions x_0 -> x_49,

    A[k] = A_f[k],  B[i][k] = B_f[i, k],  R[i][k] = R_f[i, k],          k = 0..48,
    Q[i][k] = sym(Q_f[i, k+1]),  l[i][k] = 2 l_f[i, k+1],

i.e. (Q, 2 l, R) of theirs, which is twice their cost (no equilibrium changes).  Dropped: their
x_0 cost (no input can change it), and ``A_f[49]``, ``B_f[:, 49]``, ``R_f[:, 49]``, ``us[:, 49]``
(u_49 only moves x_50, which is not in the reference).  Their R has no linear input term
(R us is not in the files), so the game's input cost is on du.  The reference is therefore not an
exact equilibrium of the published game: from dx_0 = 0 the equilibrium mean moves off the
reference by up to about 0.25 m (doc).

**Bounded below.**  With ``bounded=True`` (default) each ``l[i][k]`` is projected onto the range of
``Q[i][k]`` (the documented minimal fix: it removes the other cars' dual entries, which no player can
act on because the game is decoupled, so the equilibrium strategy is unchanged; tested).
``AuthorsGame.l_removed`` is the largest removed entry (in our 2 l scale).  ``bounded=False``
keeps their l as published.

**Noise (our choice).**  x_0 ~ N(0, Sigma0) in deviations with Sigma0 = their ``sigmas[0]``
(0.1 I, a standard deviation of 0.32 on every state) unless ``initial_std`` is given
(Sigma0 = initial_std^2 I); w_t ~ N(0, ``noise_std``^2 I) with ``noise_std`` = 0.01 (their files
carry no process noise).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..core.game import LinearGaussianDynamics, LQGame, QuadraticCosts
from ..errors import ConfigError, FileFormatError

__all__ = [
    "AUTHORS_GAMES",
    "AUTHORS_FILES",
    "SOURCE_REPOSITORY",
    "SOURCE_COMMIT",
    "AuthorsGame",
    "authors_game",
    "load_authors_arrays",
    "project_l_onto_range",
]

#: The names accepted by :func:`authors_game`.
AUTHORS_GAMES = ("intersection", "lane_change")
#: Packaged file of each game (in ``ilqg_envs/data``).
AUTHORS_FILES = {
    "intersection": "authors_intersection_3car.npz",
    "lane_change": "authors_lane_change_3car.npz",
}
SOURCE_REPOSITORY = "renkai99/safe-CCLQGGame"
SOURCE_COMMIT = "392eb1317f09c86295291e800cb9ec24548ad405"

DT = 0.2
N_CARS, NX, NU = 3, 4, 2
FILE_HORIZON = 50
#: Expected shape of every array in the files.
FILE_SHAPES = {
    "A": (FILE_HORIZON, 12, 12),
    "B": (3, FILE_HORIZON, 12, 2),
    "Q": (3, FILE_HORIZON, 12, 12),
    "l": (3, FILE_HORIZON, 12),
    "R": (3, FILE_HORIZON, 2, 2),
    "R_cross": (3, 3, FILE_HORIZON, 2, 2),
    "xs": (3, FILE_HORIZON, 4),
    "us": (3, FILE_HORIZON, 2),
    "sigmas": (FILE_HORIZON, 12, 12),
    "lambdas": (3, 2),
}
#: Their start and goal states (p_x, p_y, theta, v), one row per car.
STARTS = {
    "intersection": ((3.0, -1.0, np.pi, 1.0), (-3.0, 1.0, 0.0, 1.0), (-1.0, 4.0, -np.pi / 2, 2.0)),
    "lane_change": ((-3.0, -2.0, 0.0, 1.2), (-3.1, 2.0, 0.0, 1.1), (-3.0, 0.0, 0.0, 1.0)),
}
GOALS = {
    "intersection": ((-2.0, -1.0, np.pi, 0.0), (3.0, 1.0, 0.0, 0.0), (-1.0, -3.0, -np.pi / 2, 0.0)),
    "lane_change": ((2.0, 2.0, 0.0, 0.0), (2.0, -2.0, 0.0, 0.0), (3.0, 0.0, 0.0, 0.0)),
}
#: Their collision distance (m) and chance-constraint probability.
COLLISION_DISTANCE = 0.8
CONSTRAINT_PROBABILITY = 0.95
DEFAULT_NOISE_STD = 0.01


@dataclass(frozen=True, eq=False)
class AuthorsGame:
    """One of the authors' games in our convention, with its reference (module docstring).

    Attributes:
        name: ``"intersection"`` or ``"lane_change"``.
        game: the :class:`~ilqg_envs.LQGame` in deviation coordinates (T = 49, n = 12, m_i = 2).
        ref_states: (T+1, 12) the reference x_0..x_T, absolute, car-major (p_x, p_y, theta, v).
        ref_inputs: (T, 6) the reference u_0..u_{T-1}, absolute, car-major (theta_dot, v_dot).
        dt: step length in s (0.2).
        starts, goals: (3, 4) their start and goal states.
        goal_cost_start: first state index k at which every car's goal gradient is on (21 / 36).
        lambdas: (3, 2) their dual variables of the pairwise chance constraints (information only).
        l_removed: largest |entry| removed from l by the range projection (0.0 if not bounded).
        collision_distance: their collision distance, 0.8 m.
        source: the packaged file name.
    """

    name: str
    game: LQGame
    ref_states: np.ndarray
    ref_inputs: np.ndarray
    dt: float
    starts: np.ndarray
    goals: np.ndarray
    goal_cost_start: int
    lambdas: np.ndarray
    l_removed: float
    collision_distance: float
    source: str

    @property
    def T(self) -> int:
        return self.game.T

    @property
    def n_cars(self) -> int:
        return N_CARS

    def to_absolute(self, t: int, dx: np.ndarray) -> np.ndarray:
        """Deviation state(s) (..., 12) at time t -> absolute state(s)."""
        return np.asarray(dx, dtype=float) + self.ref_states[t]

    def to_deviation(self, t: int, x: np.ndarray) -> np.ndarray:
        """Absolute state(s) (..., 12) at time t -> deviations from the reference."""
        return np.asarray(x, dtype=float) - self.ref_states[t]


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


def load_authors_arrays(name: str, path: str | Path | None = None) -> dict:
    """The raw arrays of one of the authors' files, validated (shapes as ``FILE_SHAPES``, finite).

    Args:
        name: ``"intersection"`` or ``"lane_change"``.
        path: a file to read instead of the packaged one (same layout).

    Raises:
        ConfigError: unknown ``name``.
        FileFormatError: the file is missing or unreadable, holds pickled objects, lacks a key, or a
            key has the wrong shape or non-finite values (the message names the file and the key).
    """
    if name not in AUTHORS_GAMES:
        raise ConfigError(f"name: expected one of {AUTHORS_GAMES}, found {name!r}")
    if path is None:
        ref = resources.files("ilqg_envs").joinpath("data", AUTHORS_FILES[name])
        label = AUTHORS_FILES[name]
        with resources.as_file(ref) as p:
            return _read_npz(p, label)
    p = Path(path)
    return _read_npz(p, p.name)


def _read_npz(p: Path, label: str) -> dict:
    if not p.is_file():
        raise FileFormatError(
            f"{label}: expected an existing .npz file, found nothing at {str(p)!r}"
        )
    try:
        with np.load(p, allow_pickle=False) as z:
            files = set(z.files)
            missing = [k for k in FILE_SHAPES if k not in files]
            if missing:
                raise FileFormatError(
                    f"{label}: expected keys {sorted(FILE_SHAPES)}, missing {missing}"
                )
            raw = {k: z[k] for k in FILE_SHAPES}
    except FileFormatError:
        raise
    except (
        Exception
    ) as exc:  # np.load raises ValueError (pickles), OSError, BadZipFile, EOFError ...
        raise FileFormatError(
            f"{label}: could not be read as a plain-array .npz ({type(exc).__name__}: {exc})"
        ) from None
    out = {}
    for k, shape in FILE_SHAPES.items():
        a = raw[k]
        if a.dtype.kind not in "fiu":
            raise FileFormatError(
                f"{label}: key {k!r} expected real numbers, found dtype {a.dtype}"
            )
        if a.shape != shape:
            raise FileFormatError(f"{label}: key {k!r} expected shape {shape}, found {a.shape}")
        if not np.all(np.isfinite(a)):
            raise FileFormatError(
                f"{label}: key {k!r} expected finite values, found {int(np.sum(~np.isfinite(a)))} non-finite"
            )
        out[k] = _ro(a)
    return out


def project_l_onto_range(Q: np.ndarray, l: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Project each l[..., t, :] onto the range of the PSD Q[..., t, :, :]: (..., n) -> (..., n).

    Eigenvectors with eigenvalue <= rtol * max(1, largest eigenvalue) span the null space.
    """
    w, U = np.linalg.eigh(Q)
    keep = w > rtol * np.maximum(1.0, w.max(axis=-1, keepdims=True))
    coef = np.einsum("...nk,...n->...k", U, l) * keep
    return np.einsum("...nk,...k->...n", U, coef)


def _goal_cost_start(raw: dict, goals: np.ndarray) -> int:
    """First state index from which every car's own-block gradient is Q (x - goal) (to 1e-8 relative)."""
    start = 0
    for i in range(N_CARS):
        s = slice(NX * i, NX * (i + 1))
        q = np.einsum("tjj->tj", raw["Q"][i][:, s, s])
        res = np.abs(raw["l"][i][:, s] - q * (raw["xs"][i] - goals[i])).max(axis=1)
        ok = res <= 1e-8 * np.maximum(1.0, np.abs(raw["l"][i][:, s]).max(axis=1))
        bad = np.flatnonzero(~ok)
        start = max(start, 0 if bad.size == 0 else int(bad[-1]) + 1)
    return start


def authors_game(
    name: str,
    *,
    noise_std: float = DEFAULT_NOISE_STD,
    initial_std: float | None = None,
    bounded: bool = True,
    path: str | Path | None = None,
) -> AuthorsGame:
    """One of the authors' published games, as an :class:`AuthorsGame` in our convention.

    Args:
        name: ``"intersection"`` or ``"lane_change"``.
        noise_std: standard deviation of the process noise on every state (W = noise_std^2 I), >= 0.
        initial_std: None (Sigma0 = their initial covariance, 0.1 I) or a standard deviation >= 0
            (Sigma0 = initial_std^2 I).
        bounded: project l onto the range of Q (default; see the module docstring).
        path: read this file instead of the packaged one.

    Raises:
        ConfigError: unknown name or a bad noise value.
        FileFormatError: see :func:`load_authors_arrays`.
    """
    if name not in AUTHORS_GAMES:
        raise ConfigError(f"name: expected one of {AUTHORS_GAMES}, found {name!r}")
    for label, v, may_be_none in (
        ("noise_std", noise_std, False),
        ("initial_std", initial_std, True),
    ):
        if v is None and may_be_none:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            raise ConfigError(f"{label}: expected a finite number >= 0, found {v!r}")
    if not isinstance(bounded, bool):
        raise ConfigError(f"bounded: expected True or False, found {bounded!r}")
    if path is None:
        return _packaged(
            name, float(noise_std), None if initial_std is None else float(initial_std), bounded
        )
    return _build(
        name,
        load_authors_arrays(name, path),
        float(noise_std),
        None if initial_std is None else float(initial_std),
        bounded,
        Path(path).name,
    )


@functools.lru_cache(maxsize=16)
def _packaged(name, noise_std, initial_std, bounded) -> AuthorsGame:
    return _build(
        name, load_authors_arrays(name), noise_std, initial_std, bounded, AUTHORS_FILES[name]
    )


def _build(
    name: str, raw: dict, noise_std: float, initial_std: float | None, bounded: bool, source: str
) -> AuthorsGame:
    T = FILE_HORIZON - 1
    n = N_CARS * NX
    Q = 0.5 * (raw["Q"] + np.swapaxes(raw["Q"], -1, -2))[:, 1:]  # weighs x_1..x_49
    l = 2.0 * raw["l"][:, 1:]
    removed = 0.0
    if bounded:
        l_fixed = project_l_onto_range(Q, l)
        removed = float(np.abs(l - l_fixed).max())
        l = l_fixed
    R = 0.5 * (raw["R"] + np.swapaxes(raw["R"], -1, -2))[:, :T]
    R_cross = raw["R_cross"]
    off = max(
        float(np.abs(R_cross[i, j]).max()) for i in range(N_CARS) for j in range(N_CARS) if i != j
    )
    if off != 0.0:
        raise FileFormatError(
            f"{source}: key 'R_cross' expected zero off-diagonal blocks, found max |R^ij| = {off:.3g}"
        )
    Sigma0 = raw["sigmas"][0] if initial_std is None else initial_std**2 * np.eye(n)
    dyn = LinearGaussianDynamics(
        raw["A"][:T],
        [raw["B"][i, :T] for i in range(N_CARS)],
        W=noise_std**2 * np.eye(n),
        mu0=np.zeros(n),
        Sigma0=Sigma0,
    )
    costs = QuadraticCosts(list(Q), list(l), list(R))
    xs = raw["xs"].transpose(1, 0, 2).reshape(FILE_HORIZON, n)
    us = raw["us"].transpose(1, 0, 2).reshape(FILE_HORIZON, N_CARS * NU)[:T]
    goals = np.array(GOALS[name])
    return AuthorsGame(
        name=name,
        game=LQGame(dyn, costs),
        ref_states=_ro(xs),
        ref_inputs=_ro(us),
        dt=DT,
        starts=_ro(STARTS[name]),
        goals=_ro(goals),
        goal_cost_start=_goal_cost_start(raw, goals),
        lambdas=_ro(raw["lambdas"]),
        l_removed=removed,
        collision_distance=COLLISION_DISTANCE,
        source=source,
    )
