"""A native PettingZoo ``ParallelEnv`` over any :class:`~ilqg_envs.LQGame`.

Also the entry points of ``ilqg/LinearGaussian-v0`` (:func:`make_paper_linear_env`) and
``ilqg/RandomLQGame-v0`` (:func:`make_random_game_env`).
"""

from __future__ import annotations

from typing import Callable, Mapping

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from ..core.linalg import psd_sqrt
from ..core.game import LQGame
from ..errors import ConfigError, GameDimensionError, InvalidActionError
from .rendering import time_series_frame

__all__ = ["LQGameParallelEnv", "OBSERVATION_LAYOUTS", "make_paper_linear_env", "make_random_game_env"]

#: Observation layouts of :class:`LQGameParallelEnv` (every agent sees the same vector).
OBSERVATION_LAYOUTS = ("full_state_time", "full_state", "full_state_onehot_time")


def parse_bounds(value, name: str, agents, dims, default: float) -> list[np.ndarray]:
    """None | scalar | sequence of N (scalars or (m_i,) arrays) | {agent: ...} -> N float64 arrays."""
    if value is None:
        return [np.full(m, default) for m in dims]
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(agents))
        if unknown:
            raise ConfigError(f"{name}: expected keys among {list(agents)}, found unknown {unknown}")
        items = [value.get(a) for a in agents]
    elif np.isscalar(value):
        items = [value] * len(agents)
    else:
        items = list(value)
        if len(items) != len(agents):
            raise ConfigError(f"{name}: expected a scalar, a dict or {len(agents)} per-agent bounds, found {len(items)}")
    out = []
    for a, m, v in zip(agents, dims, items):
        if v is None:
            out.append(np.full(m, default))
            continue
        try:
            arr = np.broadcast_to(np.asarray(v, dtype=np.float64), (m,)).copy()
        except (TypeError, ValueError):
            raise ConfigError(f"{name}[{a!r}]: expected a number or an array of shape ({m},), found {v!r}") from None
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
    return active, [np.ascontiguousarray(C[rows, t]) for t, rows in enumerate(active)], \
        [np.flatnonzero(last == t) for t in range(T)]


