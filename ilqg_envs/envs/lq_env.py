"""A native PettingZoo ``ParallelEnv`` over any :class:`~ilqg_envs.LQGame`.

Also the entry points of ``ilqg/LinearGaussian-v0`` (:func:`make_paper_linear_env`) and
``ilqg/RandomLQGame-v0`` (:func:`make_random_game_env`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from ..core.evaluate import propagate
from ..core.game import LQGame
from ..core.linalg import psd_sqrt
from ..core.validation import check_bool, check_int
from ..errors import ConfigError, GameDimensionError, IlqgError, InvalidActionError
from ..extras import require
from .registry import metadata_name
from .rendering import time_series_frame

__all__ = [
    "LQGameParallelEnv",
    "OBSERVATION_LAYOUTS",
    "DEFAULT_BOUNDS",
    "EQUILIBRIUM_BOUND_SIGMAS",
    "equilibrium_action_bounds",
    "make_paper_linear_env",
    "make_random_game_env",
]

#: Observation layouts of :class:`LQGameParallelEnv` (every agent sees the same vector).
OBSERVATION_LAYOUTS = ("full_state_time", "full_state", "full_state_onehot_time")

#: The default of ``action_low``/``action_high``: the env's documented bounds
#: (:meth:`LQGameParallelEnv.default_action_bounds`); ``None`` means unbounded.
DEFAULT_BOUNDS = "default"

#: Width, in standard deviations, of the default bounds of the abstract linear games.
EQUILIBRIUM_BOUND_SIGMAS = 8.0


def _equilibrium(game: LQGame):
    """The game's equilibrium strategy: generalized Nash with shared constraints, else feedback Nash.

    A constrained game whose generalized equilibrium cannot be computed falls back to the Nash
    equilibrium of its unconstrained part (the bounds only need the inputs' scale)."""
    from ..core.nash import solve_nash

    if game.is_constrained:
        from ..core.gne import solve_gne

        try:
            return solve_gne(game).strategy
        except IlqgError:
            game = LQGame(game.dynamics, game.costs)
    return solve_nash(game).strategy


def equilibrium_action_bounds(
    game: LQGame, n_sigma: float = EQUILIBRIUM_BOUND_SIGMAS, strategy=None
):
    """Symmetric action bounds that contain a strategy's inputs with a wide margin.

    Under the affine strategy u_t = -K_t x_t - alpha_t (default: the game's equilibrium, generalized
    Nash for games with shared constraints) the inputs are Gaussian with the exact mean
    E u_t = -K_t E x_t - alpha_t and covariance K_t Cov(x_t) K_t' (``propagate``, eq. (1)).  The
    bound is one number for every component of every player's input,
    b = max_{t, k} (|E u_t,k| + n_sigma sd(u_t,k)) (b = 1 if that is 0, e.g. a noise-free game at
    rest), so that all agents share one action space (Tianshou and TorchRL's agent groups require
    it) and each component leaves [-b, b] with probability below 1e-15 per step with the default
    8 sigma: the equilibrium is not clipped in practice.

    Returns:
        (low, high): two lists of N float64 arrays (m_i,) filled with -b and b.
    """
    strategy = _equilibrium(game) if strategy is None else strategy
    prop = propagate(game, strategy)
    K, a = strategy.K_all, strategy.alpha_all
    mean = -np.einsum("tij,tj->ti", K, prop.mean_states[:-1]) - a
    var = np.einsum("tij,tjk,tik->ti", K, prop.covariances[:-1], K)
    b = float((np.abs(mean) + float(n_sigma) * np.sqrt(np.clip(var, 0.0, None))).max())
    b = b if b > 0 else 1.0
    high = [np.full(m, b) for m in game.input_dims]
    return [-h for h in high], high


def observation_bounds(layout: str, n: int, T: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float64 of an observation layout over n states and horizon T: the state
    components are unbounded (Gaussian noise bounds no state), the time components are not."""
    if layout == "full_state":
        return np.full(n, -np.inf), np.full(n, np.inf)
    if layout == "full_state_time":
        return np.r_[np.full(n, -np.inf), 0.0], np.r_[np.full(n, np.inf), float(T)]
    return np.r_[np.full(n, -np.inf), np.zeros(T + 1)], np.r_[np.full(n, np.inf), np.ones(T + 1)]


def parse_bounds(value, name: str, agents, dims, default: float) -> list[np.ndarray]:
    """None | scalar | sequence of N (scalars or (m_i,) arrays) | {agent: ...} -> N float64 arrays."""
    if value is None:
        return [np.full(m, default) for m in dims]
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(agents))
        if unknown:
            raise ConfigError(
                f"{name}: expected keys among {list(agents)}, found unknown {unknown}"
            )
        items = [value.get(a) for a in agents]
    elif np.isscalar(value):
        items = [value] * len(agents)
    else:
        items = list(value)
        if len(items) != len(agents):
            raise ConfigError(
                f"{name}: expected a scalar, a dict or {len(agents)} per-agent bounds, found {len(items)}"
            )
    out = []
    for a, m, v in zip(agents, dims, items):
        if v is None:
            out.append(np.full(m, default))
            continue
        try:
            arr = np.broadcast_to(np.asarray(v, dtype=np.float64), (m,)).copy()
        except (TypeError, ValueError):
            raise ConfigError(
                f"{name}[{a!r}]: expected a number or an array of shape ({m},), found {v!r}"
            ) from None
        if np.isnan(arr).any():
            raise ConfigError(f"{name}[{a!r}]: expected numbers, found NaN")
        out.append(arr)
    return out


def constraint_schedule(game: LQGame):
    """Per step t: rows o with C[o, t] != 0, those rows' C[o, t] (r, n), and the rows whose last time is t.

    A row's value sum_k C[o, k] x_{k+1} + d[o] is complete once its last time is reached (an
    all-zero row counts as complete at t = 0).
    """
    C, T = game.constraints.C, game.T
    nz = np.abs(C).sum(axis=2) > 0  # (O, T)
    last = np.where(nz.any(axis=1), T - 1 - np.argmax(nz[:, ::-1], axis=1), 0)
    active = [np.flatnonzero(nz[:, t]) for t in range(T)]
    return (
        active,
        [np.ascontiguousarray(C[rows, t]) for t, rows in enumerate(active)],
        [np.flatnonzero(last == t) for t in range(T)],
    )


def check_reward_scale(value) -> float:
    """``reward_scale`` as a float; :class:`~ilqg_envs.errors.ConfigError` unless finite and > 0."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not ok or not (np.isfinite(value) and value > 0):
        raise ConfigError(f"reward_scale: expected a finite number > 0, found {value!r}")
    return float(value)


def is_default_bounds(value) -> bool:
    return isinstance(value, str) and value == DEFAULT_BOUNDS


def spawn_generator(gen: np.random.Generator) -> np.random.Generator:
    """An independent generator for a copy: the next ``SeedSequence`` child of ``gen``'s (which
    leaves ``gen``'s own stream unchanged), or, for a generator without one, a child seeded from
    ``gen``'s stream."""
    try:
        return gen.spawn(1)[0]
    except TypeError:
        return np.random.Generator(
            np.random.PCG64(np.random.SeedSequence(gen.integers(2**63, size=4)))
        )


def spawned_spaces(spaces_by_agent: dict) -> dict:
    """Shallow copies of the spaces whose sampling generator (if created) is a spawned child."""
    import copy

    out = {}
    for a, sp in spaces_by_agent.items():
        sp2 = copy.copy(sp)
        if getattr(sp, "_np_random", None) is not None:
            sp2._np_random = spawn_generator(sp._np_random)
        out[a] = sp2
    return out


def check_agent_keys(actions: Mapping, possible_agents, live_agents) -> None:
    """Raise InvalidActionError on the first unknown key of ``actions`` or missing live agent."""
    unknown = [a for a in actions if a not in possible_agents]
    if unknown:
        raise InvalidActionError(
            f"actions: unknown agent {unknown[0]!r}; expected keys {list(possible_agents)}"
        )
    missing = [a for a in live_agents if a not in actions]
    if missing:
        raise InvalidActionError(f"actions: missing action for agent {missing[0]!r}")


class LQGameParallelEnv(ParallelEnv):
    """The linear-Gaussian dynamics of an LQ game, one agent per player, rewards = minus eq. (2)'s stage costs.

    ## Description

    Steps x_{t+1} = A_t x_t + sum_i B_t^i u_t^i + w_t for t = 0..T-1 (paper eq. (1)), with
    x_0 ~ N(mu0, Sigma0) and w_t ~ N(0, W_t).  All randomness comes from ``self.np_random``,
    seeded by ``reset(seed=...)``: at each reset one draw of standard normals z (T+1, n) gives
    x_0 = mu0 + S0^{1/2} z_0 and w_t = W_t^{1/2} z_{t+1}, so the noise of an episode does not
    depend on the actions taken (common random numbers across policies).

    ## Agents

    ``agent_0 .. agent_{N-1}``: agent i is player i of the game.

    ## Action space

    Agent i's action is its input u_t^i: ``Box(low_i, high_i, (m_i,), float32)``, bounded by
    default (learners such as SB3 need finite bounds).  The default bounds
    (``action_low=action_high="default"``, :meth:`default_action_bounds`) are, for the abstract
    linear games, one symmetric bound [-b, b] for every input, containing the equilibrium's inputs
    with a wide margin: b = max_{t,k} (|E u_t,k| + 8 sd(u_t,k)) under the equilibrium strategy
    (generalized Nash for games with shared constraints), from the exact input distribution
    (:func:`equilibrium_action_bounds`), so the equilibrium is never clipped in practice and all
    agents with the same input size share one action space.  Scenario
    envs supply physical limits instead (cars: heading-rate and acceleration limits; robots: the
    motor-command range).  ``action_low=None, action_high=None`` gives the unbounded, exact LQ
    game; otherwise both take a scalar, a list of N per-agent arrays (m_i,) or a dict
    {agent: array} (a missing agent or None entry is unbounded).  Out-of-bounds actions are
    clipped (``clip_actions=True``, reported in ``info["clipped"]`` and
    ``info["applied_action"]``) or rejected (``clip_actions=False``).  Actions of shape (m_i,) (or
    a scalar when m_i = 1) of any float dtype are accepted; they are applied in float64.

    ## Observation space

    Every agent observes the same vector (``observation=``); every observation lies in the
    declared space and has its dtype.  The state components have infinite bounds: under Gaussian
    noise no state is bounded; the time components are bounded ([0, T], or a one-hot).

    * ``"full_state_time"`` (default): ``[x_t, t]``, shape (n + 1,); finite-horizon Nash
      policies are time-varying, so the time index t (0..T, as a float) is part of it.
    * ``"full_state"``: ``x_t``, shape (n,).
    * ``"full_state_onehot_time"``: ``[x_t, onehot(t)]``, shape (n + T + 1,).

    ``state()`` returns x_t (shape (n,), the same dtype, ``state_space``).  ``trajectory()``
    returns the float64 states and applied inputs of the episode so far.

    ## Rewards

    Agent i's reward for the step t -> t+1 is minus its stage cost of eq. (2), with no 1/2:
    ``-(x_{t+1}' Q^i_{t+1} x_{t+1} + l^i_{t+1}' x_{t+1} + u_t^i' R^i_t u_t^i)`` (array index t of
    ``game.costs.Q[i]``/``l[i]``, which weight x_{t+1}).  The episode return is minus the realised
    cost of eq. (2); its expectation under a strategy is minus ``expected_costs(game, strategy)``.
    ``reward_scale=s`` (opt-in, default 1.0) multiplies every reward by s > 0 (``info["cost"]`` and
    its parts stay unscaled): the costs of the car worlds reach 1e5-1e6 per random episode, far
    beyond the value-clipping defaults of common PPO implementations (docs/clients.md).

    ## Episode end

    The game ends at its horizon T by definition (and t is part of the default observation), so
    the T-th step **terminates** every agent (``terminations`` all True, ``truncations`` all
    False): no learner should bootstrap a value past x_T.  A limit outside the game,
    ``max_cycles`` < T, ends the episode after ``max_cycles`` steps with a **truncation**
    (``truncations`` all True).  ``agents`` is then emptied.  There is no other episode end.

    ## Info

    ``reset()`` and every ``step()`` give each agent the same keys, with the same types, shapes
    and dtypes for the whole episode (clients such as TorchRL build their specs from the reset
    info):

    * ``t`` (int): time of the new state (0 at reset);
    * ``cost`` (float): the stage cost (= -reward), and its parts ``state_cost``,
      ``linear_cost``, ``input_cost`` (floats; all 0.0 at reset, when no stage has been paid);
    * ``clipped`` (bool): the agent's action was clipped to its bounds (False at reset);
    * ``applied_action`` (float64 (m_i,)): the input applied after clipping (zeros at reset);
    * games with shared constraints only, three arrays with one entry per row o of C:
      ``constraint_values`` (float64 (O,)): g_o = sum_k C[o, k] x_{k+1} + d[o] evaluated on the
      *realised* states once row o is complete (its last non-zero time index k has been stepped;
      an all-zero row is complete after the first step), 0.0 while it is not yet due; <= 0 means
      satisfied (the game constrains the expectation).  ``constraint_complete`` (bool (O,)): the
      mask of the rows already complete (all False at reset), so ``values[complete]`` are the
      known values.  ``constraint_due`` (bool (O,)): the rows that fell due at this step (each
      row is due exactly once per episode), so ``values[due]`` are this step's new values.  (A
      mask rather than NaN: equality checks such as PettingZoo's seed test compare infos.)  For
      the per-time rows of the paper row o is due at its time t and its value is
      C[o, t] x_{t+1} + d[o].

    Scenario envs add their own keys, present at reset too (see their docstrings).

    ## Errors

    A missing or unknown agent, a wrong shape, a non-numeric, NaN or infinite action, an
    out-of-bounds action with ``clip_actions=False``, or stepping before ``reset``/after the
    episode end raise :class:`~ilqg_envs.errors.InvalidActionError` before any state changes;
    the env stays usable.

    ## Copies

    ``copy.deepcopy(env)`` and pickling (``pickle``/``cloudpickle``, as vector-env libraries do to
    clone an env) give the copy its **own** random stream: the copy's generator is a fresh child
    ``SeedSequence.spawn`` of the original's (the original's stream is unchanged; each further
    copy gets the next child), and so are the action spaces' sampling generators.  Copies are
    therefore reproducible and never draw the same noise as the original or each other.  An
    episode in progress is copied as it is (its noise was drawn at reset); the copy's next reset
    without a seed draws from its own stream; ``reset(seed=s)`` seeds it explicitly as always.
    (So a pickle round trip used as a checkpoint does not continue the original's stream: reseed
    after restoring if that matters.)

    ## Rendering

    ``render_mode="rgb_array"``: an (H, W, 3) uint8 line chart of the state components over the
    episode so far, or ``renderer(env)`` when a scenario supplies its own picture;
    ``"human"`` shows the same frame in a matplotlib window.

    ## Subclassing

    Scenario envs override ``_initial_state``, ``_transition``, ``_cost_terms`` and
    ``_observe`` (for instance a nonlinear model whose rewards are the LQ costs in deviation
    coordinates); the API, validation, seeding and info handling stay here.  A scenario that
    adds info keys in ``step`` returns their reset values from ``_reset_info_extras`` and its
    physical bounds from ``default_action_bounds``.

    ## Version history

    * v0: initial version.
    """

    metadata = {
        "render_modes": ["rgb_array", "human"],
        "name": "lq_game_v0",
        "is_parallelizable": True,
        "render_fps": 5,
    }

    #: What the env is (the declaration the wrappers and metrics read): True when it steps its
    #: ``game``'s linear dynamics in the game's coordinates; subclasses with another world set False.
    is_linear_game: bool = True
    #: The :class:`~ilqg_envs.scenarios.base.Scenario` the env steps (None: the game itself).
    scenario = None

    def __init__(
        self,
        game: LQGame,
        *,
        action_low=DEFAULT_BOUNDS,
        action_high=DEFAULT_BOUNDS,
        clip_actions: bool = True,
        observation: str = "full_state_time",
        render_mode: str | None = None,
        renderer: Callable[[LQGameParallelEnv], np.ndarray] | None = None,
        name: str = "lq_game",
        seed: int | None = None,
        max_cycles: int | None = None,
        dtype=np.float32,
        reward_scale: float = 1.0,
    ):
        if not isinstance(game, LQGame):
            raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
        if observation not in OBSERVATION_LAYOUTS:
            raise ConfigError(
                f"observation: expected one of {list(OBSERVATION_LAYOUTS)}, found {observation!r}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"render_mode: expected None or one of {self.metadata['render_modes']}, found {render_mode!r}"
            )
        if renderer is not None and not callable(renderer):
            raise ConfigError(
                f"renderer: expected a callable(env) -> (H, W, 3) uint8 array, found {type(renderer).__name__}"
            )
        if np.dtype(dtype) not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise ConfigError(f"dtype: expected float32 or float64, found {np.dtype(dtype)}")
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ConfigError(f"seed: expected an int or None, found {seed!r}")
        T = game.T
        if max_cycles is not None and (
            not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1
        ):
            raise ConfigError(f"max_cycles: expected an integer >= 1 or None, found {max_cycles!r}")

        self.reward_scale = check_reward_scale(reward_scale)
        self.game = game
        self.T = T
        self.episode_length = T if max_cycles is None else min(T, int(max_cycles))
        self.max_cycles = max_cycles
        self.observation_layout = observation
        self.render_mode = render_mode
        self.renderer = renderer
        self.clip_actions = check_bool(clip_actions, "clip_actions")
        self.dtype = np.dtype(dtype)
        self.metadata = dict(self.metadata, name=name)
        n, N, dims = game.n_states, game.n_players, game.input_dims
        self.possible_agents = [f"agent_{i}" for i in range(N)]
        self.agents: list[str] = []
        self._n, self._N, self._dims = n, N, dims

        # spaces (built once: observation_space(agent) must return the same object every call)
        if is_default_bounds(action_low) or is_default_bounds(action_high):
            d_low, d_high = self.default_action_bounds()
            action_low = d_low if is_default_bounds(action_low) else action_low
            action_high = d_high if is_default_bounds(action_high) else action_high
        low = parse_bounds(action_low, "action_low", self.possible_agents, dims, -np.inf)
        high = parse_bounds(action_high, "action_high", self.possible_agents, dims, np.inf)
        for a, lo, hi in zip(self.possible_agents, low, high):
            if np.any(lo > hi):
                raise ConfigError(f"action_low[{a!r}]: expected <= action_high, found {lo} > {hi}")
        self.action_spaces = {
            a: spaces.Box(lo.astype(np.float32), hi.astype(np.float32), (m,), np.float32)
            for a, lo, hi, m in zip(self.possible_agents, low, high, dims)
        }
        self._bounded = bool(np.isfinite(np.concatenate(low + high)).any())
        self._low, self._high = np.concatenate(low), np.concatenate(high)
        obs_space = self._make_observation_space()
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.state_space = self._make_state_space()
        if seed is not None:
            for k, a in enumerate(self.possible_agents):
                self.action_spaces[a].seed(int(seed) + k)

        self._precompute()
        self._seed = None if seed is None else int(seed)
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None
        self._t = 0
        self._x = np.zeros(n)
        self._states = np.zeros((T + 1, n))
        self._inputs = np.zeros((T, sum(dims)))
        self._started = False
        self._human_fig = None

    # --- construction helpers -------------------------------------------------------------------
    def _make_observation_space(self) -> spaces.Box:
        low, high = observation_bounds(self.observation_layout, self._n, self.T)
        return spaces.Box(low.astype(self.dtype), high.astype(self.dtype), dtype=self.dtype)

    def default_action_bounds(self):
        """(low, high) used for ``action_low``/``action_high="default"``: lists of N arrays (m_i,).

        Here :func:`equilibrium_action_bounds` of the env's game (the abstract linear games);
        scenario envs override it with physical limits.  Called once, in ``__init__``."""
        return equilibrium_action_bounds(self.game)

    def _make_state_space(self) -> spaces.Box:
        return spaces.Box(-np.inf, np.inf, (self._n,), self.dtype)

    def set_game(self, game: LQGame) -> None:
        """Replace the env's game by one of the same sizes (T, n, N, m_i): perturbed dynamics,
        identified costs...  Spaces and agents stay; the next step uses the new matrices."""
        if not isinstance(game, LQGame):
            raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
        old = self.game
        if (game.T, game.n_states, game.input_dims) != (old.T, old.n_states, old.input_dims):
            raise GameDimensionError(
                f"game: expected sizes (T, n, m) = {(old.T, old.n_states, old.input_dims)}, "
                f"found {(game.T, game.n_states, game.input_dims)}"
            )
        if game.is_constrained != old.is_constrained or (
            game.is_constrained and game.constraints.n_constraints != old.constraints.n_constraints
        ):
            raise GameDimensionError(
                "game: expected the same shared constraints layout as the env's game"
            )
        self.game = game
        self._precompute()

    def _precompute(self) -> None:
        """Per-t matrices of the hot path, contiguous float64."""
        g, _n, _N = self.game, self._n, self._N
        dyn, costs = g.dynamics, g.costs
        self._AB = np.ascontiguousarray(
            np.concatenate([dyn.A, dyn.B_all], axis=-1)
        )  # (T, n, n + M)
        self._Qs = np.ascontiguousarray(np.stack(costs.Q, axis=1))  # (T, N, n, n)
        self._Ls = np.ascontiguousarray(np.stack(costs.l, axis=1))  # (T, N, n)
        self._Rbd = costs.R_all
        self._offsets = np.array([s.start for s in dyn.input_slices])
        self._unit_inputs = all(m == 1 for m in self._dims)
        self._slices = dyn.input_slices
        self._L0 = psd_sqrt(dyn.Sigma0)
        self._Lw = psd_sqrt(dyn.W)
        self._mu0 = np.array(dyn.mu0)
        self._onehot = np.eye(g.T + 1, dtype=self.dtype)
        # shared constraints: rows completed at step t (their last non-zero time index is t)
        self._constrained = g.is_constrained
        if self._constrained:
            self._c_active, self._c_Cact, self._c_done = constraint_schedule(g)
            self._c_d = np.array(g.constraints.d)
            self._g_run = np.zeros(len(self._c_d))
            self._g_val = np.zeros(len(self._c_d))
            self._g_known = np.zeros(len(self._c_d), dtype=bool)

    # --- seeding ------------------------------------------------------------------------------
    @property
    def np_random(self) -> np.random.Generator:
        """The env's generator (lazily seeded from the constructor's ``seed``, else from entropy)."""
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random(self._seed)
        return self._np_random

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        if not isinstance(value, np.random.Generator):
            raise ConfigError(
                f"np_random: expected a numpy.random.Generator, found {type(value).__name__}"
            )
        self._np_random, self._np_random_seed = value, -1

    # --- spaces ----------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    @property
    def t(self) -> int:
        """Time index of the current state x_t."""
        return self._t

    # --- hooks (overridden by scenario envs) ------------------------------------------------------
    def _initial_state(self, z0: np.ndarray) -> np.ndarray:
        return self._mu0 + self._L0 @ z0

    def _transition(self, t: int, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        return self._AB[t] @ np.concatenate((x, u)) + w

    # --- a perturbation of the transition in the game's coordinates (DynamicsPerturbation) -------
    _dyn_delta = None

    def set_dynamics_perturbation(self, delta_A, delta_B) -> None:
        """From now on add delta_A_t dx_t + sum_i delta_B^i_t du^i_t to every transition.

        ``delta_A`` (T, n, n) and ``delta_B`` (a list of N arrays (T, n, m_i)) are in the game's
        coordinates (dx, du = :meth:`_linear_coords`; deviations from the reference in the
        nonlinear envs); either may be None.  ``set_dynamics_perturbation(None, None)`` removes it.
        This is the hook :class:`~ilqg_envs.wrappers.DynamicsPerturbation` uses for envs whose
        transition is not their game's linear one.
        """
        T, n = self.game.T, self.game.n_states
        dA = None if delta_A is None else np.asarray(delta_A, dtype=np.float64)
        if dA is not None and (dA.shape != (T, n, n) or not np.isfinite(dA).all()):
            raise GameDimensionError(
                f"delta_A: expected finite values of shape {(T, n, n)}, found {dA.shape}"
            )
        dB = None
        if delta_B is not None:
            parts = list(delta_B)
            dims = self.game.input_dims
            if len(parts) != len(dims):
                raise GameDimensionError(
                    f"delta_B: expected {len(dims)} arrays (one per player), found {len(parts)}"
                )
            for i, (b, m) in enumerate(zip(parts, dims)):
                b = np.asarray(b, dtype=np.float64)
                if b.shape != (T, n, m) or not np.isfinite(b).all():
                    raise GameDimensionError(
                        f"delta_B[{i}]: expected finite values of shape {(T, n, m)}, found {b.shape}"
                    )
            dB = np.concatenate([np.asarray(b, dtype=np.float64) for b in parts], axis=-1)
        self._dyn_delta = None if dA is None and dB is None else (dA, dB)

    def _linear_coords(self, t: int, x: np.ndarray, u: np.ndarray):
        """The game's coordinates (dx_t, du_t) of a state and input (identity for a linear env)."""
        return x, u

    def _perturb_transition(
        self, t: int, x: np.ndarray, u: np.ndarray, x1: np.ndarray
    ) -> np.ndarray:
        dA, dB = self._dyn_delta
        dx, du = self._linear_coords(t, x, u)
        if dA is not None:
            x1 = x1 + dA[t] @ dx
        if dB is not None:
            x1 = x1 + dB[t] @ du
        return x1

    def _lq_cost_terms(self, t: int, x1: np.ndarray, u: np.ndarray):
        """(state (N,), linear (N,), input (N,)) parts of every player's stage cost at x_{t+1}, u_t."""
        sc = (self._Qs[t] @ x1) @ x1
        lc = self._Ls[t] @ x1
        ru = u * (self._Rbd[t] @ u)
        ic = ru if self._unit_inputs else np.add.reduceat(ru, self._offsets)
        return sc, lc, ic

    def _cost_terms(self, t: int, x1: np.ndarray, u: np.ndarray):
        return self._lq_cost_terms(t, x1, u)

    def _observe(self, t: int, x: np.ndarray) -> np.ndarray:
        lay = self.observation_layout
        if lay == "full_state_time":
            obs = np.empty(self._n + 1, dtype=self.dtype)
            obs[:-1] = x
            obs[-1] = t
            return obs
        if lay == "full_state":
            return x.astype(self.dtype)
        return np.concatenate((x.astype(self.dtype), self._onehot[t]))

    # --- API -------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            if not isinstance(seed, (int, np.integer)):
                raise ConfigError(f"seed: expected an int or None, found {seed!r}")
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        z = self.np_random.standard_normal((self.T + 1, self._n))
        self._w = np.einsum("tij,tj->ti", self._Lw, z[1:])
        self._x = np.asarray(self._initial_state(z[0]), dtype=np.float64)
        self._t = 0
        self._states[0] = self._x
        if self._constrained:
            self._g_run[:] = 0.0
            self._g_val[:] = 0.0
            self._g_known[:] = False
        self.agents = list(self.possible_agents)
        self._started = True
        obs = self._observe(0, self._x)
        observations = {a: obs.copy() for a in self.agents}
        extras = self._reset_info_extras()
        infos = {}
        for i, (a, s) in enumerate(zip(self.possible_agents, self._slices)):
            info = {
                "t": 0,
                "cost": 0.0,
                "state_cost": 0.0,
                "linear_cost": 0.0,
                "input_cost": 0.0,
                "clipped": False,
                "applied_action": np.zeros(s.stop - s.start),
            }
            if self._constrained:
                info["constraint_values"] = self._g_val.copy()
                info["constraint_complete"] = self._g_known.copy()
                info["constraint_due"] = np.zeros(len(self._c_d), dtype=bool)
            info.update(extras[i])
            infos[a] = info
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def _action_error(self, actions) -> None:
        """Raise the InvalidActionError that describes what is wrong with ``actions`` (slow path)."""
        if not isinstance(actions, Mapping):
            raise InvalidActionError(
                f"actions: expected a dict {{agent: action}}, found {type(actions).__name__}"
            )
        check_agent_keys(actions, self.possible_agents, self.agents)
        for a, m in zip(self.possible_agents, self._dims):
            try:
                arr = np.asarray(actions[a], dtype=np.float64)
            except (TypeError, ValueError):
                raise InvalidActionError(
                    f"actions[{a!r}]: expected an array of real numbers of shape ({m},), "
                    f"found {type(actions[a]).__name__}"
                ) from None
            if arr.shape != (m,) and not (m == 1 and arr.shape == ()):
                raise InvalidActionError(
                    f"actions[{a!r}]: expected shape ({m},), found {arr.shape}"
                )
            if not np.isfinite(arr).all():
                bad = arr.reshape(-1)[~np.isfinite(arr.reshape(-1))][0]
                raise InvalidActionError(f"actions[{a!r}]: expected finite values, found {bad}")

    def _gather(self, actions) -> np.ndarray:
        """Validate and concatenate the actions into u (M,) float64; nothing is modified."""
        if not isinstance(actions, Mapping) or len(actions) != self._N:
            self._action_error(actions)
        parts = []
        for a, m in zip(self.possible_agents, self._dims):
            try:
                p = np.asarray(actions[a], dtype=np.float64)
            except (KeyError, TypeError, ValueError):
                p = None
            if p is None or p.shape != (m,):
                if p is not None and m == 1 and p.ndim == 0:
                    p = p.reshape(1)
                else:
                    self._action_error(actions)
            parts.append(p)
        u = np.concatenate(parts) if self._N > 1 else parts[0]
        if not np.isfinite(u).all():
            self._action_error(actions)
        return u

    def step(self, actions):
        if not self.agents:
            raise InvalidActionError(
                "step: the episode is over (or reset() was never called); call reset() first"
            )
        u = self._gather(actions)
        clipped = None
        if self._bounded:
            uc = np.minimum(np.maximum(u, self._low), self._high)
            out = uc != u
            if out.any():
                if not self.clip_actions:
                    k = int(np.argmax(out))
                    i = int(np.searchsorted(self._offsets, k, side="right") - 1)
                    raise InvalidActionError(
                        f"actions[{self.possible_agents[i]!r}]: expected values in [{self._low[k]}, {self._high[k]}], "
                        f"found {u[k]}"
                    )
                clipped = [bool(out[s].any()) for s in self._slices]
            u = uc
        t = self._t
        x1 = self._transition(t, self._x, u, self._w[t])
        if self._dyn_delta is not None:
            x1 = self._perturb_transition(t, self._x, u, x1)
        sc, lc, ic = self._cost_terms(t, x1, u)
        cost = sc + lc + ic
        self._x = x1
        self._t = t1 = t + 1
        self._states[t1] = x1
        self._inputs[t] = u

        agents = self.possible_agents
        obs = self._observe(t1, x1)
        observations = {a: obs.copy() for a in agents}
        cl = cost.tolist()
        s = self.reward_scale
        rewards = (
            {a: -c for a, c in zip(agents, cl)}
            if s == 1.0
            else {a: -s * c for a, c in zip(agents, cl)}
        )
        done = t1 >= self.episode_length
        terminations = dict.fromkeys(agents, t1 >= self.T)  # the game's own end
        truncations = dict.fromkeys(agents, done and t1 < self.T)  # an external limit (max_cycles)
        scl, lcl, icl = sc.tolist(), lc.tolist(), ic.tolist()
        infos = {
            a: {
                "t": t1,
                "cost": cl[i],
                "state_cost": scl[i],
                "linear_cost": lcl[i],
                "input_cost": icl[i],
                "clipped": False if clipped is None else clipped[i],
                "applied_action": u[s].copy(),
            }
            for i, (a, s) in enumerate(zip(agents, self._slices))
        }
        if self._constrained:
            rows = self._c_active[t]
            if rows.size:
                self._g_run[rows] += self._c_Cact[t] @ x1
            done_rows = self._c_done[t]
            self._g_val[done_rows] = self._g_run[done_rows] + self._c_d[done_rows]
            self._g_known[done_rows] = True
            due = np.zeros(len(self._c_d), dtype=bool)
            due[done_rows] = True
            for a in agents:
                infos[a]["constraint_values"] = self._g_val.copy()
                infos[a]["constraint_complete"] = self._g_known.copy()
                infos[a]["constraint_due"] = due.copy()
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _reset_info_extras(self) -> list[dict]:
        """Per agent, the reset values of the info keys a scenario adds in ``step`` (none here)."""
        return [{} for _ in self.possible_agents]

    # --- copies: a copy never shares the original's random streams (class docstring, Copies) ----
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_human_fig"] = None
        state.pop("_human_img", None)
        state["_np_random"] = spawn_generator(self.np_random)
        state["_np_random_seed"] = -1
        state["action_spaces"] = spawned_spaces(self.action_spaces)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    def state(self) -> np.ndarray:
        """The global state x_t, shape (n,), in the env's dtype (``state_space``)."""
        return self._x.astype(self.dtype)

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(states (t+1, n), applied inputs (t, M)) of the episode so far, float64 copies."""
        return self._states[: self._t + 1].copy(), self._inputs[: self._t].copy()

    # --- rendering -------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn(
                "You are calling render method without specifying any render mode."
            )
            return None
        frame = (
            self.renderer(self)
            if self.renderer is not None
            else time_series_frame(self._states[: self._t + 1], self.T)
        )
        if self.render_mode == "human":
            self._show(frame)
            return None
        return frame

    def _show(self, frame: np.ndarray) -> None:
        plt = require("matplotlib.pyplot", feature="render_mode='human'")

        if self._human_fig is None:
            plt.ion()
            self._human_fig = plt.figure(self.metadata["name"])
            self._human_img = self._human_fig.add_subplot(111).imshow(frame)
            self._human_fig.axes[0].set_axis_off()
        else:
            self._human_img.set_data(frame)
        self._human_fig.canvas.draw_idle()
        plt.pause(1.0 / self.metadata["render_fps"])

    def close(self):
        if self._human_fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._human_fig)
            self._human_fig = None


def make_paper_linear_env(
    game_seed: int = 0,
    constrained: bool = True,
    horizon: int = 20,
    noise: float = 0.01,
    **env_kwargs,
) -> LQGameParallelEnv:
    """``ilqg/LinearGaussian-v0``: :func:`~ilqg_envs.scenarios.paper_linear_game` as an env.

    ``game_seed`` draws the game's random costs (``paper_linear_game(seed=game_seed, ...)``);
    ``env_kwargs`` (``seed``, ``render_mode``, ``observation``, bounds, ...) go to
    :class:`LQGameParallelEnv`; episodes are seeded by ``reset(seed=...)``.
    """
    from ..scenarios.linear_gaussian import paper_linear_game

    constrained = check_bool(constrained, "constrained")
    game_seed = check_int(game_seed, "game_seed", min=0)
    game = paper_linear_game(seed=game_seed, constrained=constrained, horizon=horizon, noise=noise)
    env_kwargs.setdefault("name", metadata_name("ilqg/LinearGaussian-v0"))
    return LQGameParallelEnv(game, **env_kwargs)


def make_random_game_env(
    n_players: int = 3,
    n_states: int = 4,
    n_inputs=2,
    horizon: int = 20,
    game_seed: int = 0,
    constrained: bool = False,
    n_constraints: int | None = None,
    **env_kwargs,
) -> LQGameParallelEnv:
    """``ilqg/RandomLQGame-v0``: :func:`~ilqg_envs.scenarios.random_game` (N = 3, n = 4, m_i = 2, T = 20 by default).

    ``game_seed`` draws the game (``random_game(..., seed=game_seed)``); ``env_kwargs`` go to
    :class:`LQGameParallelEnv`; episodes are seeded by ``reset(seed=...)``.
    """
    from ..scenarios.linear_gaussian import random_game

    constrained = check_bool(constrained, "constrained")
    game_seed = check_int(game_seed, "game_seed", min=0)
    game = random_game(
        n_players,
        n_states,
        n_inputs,
        horizon,
        seed=game_seed,
        constrained=constrained,
        n_constraints=n_constraints,
    )
    env_kwargs.setdefault("name", metadata_name("ilqg/RandomLQGame-v0"))
    return LQGameParallelEnv(game, **env_kwargs)
