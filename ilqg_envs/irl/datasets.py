"""Seeded, versioned demonstration datasets of LQG games, and the held-out dynamics used for scoring.

A dataset holds ``n_episodes`` episodes of the game's feedback Nash equilibrium played on the
nominal dynamics with process noise (:func:`ilqg_envs.core.evaluate.simulate`), observed in one
of five regimes:

=============  ==========================================================================
``policy``     the exact equilibrium policy (``dataset.strategy``) plus exact episodes
``full_state`` exact states x_0..x_T and joint inputs u_0..u_{T-1}
``noisy``      states and inputs with additive Gaussian noise (``noise`` below)
``partial``    positions only, y_t = C x_t + v_t, no inputs (``C`` below), with noise
``incomplete`` like ``noisy``, but only x_0..x_{T_obs}, u_0..u_{T_obs-1}, T_obs = floor(T/2)
=============  ==========================================================================

Observation model: ``observations[e, t] = C x_t + v_t``, v_t ~ N(0, diag(obs_noise_std^2)), and
(when inputs are observed) ``inputs[e, t] = u_t + e_t``, e_t ~ N(0, diag(input_noise_std^2)).
Noise levels are *relative*: the standard deviation on coordinate j is ``noise`` (default
``DEFAULT_NOISE = 0.05``) times that coordinate's root-mean-square under the true equilibrium,
sqrt(mean_t (mu_t[j]^2 + Sigma_t[j, j])) (exact, from :func:`~ilqg_envs.core.evaluate.propagate`),
so one number means the same on every scenario.  ``C`` is: the (p_x, p_y) rows of every car
(intersection, 4 states per car) or robot (robots, 3 states per robot); for abstract games (the
paper's linear game, random games, any other :class:`LQGame`) ceil(n/2) fixed orthonormal mixtures
of the state coordinates (:func:`observation_matrix`).

Scenarios (``game_or_scenario``): ``"paper_linear_game"`` (Section IV.A, unconstrained,
``paper_linear_game(seed=game_seed, constrained=False)``), ``"random_game"``
(``random_game(3, 4, 1, 20, seed=game_seed)``), ``"intersection"`` (``intersection_game()``),
``"robots"`` (``unicycle_game("lab_floor")``), an :class:`~ilqg_envs.scenarios.intersection.IntersectionScenario`
or :class:`~ilqg_envs.scenarios.unicycle.UnicycleScenario` object, or any unconstrained
:class:`LQGame` (scenario ``"custom"``).  Shared constraints are not supported here.

File format (:func:`save_dataset` / :func:`load_dataset`): ``<path>.npz`` holding plain float
arrays (``np.load(allow_pickle=False)``) and ``<path>.json`` with the provenance (format tag and
version, package version, scenario, regime, seed, n_episodes, options, T_obs, input sizes, a
fingerprint of the nominal dynamics) and the shape of every array, checked on load.

Held-out dynamics (:func:`held_out_dynamics`): Section III's epsilon-neighbours of the nominal
dynamics, ``perturb_dynamics(dynamics, eps, "uniform", seed)`` for eps in
``HELD_OUT_EPSILONS[scenario]`` and ``HELD_OUT_SEEDS`` (fixed; never seen by a method).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.evaluate import propagate, simulate
from ..core.game import AffineStrategy, LinearGaussianDynamics, LQGame, QuadraticCosts
from ..core.io import atomic_write_bytes
from ..core.nash import solve_nash
from ..core.transfer import perturb_dynamics
from ..errors import (
    ConfigError,
    DatasetError,
    FileFormatError,
    GameDimensionError,
    InvalidGameError,
)

__all__ = [
    "Dataset",
    "HeldOut",
    "make_dataset",
    "save_dataset",
    "load_dataset",
    "held_out_dynamics",
    "resolve_scenario",
    "REGIMES",
    "SCENARIOS",
    "DEFAULT_NOISE",
    "HELD_OUT_EPSILONS",
    "HELD_OUT_SEEDS",
    "FORMAT_TAG",
    "FORMAT_VERSION",
]

REGIMES = ("policy", "full_state", "noisy", "partial", "incomplete")
SCENARIOS = ("paper_linear_game", "random_game", "intersection", "robots")
DEFAULT_NOISE = 0.05
FORMAT_TAG = "ilqg-envs/irl-dataset"
FORMAT_VERSION = 1
#: Sizes of the held-out perturbations (uniform entries in [-eps, eps] on A and B, per step).
HELD_OUT_EPSILONS = {
    "paper_linear_game": (0.02, 0.05, 0.1),
    "random_game": (0.02, 0.05, 0.1),
    "intersection": (0.005, 0.01, 0.02),
    "robots": (0.005, 0.01, 0.02),
    "custom": (0.01, 0.02, 0.05),
}
#: Seeds of the held-out perturbations (one per size and seed), fixed for the benchmark.
HELD_OUT_SEEDS = (90001, 90002, 90003)
_OPTIONS = ("noise", "game_seed")


def _version() -> str:
    """The package version (the package root is imported before any of its submodules)."""
    import sys

    return str(getattr(sys.modules.get("ilqg_envs"), "__version__", "unknown"))


def resolve_scenario(game_or_scenario, game_seed: int = 0) -> tuple[str, LQGame]:
    """(scenario name, unconstrained :class:`LQGame`) of a scenario name, scenario object or game."""
    from ..scenarios import intersection_game, paper_linear_game, random_game, unicycle_game
    from ..scenarios.intersection import IntersectionScenario
    from ..scenarios.unicycle import UnicycleScenario

    g = game_or_scenario
    if isinstance(g, str):
        builders = {
            "paper_linear_game": lambda: paper_linear_game(seed=game_seed, constrained=False),
            "random_game": lambda: random_game(3, 4, 1, 20, seed=game_seed),
            "intersection": intersection_game,
            "robots": lambda: unicycle_game("lab_floor"),
        }
        if g not in builders:
            raise ConfigError(
                f"game_or_scenario: expected one of {SCENARIOS}, an LQGame or a scenario object, found {g!r}"
            )
        name, game = g, builders[g]()
    elif isinstance(g, IntersectionScenario):
        name, game = "intersection", g.game
    elif isinstance(g, UnicycleScenario):
        name, game = "robots", g.game
    elif isinstance(g, LQGame):
        name, game = "custom", g
    else:
        raise ConfigError(
            f"game_or_scenario: expected a scenario name {SCENARIOS}, a scenario object or an LQGame, "
            f"found {type(g).__name__}"
        )
    if game.is_constrained:
        raise DatasetError(
            f"game_or_scenario: the game has {game.constraints.n_constraints} shared constraints; "
            "ilqg_envs.irl datasets are for unconstrained games"
        )
    return name, game


def observation_matrix(name: str, n: int) -> np.ndarray:
    """The ``partial`` regime's C (p, n): positions of cars/robots, else ceil(n/2) fixed mixtures.

    For abstract games: the first ceil(n/2) rows of the orthogonal factor of the QR decomposition
    of ``numpy.random.default_rng(0).standard_normal((n, n))`` (a fixed, seed-0 matrix), so every
    state coordinate is seen only through mixtures, with half of the dimensions missing.
    """
    block = {"intersection": 4, "robots": 3}.get(name)
    if block is not None and n % block == 0:
        rows = [b * block + a for b in range(n // block) for a in (0, 1)]
        return np.eye(n)[rows]
    Qm, _ = np.linalg.qr(np.random.default_rng(0).standard_normal((n, n)))
    return np.ascontiguousarray(Qm[: (n + 1) // 2])


def fingerprint(dynamics: LinearGaussianDynamics) -> str:
    """A short hash of the nominal dynamics (A, B, W, mu0, Sigma0) rounded to 12 significant digits."""
    h = hashlib.sha1()
    for a in (dynamics.A, dynamics.B_all, dynamics.W, dynamics.mu0, dynamics.Sigma0):
        h.update(np.array2string(np.asarray(a).ravel(), precision=12, threshold=10**9).encode())
    return h.hexdigest()[:16]


@dataclass(frozen=True, eq=False)
class Dataset:
    """Demonstrations of one game in one regime (see the module docstring).

    Attributes:
        scenario, regime: names.  seed: the seed of every draw.  options: the regime options used.
        dynamics: the known nominal :class:`LinearGaussianDynamics` (A (T, n, n), ...).
        observation_matrix: C (p, n).  obs_noise_std: (p,).  input_noise_std: (M,) (zeros if exact).
        observations: (E, T_obs + 1, p), y_t = C x_t + v_t.
        inputs: (E, T_obs, M) the observed joint inputs (players stacked), or None (``partial``).
        strategy: the exact equilibrium policy (``policy`` regime only), else None.
        true_costs, true_strategy: the ground truth, **for scoring only** (a method must not read them).
        version: the package version that made it.
    """

    scenario: str
    regime: str
    seed: int
    dynamics: LinearGaussianDynamics
    observation_matrix: np.ndarray
    obs_noise_std: np.ndarray
    input_noise_std: np.ndarray
    observations: np.ndarray
    inputs: np.ndarray | None
    strategy: AffineStrategy | None
    true_costs: QuadraticCosts = field(repr=False)
    true_strategy: AffineStrategy = field(repr=False)
    options: dict = field(default_factory=dict)
    version: str = ""

    @property
    def n_episodes(self) -> int:
        return self.observations.shape[0]

    @property
    def T(self) -> int:
        return self.dynamics.T

    @property
    def T_obs(self) -> int:
        """Number of observed transitions (T, or floor(T/2) for ``incomplete``)."""
        return self.observations.shape[1] - 1

    @property
    def n_states(self) -> int:
        return self.dynamics.n_states

    @property
    def n_players(self) -> int:
        return self.dynamics.n_players

    @property
    def input_dims(self) -> tuple:
        return self.dynamics.input_dims

    @property
    def exact_observations(self) -> bool:
        """States observed exactly (C = I, no noise) with their exact inputs (over the observed steps)."""
        return (
            self.inputs is not None
            and self.observation_matrix.shape[0] == self.n_states
            and np.array_equal(self.observation_matrix, np.eye(self.n_states))
            and not np.any(self.obs_noise_std)
            and not np.any(self.input_noise_std)
        )

    @property
    def full_state(self) -> bool:
        """Exact states and inputs over the whole horizon."""
        return self.exact_observations and self.T_obs == self.T

    @property
    def fingerprint(self) -> str:
        return fingerprint(self.dynamics)

    def validate(self) -> Dataset:
        """Raise unless the arrays fit together and are finite (a hand-edited dataset); return self."""
        E, T1, p = (
            np.shape(self.observations) if np.ndim(self.observations) == 3 else (None, None, None)
        )
        if E is None or T1 < 2 or T1 - 1 > self.T:
            raise GameDimensionError(
                f"observations: expected shape (E, T_obs + 1, p) with 1 <= T_obs <= {self.T}, "
                f"found {np.shape(self.observations)}"
            )
        if np.shape(self.observation_matrix) != (p, self.n_states) or np.shape(
            self.obs_noise_std
        ) != (p,):
            raise GameDimensionError(
                f"observation_matrix: expected shape ({p}, {self.n_states}) and obs_noise_std "
                f"({p},), found {np.shape(self.observation_matrix)} and {np.shape(self.obs_noise_std)}"
            )
        M = sum(self.input_dims)
        if self.inputs is not None and np.shape(self.inputs) != (E, T1 - 1, M):
            raise GameDimensionError(
                f"inputs: expected shape ({E}, {T1 - 1}, {M}), found {np.shape(self.inputs)}"
            )
        for name in (
            "observations",
            "inputs",
            "observation_matrix",
            "obs_noise_std",
            "input_noise_std",
        ):
            a = getattr(self, name)
            if a is not None and not np.all(np.isfinite(a)):
                raise InvalidGameError(f"{name}: expected finite values, found NaN or inf")
        return self

    def true_game(self) -> LQGame:
        """The ground-truth game (scoring only)."""
        return LQGame(self.dynamics, self.true_costs)

    def input_list(self) -> list:
        """The observed inputs as a list of N arrays (E, T_obs, m_i) (None when not observed)."""
        if self.inputs is None:
            return None
        return [self.inputs[..., s] for s in self.dynamics.input_slices]

    def provenance(self) -> dict:
        return {
            "format": FORMAT_TAG,
            "format_version": FORMAT_VERSION,
            "package_version": _version(),
            "scenario": self.scenario,
            "regime": self.regime,
            "seed": int(self.seed),
            "n_episodes": int(self.n_episodes),
            "T": int(self.T),
            "T_obs": int(self.T_obs),
            "input_dims": list(self.input_dims),
            "options": dict(self.options),
            "fingerprint": self.fingerprint,
            "inputs_observed": self.inputs is not None,
            "has_policy": self.strategy is not None,
        }


def _rms_scale(game: LQGame, strategy: AffineStrategy):
    prop = propagate(game, strategy)
    mu, S = prop.mean_states, prop.covariances
    xs = np.sqrt(np.mean(mu**2 + np.diagonal(S, axis1=1, axis2=2), axis=0))
    K = strategy.K_all
    u = np.concatenate(prop.mean_inputs, axis=1)
    uvar = np.einsum("tmn,tnk,tjk->tmj", K, S[:-1], K)
    us = np.sqrt(np.mean(u**2 + np.diagonal(uvar, axis1=1, axis2=2), axis=0))
    return xs, us


def _check_count(n_episodes):
    if (
        not isinstance(n_episodes, (int, np.integer))
        or isinstance(n_episodes, bool)
        or n_episodes < 1
    ):
        raise ConfigError(f"n_episodes: expected an integer >= 1, found {n_episodes!r}")


def make_dataset(
    game_or_scenario, regime: str, n_episodes: int, seed: int = 0, **options
) -> Dataset:
    """Demonstrations of the feedback Nash equilibrium of a game or built-in scenario.

    Args:
        game_or_scenario: a name in ``SCENARIOS``, a scenario object, or an unconstrained LQGame.
        regime: one of ``REGIMES`` (module docstring).
        n_episodes: E >= 1 episodes.
        seed: int; rollouts (x_0, process noise) then observation noise are drawn from
            ``numpy.random.default_rng(seed)``.
        **options: ``noise`` (relative observation noise, default 0.05; ``noisy``, ``partial``,
            ``incomplete``), ``game_seed`` (the seed of the paper/random game's costs, default 0).

    Returns:
        :class:`Dataset`.

    Raises:
        ConfigError: unknown regime, scenario or option, bad n_episodes / seed / noise.
        DatasetError: a constrained game.
    """
    if regime not in REGIMES:
        raise ConfigError(f"regime: expected one of {REGIMES}, found {regime!r}")
    _check_count(n_episodes)
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed: expected an integer >= 0, found {seed!r}")
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        raise ConfigError(
            f"make_dataset: unknown option(s) {unknown}; expected some of {list(_OPTIONS)}"
        )
    noise = options.get("noise", DEFAULT_NOISE)
    if (
        not isinstance(noise, (int, float))
        or isinstance(noise, bool)
        or not np.isfinite(noise)
        or noise < 0
    ):
        raise ConfigError(f"noise: expected a finite number >= 0, found {noise!r}")
    game_seed = options.get("game_seed", 0)
    name, game = resolve_scenario(game_or_scenario, game_seed)
    strategy = solve_nash(game).strategy
    rng = np.random.default_rng(int(seed))
    roll = simulate(game, strategy, int(n_episodes), seed=rng)
    X = roll.states
    U = np.concatenate(roll.inputs, axis=2)
    n, M = game.n_states, U.shape[2]
    xs, us = _rms_scale(game, strategy)
    C = np.eye(n)
    sx, su = np.zeros(n), np.zeros(M)
    T_obs = game.T
    if regime in ("noisy", "incomplete"):
        sx, su = noise * xs, noise * us
    if regime == "partial":
        C = observation_matrix(name, n)
        sx = noise * np.sqrt(
            (C**2) @ (xs**2)
        )  # the RMS of each observed mixture, coordinates independent
    if regime == "incomplete":
        T_obs = game.T // 2
        if T_obs < 1:
            raise ConfigError(f"regime: 'incomplete' needs a horizon T >= 2, found T = {game.T}")
    Y = X[:, : T_obs + 1] @ C.T
    Y = Y + sx * rng.standard_normal(Y.shape)
    inputs = None
    if regime != "partial":
        inputs = U[:, :T_obs] + su * rng.standard_normal(U[:, :T_obs].shape)
    opts = {"noise": float(noise), "game_seed": int(game_seed)}
    return Dataset(
        scenario=name,
        regime=regime,
        seed=int(seed),
        dynamics=game.dynamics,
        observation_matrix=C,
        obs_noise_std=sx,
        input_noise_std=su,
        observations=Y,
        inputs=inputs,
        strategy=strategy if regime == "policy" else None,
        true_costs=game.costs,
        true_strategy=strategy,
        options=opts,
        version=_version(),
    )


# ----------------------------------------------------------------------------------------------
# file format


def _arrays(ds: Dataset) -> dict:
    d, c, st = ds.dynamics, ds.true_costs, ds.true_strategy
    out = {
        "A": d.A,
        "B_all": d.B_all,
        "W": d.W,
        "mu0": d.mu0,
        "Sigma0": d.Sigma0,
        "observation_matrix": ds.observation_matrix,
        "obs_noise_std": ds.obs_noise_std,
        "input_noise_std": ds.input_noise_std,
        "observations": ds.observations,
        "true_Q": np.stack(c.Q),
        "true_l": np.stack(c.l),
        "true_R_all": np.array(c.R_all),
        "true_K_all": st.K_all,
        "true_alpha_all": st.alpha_all,
    }
    if ds.inputs is not None:
        out["inputs"] = ds.inputs
    if ds.strategy is not None:
        out["K_all"], out["alpha_all"] = ds.strategy.K_all, ds.strategy.alpha_all
    return out


def _paths(path) -> tuple[Path, Path]:
    p = Path(path)
    base = p.with_suffix("") if p.suffix in (".npz", ".json") else p
    return base.with_suffix(".npz"), base.with_suffix(".json")


def save_dataset(dataset: Dataset, path) -> tuple[Path, Path]:
    """Write ``<path>.npz`` (arrays) and ``<path>.json`` (provenance, array shapes); atomic; no pickle."""
    import io

    if not isinstance(dataset, Dataset):
        raise DatasetError(f"dataset: expected a Dataset, found {type(dataset).__name__}")
    npz, js = _paths(path)
    arrays = _arrays(dataset)
    meta = dataset.provenance()
    meta["arrays"] = {k: list(np.shape(v)) for k, v in arrays.items()}
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()})
    atomic_write_bytes(npz, buf.getvalue())
    atomic_write_bytes(js, json.dumps(meta, indent=2).encode())
    return npz, js


def _split(stacked: np.ndarray, dims, axis: int) -> list:
    offs = np.concatenate([[0], np.cumsum(dims)]).astype(int)
    return [np.take(stacked, range(offs[i], offs[i + 1]), axis=axis) for i in range(len(dims))]


def load_dataset(path) -> Dataset:
    """Read a dataset written by :func:`save_dataset`, validating the tag, version and every shape.

    Raises:
        FileFormatError: missing/truncated files, another format or version, a shape that does not
            match the provenance or the other arrays.
    """
    npz, js = _paths(path)
    try:
        meta = json.loads(js.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FileFormatError(
            f"{js}: expected a dataset provenance JSON file, could not read it ({exc})"
        ) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_TAG:
        raise FileFormatError(
            f"{js}: expected format {FORMAT_TAG!r}, found {meta.get('format') if isinstance(meta, dict) else meta!r}"
        )
    if meta.get("format_version") != FORMAT_VERSION:
        raise FileFormatError(
            f"{js}: expected format_version {FORMAT_VERSION}, found {meta.get('format_version')!r}"
        )
    try:
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 -- zip/npz errors of every kind
        raise FileFormatError(
            f"{npz}: expected a dataset .npz file, could not read it ({exc})"
        ) from None
    try:
        E, T, T_obs = int(meta["n_episodes"]), int(meta["T"]), int(meta["T_obs"])
        dims = [int(m) for m in meta["input_dims"]]
        want = meta["arrays"]
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{js}: missing or malformed provenance field ({exc})") from None
    for key, shape in want.items():
        if key not in arrays:
            raise FileFormatError(f"{npz}: expected array {key!r}, not found")
        if list(arrays[key].shape) != list(shape):
            raise FileFormatError(
                f"{npz}: array {key!r}: expected shape {tuple(shape)}, found {arrays[key].shape}"
            )
    A = arrays["A"]
    n, M = A.shape[-1], sum(dims)
    p = arrays["observation_matrix"].shape[0]
    expect = {
        "A": (T, n, n),
        "B_all": (T, n, M),
        "observations": (E, T_obs + 1, p),
        "true_Q": (len(dims), T, n, n),
        "true_K_all": (T, M, n),
        "observation_matrix": (p, n),
    }
    if meta.get("inputs_observed"):
        expect["inputs"] = (E, T_obs, M)
    for key, shape in expect.items():
        if key not in arrays or arrays[key].shape != shape:
            raise FileFormatError(
                f"{npz}: array {key!r}: expected shape {shape}, found "
                f"{arrays[key].shape if key in arrays else 'nothing'}"
            )
    for key, a in arrays.items():
        if not np.all(np.isfinite(a)):
            raise FileFormatError(f"{npz}: array {key!r}: expected finite values, found NaN or inf")
    try:
        dyn = LinearGaussianDynamics(
            A, _split(arrays["B_all"], dims, 2), arrays["W"], arrays["mu0"], arrays["Sigma0"]
        )
        R_all = arrays["true_R_all"]
        offs = np.concatenate([[0], np.cumsum(dims)]).astype(int)
        R = [R_all[:, offs[i] : offs[i + 1], offs[i] : offs[i + 1]] for i in range(len(dims))]
        costs = QuadraticCosts(list(arrays["true_Q"]), list(arrays["true_l"]), R)
        truth = AffineStrategy(
            _split(arrays["true_K_all"], dims, 1), _split(arrays["true_alpha_all"], dims, 1)
        )
        strategy = None
        if "K_all" in arrays:
            strategy = AffineStrategy(
                _split(arrays["K_all"], dims, 1), _split(arrays["alpha_all"], dims, 1)
            )
    except (GameDimensionError, InvalidGameError) as exc:
        raise FileFormatError(f"{npz}: the arrays do not form a valid game ({exc})") from None
    ds = Dataset(
        scenario=str(meta["scenario"]),
        regime=str(meta["regime"]),
        seed=int(meta["seed"]),
        dynamics=dyn,
        observation_matrix=arrays["observation_matrix"],
        obs_noise_std=arrays["obs_noise_std"],
        input_noise_std=arrays["input_noise_std"],
        observations=arrays["observations"],
        inputs=arrays.get("inputs"),
        strategy=strategy,
        true_costs=costs,
        true_strategy=truth,
        options=dict(meta.get("options", {})),
        version=str(meta.get("package_version", "")),
    )
    if ds.fingerprint != meta.get("fingerprint"):
        raise FileFormatError(
            f"{npz}: the dynamics do not match the provenance fingerprint "
            f"(expected {meta.get('fingerprint')}, found {ds.fingerprint})"
        )
    return ds


# ----------------------------------------------------------------------------------------------
# held-out dynamics


@dataclass(frozen=True, eq=False)
class HeldOut:
    """Perturbed copies of one scenario's nominal dynamics, for scoring transfer only.

    Attributes: scenario, fingerprint (of the nominal dynamics), dynamics (list), epsilons (list),
    seeds (list), one entry per held-out system.
    """

    scenario: str
    fingerprint: str
    dynamics: tuple
    epsilons: tuple
    seeds: tuple

    def __len__(self) -> int:
        return len(self.dynamics)

    def check(self, dataset: Dataset) -> None:
        """Raise DatasetError unless these held-out dynamics were made from ``dataset``'s nominal dynamics."""
        if self.scenario != dataset.scenario or self.fingerprint != dataset.fingerprint:
            raise DatasetError(
                f"held_out: expected perturbations of the dataset's scenario {dataset.scenario!r} "
                f"(fingerprint {dataset.fingerprint}), found {self.scenario!r} ({self.fingerprint})"
            )


def held_out_dynamics(dataset_or_scenario, epsilons=None, seeds=HELD_OUT_SEEDS) -> HeldOut:
    """The fixed held-out epsilon-neighbours of a dataset's (or scenario's) nominal dynamics.

    ``perturb_dynamics(nominal, eps, kind="uniform", seed=s, parts="AB")`` for every eps in
    ``epsilons`` (default ``HELD_OUT_EPSILONS[scenario]``) and s in ``seeds``.
    """
    if isinstance(dataset_or_scenario, Dataset):
        name, dyn = dataset_or_scenario.scenario, dataset_or_scenario.dynamics
    else:
        name, game = resolve_scenario(dataset_or_scenario)
        dyn = game.dynamics
    eps = tuple(
        float(e)
        for e in (
            HELD_OUT_EPSILONS.get(name, HELD_OUT_EPSILONS["custom"])
            if epsilons is None
            else epsilons
        )
    )
    items, E, S = [], [], []
    for e in eps:
        for s in seeds:
            items.append(perturb_dynamics(dyn, e, kind="uniform", seed=int(s)))
            E.append(e)
            S.append(int(s))
    return HeldOut(name, fingerprint(dyn), tuple(items), tuple(E), tuple(S))