def check_agent_keys(actions: Mapping, possible_agents, live_agents) -> None:
    """Raise InvalidActionError on the first unknown key of ``actions`` or missing live agent."""
    unknown = [a for a in actions if a not in possible_agents]
    if unknown:
        raise InvalidActionError(f"actions: unknown agent {unknown[0]!r}; expected keys {list(possible_agents)}")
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

    Agent i's action is its input u_t^i: ``Box(low_i, high_i, (m_i,), float32)``.  Bounds are
    unbounded by default; ``action_low``/``action_high`` take a scalar, a list of N per-agent
    arrays (m_i,) or a dict {agent: array}.  Out-of-bounds actions are clipped
    (``clip_actions=True``, reported in ``info["clipped"]`` and ``info["applied_action"]``) or
    rejected (``clip_actions=False``).  Actions of shape (m_i,) (or a scalar when m_i = 1) of any
    float dtype are accepted; they are applied in float64.

    ## Observation space

    Every agent observes the same vector (``observation=``):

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

    ## Episode end

    After T steps (or ``max_cycles`` < T) every agent is truncated (``truncations`` all True,
    ``terminations`` all False) and ``agents`` is emptied.  There is no other termination.

    ## Info

    ``reset``: ``{"t": 0}`` per agent.  ``step``: per agent ``t`` (time of the new state),
    ``cost`` (the stage cost, = -reward), its parts ``state_cost``, ``linear_cost``,
    ``input_cost``, and ``clipped`` (bool); with bounds also ``applied_action`` (float64).  For
    games with shared constraints also ``constraint_rows`` (indices o of the rows whose last
    time is this step) and ``constraint_values`` = sum_k C[o, k] x_{k+1} + d[o] for those rows,
    evaluated on the *realised* states (<= 0 means satisfied; the game constrains their
    expectation).  For the per-time rows of the paper this is C[o, t] x_{t+1} + d[o].

    ## Errors

    A missing or unknown agent, a wrong shape, a non-numeric, NaN or infinite action, an
    out-of-bounds action with ``clip_actions=False``, or stepping before ``reset``/after the
    episode end raise :class:`~ilqg_envs.errors.InvalidActionError` before any state changes;
    the env stays usable.

    ## Rendering

    ``render_mode="rgb_array"``: an (H, W, 3) uint8 line chart of the state components over the
    episode so far, or ``renderer(env)`` when a scenario supplies its own picture;
    ``"human"`` shows the same frame in a matplotlib window.

    ## Subclassing

    Scenario envs override ``_initial_state``, ``_transition``, ``_cost_terms`` and
    ``_observe`` (for instance a nonlinear model whose rewards are the LQ costs in deviation
    coordinates); the API, validation, seeding and info handling stay here.

    ## Version history

    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "name": "lq_game_v0", "is_parallelizable": True,
                "render_fps": 5}

    #: What the env is (the declaration the wrappers and metrics read): True when it steps its
    #: ``game``'s linear dynamics in the game's coordinates; subclasses with another world set False.
    is_linear_game: bool = True
    #: The :class:`~ilqg_envs.scenarios.base.Scenario` the env steps (None: the game itself).
    scenario = None

    def __init__(self, game: LQGame, *, action_low=None, action_high=None, clip_actions: bool = True,
                 observation: str = "full_state_time", render_mode: str | None = None,
                 renderer: Callable[["LQGameParallelEnv"], np.ndarray] | None = None, name: str = "lq_game",
                 seed: int | None = None, max_cycles: int | None = None, dtype=np.float32):
        if not isinstance(game, LQGame):
            raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
        if observation not in OBSERVATION_LAYOUTS:
            raise ConfigError(f"observation: expected one of {list(OBSERVATION_LAYOUTS)}, found {observation!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode: expected None or one of {self.metadata['render_modes']}, found {render_mode!r}")
        if renderer is not None and not callable(renderer):
            raise ConfigError(f"renderer: expected a callable(env) -> (H, W, 3) uint8 array, found {type(renderer).__name__}")
        if np.dtype(dtype) not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise ConfigError(f"dtype: expected float32 or float64, found {np.dtype(dtype)}")
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ConfigError(f"seed: expected an int or None, found {seed!r}")
        T = game.T
        if max_cycles is not None and (not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1):
            raise ConfigError(f"max_cycles: expected an integer >= 1 or None, found {max_cycles!r}")

        self.game = game
        self.T = T
        self.episode_length = T if max_cycles is None else min(T, int(max_cycles))
        self.max_cycles = max_cycles
        self.observation_layout = observation
        self.render_mode = render_mode
        self.renderer = renderer
        self.clip_actions = bool(clip_actions)
        self.dtype = np.dtype(dtype)
        self.metadata = dict(self.metadata, name=name)
        n, N, dims = game.n_states, game.n_players, game.input_dims
        self.possible_agents = [f"agent_{i}" for i in range(N)]
        self.agents: list[str] = []
        self._n, self._N, self._dims = n, N, dims

        # spaces (built once: observation_space(agent) must return the same object every call)
        low = parse_bounds(action_low, "action_low", self.possible_agents, dims, -np.inf)
        high = parse_bounds(action_high, "action_high", self.possible_agents, dims, np.inf)
        for a, lo, hi in zip(self.possible_agents, low, high):
            if np.any(lo > hi):
                raise ConfigError(f"action_low[{a!r}]: expected <= action_high, found {lo} > {hi}")
        self.action_spaces = {a: spaces.Box(lo.astype(np.float32), hi.astype(np.float32), (m,), np.float32)
                              for a, lo, hi, m in zip(self.possible_agents, low, high, dims)}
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
        n, T = self._n, self.T
        if self.observation_layout == "full_state":
            low, high = np.full(n, -np.inf), np.full(n, np.inf)
        elif self.observation_layout == "full_state_time":
            low, high = np.r_[np.full(n, -np.inf), 0.0], np.r_[np.full(n, np.inf), float(T)]
        else:
            low, high = np.r_[np.full(n, -np.inf), np.zeros(T + 1)], np.r_[np.full(n, np.inf), np.ones(T + 1)]
        return spaces.Box(low.astype(self.dtype), high.astype(self.dtype), dtype=self.dtype)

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
                f"found {(game.T, game.n_states, game.input_dims)}")
        if game.is_constrained != old.is_constrained or (
                game.is_constrained and game.constraints.n_constraints != old.constraints.n_constraints):
            raise GameDimensionError("game: expected the same shared constraints layout as the env's game")
        self.game = game
        self._precompute()

    def _precompute(self) -> None:
        """Per-t matrices of the hot path, contiguous float64."""
        g, n, N = self.game, self._n, self._N
        dyn, costs = g.dynamics, g.costs
        self._AB = np.ascontiguousarray(np.concatenate([dyn.A, dyn.B_all], axis=-1))  # (T, n, n + M)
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
            raise ConfigError(f"np_random: expected a numpy.random.Generator, found {type(value).__name__}")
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
            raise GameDimensionError(f"delta_A: expected finite values of shape {(T, n, n)}, found {dA.shape}")
        dB = None
        if delta_B is not None:
            parts = list(delta_B)
            dims = self.game.input_dims
            if len(parts) != len(dims):
                raise GameDimensionError(f"delta_B: expected {len(dims)} arrays (one per player), found {len(parts)}")
            for i, (b, m) in enumerate(zip(parts, dims)):
                b = np.asarray(b, dtype=np.float64)
                if b.shape != (T, n, m) or not np.isfinite(b).all():
                    raise GameDimensionError(f"delta_B[{i}]: expected finite values of shape {(T, n, m)}, found {b.shape}")
            dB = np.concatenate([np.asarray(b, dtype=np.float64) for b in parts], axis=-1)
        self._dyn_delta = None if dA is None and dB is None else (dA, dB)

    def _linear_coords(self, t: int, x: np.ndarray, u: np.ndarray):
        """The game's coordinates (dx_t, du_t) of a state and input (identity for a linear env)."""
        return x, u

    def _perturb_transition(self, t: int, x: np.ndarray, u: np.ndarray, x1: np.ndarray) -> np.ndarray:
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
        self.agents = list(self.possible_agents)
        self._started = True
        obs = self._observe(0, self._x)
        observations = {a: obs.copy() for a in self.agents}
        infos = {a: {"t": 0} for a in self.agents}
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def _action_error(self, actions) -> None:
        """Raise the InvalidActionError that describes what is wrong with ``actions`` (slow path)."""
        if not isinstance(actions, Mapping):
            raise InvalidActionError(f"actions: expected a dict {{agent: action}}, found {type(actions).__name__}")
        check_agent_keys(actions, self.possible_agents, self.agents)
        for a, m in zip(self.possible_agents, self._dims):
            try:
                arr = np.asarray(actions[a], dtype=np.float64)
            except (TypeError, ValueError):
                raise InvalidActionError(f"actions[{a!r}]: expected an array of real numbers of shape ({m},), "
                                         f"found {type(actions[a]).__name__}") from None
            if arr.shape != (m,) and not (m == 1 and arr.shape == ()):
                raise InvalidActionError(f"actions[{a!r}]: expected shape ({m},), found {arr.shape}")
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
            raise InvalidActionError("step: the episode is over (or reset() was never called); call reset() first")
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
                        f"found {u[k]}")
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
        rewards = {a: -c for a, c in zip(agents, cl)}
        done = t1 >= self.episode_length
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, done)
        scl, lcl, icl = sc.tolist(), lc.tolist(), ic.tolist()
        infos = {a: {"t": t1, "cost": cl[i], "state_cost": scl[i], "linear_cost": lcl[i], "input_cost": icl[i],
                     "clipped": False if clipped is None else clipped[i]}
                 for i, a in enumerate(agents)}
        if self._bounded:
            for a, s in zip(agents, self._slices):
                infos[a]["applied_action"] = u[s].copy()
        if self._constrained:
            rows = self._c_active[t]
            if rows.size:
                self._g_run[rows] += self._c_Cact[t] @ x1
            done_rows = self._c_done[t]
            vals = self._g_run[done_rows] + self._c_d[done_rows]
            for a in agents:
                infos[a]["constraint_rows"] = done_rows
                infos[a]["constraint_values"] = vals
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state x_t, shape (n,), in the env's dtype (``state_space``)."""
        return self._x.astype(self.dtype)

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(states (t+1, n), applied inputs (t, M)) of the episode so far, float64 copies."""
        return self._states[: self._t + 1].copy(), self._inputs[: self._t].copy()

    # --- rendering -------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("You are calling render method without specifying any render mode.")
            return None
        frame = self.renderer(self) if self.renderer is not None else time_series_frame(
            self._states[: self._t + 1], self.T)
        if self.render_mode == "human":
            self._show(frame)
            return None
        return frame

    def _show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt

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


def make_paper_linear_env(game_seed: int = 0, constrained: bool = True, horizon: int = 20, noise: float = 0.01,
                          **env_kwargs) -> LQGameParallelEnv:
    """``ilqg/LinearGaussian-v0``: :func:`~ilqg_envs.scenarios.paper_linear_game` as an env.

    ``game_seed`` draws the game's random costs (``paper_linear_game(seed=game_seed, ...)``);
    ``env_kwargs`` (``seed``, ``render_mode``, ``observation``, bounds, ...) go to
    :class:`LQGameParallelEnv`; episodes are seeded by ``reset(seed=...)``.
    """
    from ..scenarios.linear_gaussian import paper_linear_game

    game = paper_linear_game(seed=game_seed, constrained=constrained, horizon=horizon, noise=noise)
    env_kwargs.setdefault("name", "linear_gaussian_v0")
    return LQGameParallelEnv(game, **env_kwargs)


def make_random_game_env(n_players: int = 3, n_states: int = 4, n_inputs=2, horizon: int = 20, game_seed: int = 0,
                         constrained: bool = False, n_constraints: int | None = None,
                         **env_kwargs) -> LQGameParallelEnv:
    """``ilqg/RandomLQGame-v0``: :func:`~ilqg_envs.scenarios.random_game` (N = 3, n = 4, m_i = 2, T = 20 by default).

    ``game_seed`` draws the game (``random_game(..., seed=game_seed)``); ``env_kwargs`` go to
    :class:`LQGameParallelEnv`; episodes are seeded by ``reset(seed=...)``.
    """
    from ..scenarios.linear_gaussian import random_game

    game = random_game(n_players, n_states, n_inputs, horizon, seed=game_seed, constrained=constrained,
                       n_constraints=n_constraints)
    env_kwargs.setdefault("name", "random_lq_game_v0")
    return LQGameParallelEnv(game, **env_kwargs)
