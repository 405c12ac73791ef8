"""A vectorised linear-Gaussian game env: B copies stepped at once in numpy, with automatic reset."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..core.game import LQGame
from ..core.linalg import psd_sqrt
from ..core.validation import check_bool
from ..errors import ConfigError, GameDimensionError, InvalidActionError
from .lq_env import (
    DEFAULT_BOUNDS,
    OBSERVATION_LAYOUTS,
    check_agent_keys,
    check_reward_scale,
    constraint_schedule,
    equilibrium_action_bounds,
    is_default_bounds,
    observation_bounds,
    parse_bounds,
    spawn_generator,
)

__all__ = ["BatchedLQGameEnv"]

#: Episodes of noise drawn per generator call, and the cap on that buffer's size (bytes).
EPISODES_PER_DRAW = 16
NOISE_BUFFER_BYTES = 32 * 2**20


class BatchedLQGameEnv:
    """``num_envs`` copies of :class:`~ilqg_envs.envs.LQGameParallelEnv`'s dynamics, stepped together.

    Every copy follows x_{t+1} = A_t x_t + sum_i B_t^i u_t^i + w_t (eq. (1)) with x_0 ~ N(mu0,
    Sigma0), w_t ~ N(0, W_t).  All copies share the clock t (every episode lasts T steps), so
    they reset together.

    Seeding: ``SeedSequence(seed).spawn(num_envs)`` gives copy b its own PCG64 generator; at each
    (automatic) reset copy b draws z (T+1, n) standard normals from it, x_0 = mu0 + S0^{1/2} z_0 and
    w_t = W_t^{1/2} z_{t+1} (the same layout as :class:`LQGameParallelEnv`, so copy b's episodes
    equal that env's with ``np_random = Generator(PCG64(child_b))``).  Copy b's episodes do not
    depend on ``num_envs``.

    Args:
        game: the :class:`~ilqg_envs.LQGame`.
        num_envs: B >= 1.
        seed: int (or ``numpy.random.SeedSequence``) for the copies' generators.
        action_low, action_high, clip_actions: as in :class:`LQGameParallelEnv` (bounds per agent;
            by default ``"default"``: :func:`~ilqg_envs.envs.lq_env.equilibrium_action_bounds`, which
            contain the equilibrium's inputs with an 8-sigma margin; ``None, None``: unbounded).
        observation: one of ``OBSERVATION_LAYOUTS``; every agent observes the same vector.
        dtype: observation dtype (float32 or float64; default float64, the state's own precision).
        reward_scale: s > 0 multiplying every reward (default 1.0), as in :class:`LQGameParallelEnv`.

    Interface:
        ``reset(seed=None) -> (obs (B, d), info)``.
        ``step(actions) -> (obs (B, d), rewards (B, N), terminated (B,), truncated (B,), info)``
        with ``actions`` a sequence of N arrays (B, m_i) (or a dict {agent: (B, m_i)}).  Rewards
        are minus the stage costs of eq. (2) (see :class:`LQGameParallelEnv`).  ``terminated`` is
        True for every copy on the T-th step (the game ends at T: a termination, as in
        :class:`LQGameParallelEnv`), ``truncated`` is always False (there is no external limit);
        the returned ``obs`` of the T-th step is already the first observation of the next
        episode (automatic reset); the last observation and state of the finished episode are
        ``info["final_observation"]`` and ``info["final_state"]``, and ``info["episode_return"]``
        (B, N) is its return.
        ``info`` has the same keys, shapes and dtypes at reset and at every step except the
        T-th, which adds the three ``final_``/``episode_`` keys: ``t`` (time of the state
        reached, before the automatic reset), ``state_cost``, ``linear_cost``, ``input_cost``
        (B, N) float64 (zeros at reset), ``clipped`` (B, N) bool and, for constrained games,
        ``constraint_values`` (B, O) (row o's value on the realised states once it is complete,
        0.0 while not yet due), ``constraint_complete`` (O,) bool (rows already complete) and
        ``constraint_due`` (O,) bool (the rows that fell due at this step), as in
        :class:`LQGameParallelEnv`.
        ``copy.deepcopy``/pickling gives every copy's generator a fresh ``SeedSequence`` child,
        so a copy never draws the original's noise (its buffered noise is discarded).
        ``states`` (B, n) float64 is the current state of every copy.
    Bad actions raise :class:`~ilqg_envs.errors.InvalidActionError` before any state changes.
    """

    def __init__(
        self,
        game: LQGame,
        num_envs: int,
        seed=0,
        *,
        action_low=DEFAULT_BOUNDS,
        action_high=DEFAULT_BOUNDS,
        clip_actions: bool = True,
        observation: str = "full_state_time",
        dtype=np.float64,
        reward_scale: float = 1.0,
    ):
        if not isinstance(game, LQGame):
            raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
        if (
            not isinstance(num_envs, (int, np.integer))
            or isinstance(num_envs, bool)
            or num_envs < 1
        ):
            raise ConfigError(f"num_envs: expected an integer >= 1, found {num_envs!r}")
        if observation not in OBSERVATION_LAYOUTS:
            raise ConfigError(
                f"observation: expected one of {list(OBSERVATION_LAYOUTS)}, found {observation!r}"
            )
        if np.dtype(dtype) not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise ConfigError(f"dtype: expected float32 or float64, found {np.dtype(dtype)}")
        self.reward_scale = check_reward_scale(reward_scale)
        self.game = game
        self.num_envs = B = int(num_envs)
        self.T = game.T
        self.n_agents = N = game.n_players
        self.possible_agents = [f"agent_{i}" for i in range(N)]
        self.observation_layout = observation
        self.dtype = np.dtype(dtype)
        self.clip_actions = check_bool(clip_actions, "clip_actions")
        n, dims = game.n_states, game.input_dims
        self._n, self._dims = n, dims
        dyn, costs = game.dynamics, game.costs
        self._slices = dyn.input_slices
        M = sum(dims)

        if is_default_bounds(action_low) or is_default_bounds(action_high):
            d_low, d_high = equilibrium_action_bounds(game)
            action_low = d_low if is_default_bounds(action_low) else action_low
            action_high = d_high if is_default_bounds(action_high) else action_high
        low = parse_bounds(action_low, "action_low", self.possible_agents, dims, -np.inf)
        high = parse_bounds(action_high, "action_high", self.possible_agents, dims, np.inf)
        for a, lo, hi in zip(self.possible_agents, low, high):
            if np.any(lo > hi):
                raise ConfigError(f"action_low[{a!r}]: expected <= action_high, found {lo} > {hi}")
        self._low, self._high = np.concatenate(low), np.concatenate(high)
        self._bounded = bool(np.isfinite(np.concatenate([self._low, self._high])).any())

        # per-t matrices for right-multiplying row-stacked states: X_{t+1} = [X | U] @ AB_T[t] + W[t]
        self._ABt = np.ascontiguousarray(
            np.swapaxes(np.concatenate([dyn.A, dyn.B_all], axis=-1), 1, 2)
        )
        self._Qcat = np.ascontiguousarray(
            np.concatenate(costs.Q, axis=-1)
        )  # (T, n, N n): x'[Q_1 .. Q_N]
        self._Lt = np.ascontiguousarray(np.swapaxes(np.stack(costs.l, axis=1), 1, 2))  # (T, n, N)
        self._Rbd = costs.R_all
        S = np.zeros((M, N))
        for i, s in enumerate(self._slices):
            S[s, i] = 1.0
        self._Sel = S
        self._Sel_n = np.kron(np.eye(N), np.ones((n, 1)))  # (N n, N): sums each player's n columns
        self._L0t = psd_sqrt(dyn.Sigma0).T.copy()
        self._Lwt = np.ascontiguousarray(np.swapaxes(psd_sqrt(dyn.W), 1, 2))
        self._mu0 = np.array(dyn.mu0)
        self._constrained = game.is_constrained
        if self._constrained:
            self._c_active, Cact, self._c_done = constraint_schedule(game)
            self._c_CactT = [np.ascontiguousarray(c.T) for c in Cact]
            self._c_d = np.array(game.constraints.d)
            self._g_run = np.zeros((B, len(self._c_d)))
            self._g_val = np.zeros((B, len(self._c_d)))
            self._g_known = np.zeros(len(self._c_d), dtype=bool)

        self._X = np.zeros((B, n))
        self._XU = np.zeros((B, n + M))
        self._t = 0
        self._ret = np.zeros((B, N))
        self._seed_generators(seed)

    # --- seeding ---------------------------------------------------------------------------------
    def _seed_generators(self, seed) -> None:
        if isinstance(seed, np.random.SeedSequence):
            ss = seed
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            ss = np.random.SeedSequence(int(seed))
        else:
            raise ConfigError(
                f"seed: expected an int or a numpy.random.SeedSequence, found {seed!r}"
            )
        self.seed_sequences = ss.spawn(self.num_envs)
        self.generators = [np.random.Generator(np.random.PCG64(c)) for c in self.seed_sequences]
        per_episode = self.num_envs * (self.T + 1) * self._n * 8
        K = int(max(1, min(EPISODES_PER_DRAW, NOISE_BUFFER_BYTES // per_episode)))
        self._z_buf = np.empty((self.num_envs, K, self.T + 1, self._n))
        self._z_next = K

    # --- helpers ---------------------------------------------------------------------------------
    @property
    def t(self) -> int:
        return self._t

    @property
    def states(self) -> np.ndarray:
        """(B, n) float64 copy of every copy's current state."""
        return self._X.copy()

    @property
    def obs_dim(self) -> int:
        lay = self.observation_layout
        return self._n + (
            1 if lay == "full_state_time" else 0 if lay == "full_state" else self.T + 1
        )

    @property
    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low (d,), high (d,)) float64 of every copy's observation (the single env's space)."""
        return observation_bounds(self.observation_layout, self._n, self.T)

    @property
    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low (M,), high (M,)) float64 of the joint input, agents in order (+-inf: unbounded)."""
        return self._low.copy(), self._high.copy()

    def _observe(self) -> np.ndarray:
        B, n, t, lay = self.num_envs, self._n, self._t, self.observation_layout
        obs = np.zeros((B, self.obs_dim), dtype=self.dtype)
        obs[:, :n] = self._X
        if lay == "full_state_time":
            obs[:, n] = t
        elif lay == "full_state_onehot_time":
            obs[:, n + t] = 1.0
        return obs

    def _new_episode(self) -> None:
        _T, _n, _B = self.T, self._n, self.num_envs
        if self._z_next >= self._z_buf.shape[1]:
            # refill K episodes per copy in one call per generator: a Generator's normals drawn
            # in one call equal those drawn in K consecutive calls, so copy b's stream is unchanged
            for b, g in enumerate(self.generators):
                self._z_buf[b] = g.standard_normal(self._z_buf.shape[1:])
            self._z_next = 0
        z = self._z_buf[:, self._z_next]
        self._z_next += 1
        self._X = self._mu0 + z[:, 0] @ self._L0t
        self._W = np.einsum("btj,tji->tbi", z[:, 1:], self._Lwt)  # (T, B, n)
        self._t = 0
        self._ret[:] = 0.0
        if self._constrained:
            self._g_run[:] = 0.0
            self._g_val[:] = 0.0
            self._g_known[:] = False

    def _info0(self) -> dict:
        B, N = self.num_envs, self.n_agents
        info = {
            "t": 0,
            "state_cost": np.zeros((B, N)),
            "linear_cost": np.zeros((B, N)),
            "input_cost": np.zeros((B, N)),
            "clipped": np.zeros((B, N), dtype=bool),
        }
        if self._constrained:
            info["constraint_values"] = self._g_val.copy()
            info["constraint_complete"] = self._g_known.copy()
            info["constraint_due"] = np.zeros(len(self._c_d), dtype=bool)
        return info

    def __getstate__(self):
        state = self.__dict__.copy()
        state["generators"] = [spawn_generator(g) for g in self.generators]
        state["_z_buf"] = np.empty_like(self._z_buf)
        state["_z_next"] = self._z_buf.shape[
            1
        ]  # the copy draws its next episodes from its own streams
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    def reset(self, seed=None):
        """Start a new episode in every copy; ``seed`` (optional) re-seeds all copies first."""
        if seed is not None:
            self._seed_generators(seed)
        self._new_episode()
        return self._observe(), self._info0()

    def _gather(self, actions) -> np.ndarray:
        B, N = self.num_envs, self.n_agents
        if isinstance(actions, Mapping):
            check_agent_keys(actions, self.possible_agents, self.possible_agents)
            actions = [actions[a] for a in self.possible_agents]
        elif not isinstance(actions, Sequence) and not (
            isinstance(actions, np.ndarray) and actions.ndim == 3
        ):
            raise InvalidActionError(
                f"actions: expected a sequence of {N} arrays (num_envs, m_i), found "
                f"{type(actions).__name__}"
            )
        if len(actions) != N:
            raise InvalidActionError(
                f"actions: expected {N} arrays (one per agent), found {len(actions)}"
            )
        U = self._XU[:, self._n :]
        for i, (a, m) in enumerate(zip(actions, self._dims)):
            try:
                arr = np.asarray(a, dtype=np.float64)
            except (TypeError, ValueError):
                raise InvalidActionError(
                    f"actions[{i}]: expected an array of real numbers of shape ({B}, {m}), "
                    f"found {type(a).__name__}"
                ) from None
            if arr.shape != (B, m):
                raise InvalidActionError(
                    f"actions[{i}]: expected shape ({B}, {m}), found {arr.shape}"
                )
            if not np.isfinite(arr).all():
                b, k = np.argwhere(~np.isfinite(arr))[0]
                raise InvalidActionError(
                    f"actions[{i}]: expected finite values, found {arr[b, k]} at copy {b}"
                )
        # validated: only now write into the scratch buffer
        for a, s in zip(actions, self._slices):
            U[:, s] = a
        return U

    # --- hooks (overridden by batched nonlinear worlds, ilqg_envs.envs.batched_worlds) ----------
    def _advance(self, t: int, U: np.ndarray) -> np.ndarray:
        """x_{t+1} of every copy (B, n) from the current states and the inputs U (B, M), noise included."""
        self._XU[:, : self._n] = self._X
        X1 = self._XU @ self._ABt[t]
        X1 += self._W[t]
        return X1

    def _game_coords(self, t: int, X1: np.ndarray, U: np.ndarray):
        """The game's coordinates (dx_{t+1}, du_t) in which the stage costs are evaluated (identity here)."""
        return X1, U

    def step(self, actions):
        U = self._gather(actions)  # a view of the scratch buffer _XU; the state is _X, _t, _W
        B, N, t = self.num_envs, self.n_agents, self._t
        clipped = np.zeros((B, N), dtype=bool)
        if self._bounded:
            Uc = np.minimum(np.maximum(U, self._low), self._high)
            out = Uc != U
            if out.any():
                if not self.clip_actions:
                    b, k = np.argwhere(out)[0]
                    i = next(j for j, s in enumerate(self._slices) if s.start <= k < s.stop)
                    raise InvalidActionError(
                        f"actions[{i}]: expected values in [{self._low[k]}, {self._high[k]}], "
                        f"found {U[b, k]} at copy {b}"
                    )
                clipped = (out.astype(np.float64) @ self._Sel) > 0
                U[:] = Uc
        X1 = self._advance(t, U)
        dX1, dU = self._game_coords(t, X1, U)
        sc = ((dX1 @ self._Qcat[t]) * np.tile(dX1, N)) @ self._Sel_n
        lc = dX1 @ self._Lt[t]
        ic = (dU * (dU @ self._Rbd[t])) @ self._Sel
        rewards = -(sc + lc + ic)
        if self.reward_scale != 1.0:
            rewards *= self.reward_scale
        self._ret += rewards
        self._X = X1
        self._t = t + 1
        info = {
            "t": t + 1,
            "state_cost": sc,
            "linear_cost": lc,
            "input_cost": ic,
            "clipped": clipped,
        }
        if self._constrained:
            rows = self._c_active[t]
            if rows.size:
                self._g_run[:, rows] += (
                    dX1 @ self._c_CactT[t]
                )  # game coordinates (deviations in the worlds)
            done_rows = self._c_done[t]
            self._g_val[:, done_rows] = self._g_run[:, done_rows] + self._c_d[done_rows]
            self._g_known[done_rows] = True
            due = np.zeros(len(self._c_d), dtype=bool)
            due[done_rows] = True
            info["constraint_values"] = self._g_val.copy()
            info["constraint_complete"] = self._g_known.copy()
            info["constraint_due"] = due
        done = self._t >= self.T
        terminated = np.full(B, done)
        truncated = np.zeros(B, dtype=bool)
        if done:
            info["final_observation"] = self._observe()
            info["final_state"] = X1
            info["episode_return"] = self._ret.copy()
            self._new_episode()
        return self._observe(), rewards, terminated, truncated, info
