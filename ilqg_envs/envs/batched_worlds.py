"""Batched versions of the suite's envs: ``make_batched(env_id, num_envs, seed=0)``.

* The linear games (``ilqg/LinearGaussian-v0``, ``ilqg/RandomLQGame-v0``,
  ``ilqg/IntersectionLinear-v0``, ``ilqg/IntersectionConstrained-v0``):
  :class:`~ilqg_envs.envs.batched.BatchedLQGameEnv` on the env's game (shared constraints
  included: their values are in ``info`` as in the single env).
* The nonlinear worlds (``ilqg/IntersectionNonlinear-v0``, ``ilqg/LaneChange-v0``,
  ``ilqg/UnicycleRobots-v0``): :class:`BatchedWorldEnv`, the same API on B copies of the world
  stepped together: the cars with a vectorised RK4 step (:func:`unicycle_rk4_batched`), the robots
  with their scenario's (batched) ``nonlinear_step``.
* ``ilqg/IntersectionHighway-v0`` is excluded: highway-env steps one simulator per env, with no
  batched form; :func:`make_batched` raises :class:`~ilqg_envs.errors.ConfigError` for it.

A copy b of a batched env with seed s steps exactly like the single env whose ``np_random`` is
``numpy.random.Generator(numpy.random.PCG64(SeedSequence(s).spawn(B)[b]))`` (the layout of
:class:`BatchedLQGameEnv`): same observations, rewards and states for the same actions
(``tests/test_batched_worlds.py``).  Copy b's stream does not depend on B.

Rewards of the world envs are the single envs' default ``reward="lq"``: minus the game's stage
cost at the deviations from the reference (the intersection's ``reward="true"`` is not batched).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .batched import BatchedLQGameEnv
from .registry import ENV_SPECS, env_spec, make

__all__ = ["BatchedWorldEnv", "make_batched", "unicycle_rk4_batched", "BATCHED_KINDS"]

#: How each env id is batched ("linear", "cars", "robots": ``EnvSpec.batched``); absent ids are
#: not batchable.
BATCHED_KINDS = {i: s.batched for i, s in ENV_SPECS.items() if s.batched is not None}
_BATCHED_KEYS = ("action_low", "action_high", "clip_actions", "observation", "reward_scale")


def unicycle_rk4_batched(X: np.ndarray, U: np.ndarray, dt: float, n_cars: int) -> np.ndarray:
    """One classical RK4 step of every car of every copy: X (B, 4 N), U (B, 2 N) -> (B, 4 N).

    theta and v are linear in time within a step and the right-hand side does not depend on the
    position, so RK4's stages 2 and 3 coincide and the position update is Simpson's rule on
    v(s) (cos theta(s), sin theta(s)) at s = 0, dt/2, dt (the single env's arithmetic).
    """
    B = X.shape[0]
    s = X.reshape(B, n_cars, 4)
    u = U.reshape(B, n_cars, 2)
    th0, v0, w, a = s[..., 2], s[..., 3], u[..., 0], u[..., 1]
    thm, th1 = th0 + (0.5 * dt) * w, th0 + dt * w
    vm, v1 = v0 + (0.5 * dt) * a, v0 + dt * a
    h = dt / 6.0
    out = np.empty_like(s)
    # written out term by term: numpy reductions over axes of length 3 cost more than the arithmetic
    out[..., 0] = s[..., 0] + h * (v0 * np.cos(th0) + 4.0 * vm * np.cos(thm) + v1 * np.cos(th1))
    out[..., 1] = s[..., 1] + h * (v0 * np.sin(th0) + 4.0 * vm * np.sin(thm) + v1 * np.sin(th1))
    out[..., 2] = th1
    out[..., 3] = v1
    return out.reshape(B, -1)


class BatchedWorldEnv(BatchedLQGameEnv):
    """B copies of a scenario's nonlinear world, with :class:`BatchedLQGameEnv`'s API.

    Every copy starts at x_0 = x_bar_0 + mu0 + Sigma0^{1/2} z_0 and steps
    x_{t+1} = world(t, x_t, u_t) + W_t^{1/2} z_{t+1} (absolute states and inputs, the noise layout of
    :class:`BatchedLQGameEnv`); rewards are minus the game's stage costs of eq. (2) at the
    deviations (``scenario.to_deviation(t+1, x_{t+1})``, u_t - u_bar_t).  Observations are
    [x_t, t] of the absolute state (or of the deviation with ``coordinates="deviation"``).

    Args:
        scenario: a :class:`~ilqg_envs.scenarios.base.Scenario` (its game fixes T, n, N, m_i).
        num_envs, seed: as :class:`BatchedLQGameEnv`.
        world: ``world(t, X (B, n), U (B, M)) -> X1 (B, n)``, the noise-free step of every copy.
        coordinates: ``"absolute"`` (default) or ``"deviation"`` observations.
        **kwargs: ``action_low``, ``action_high``, ``clip_actions``, ``observation``, ``dtype``.

    ``states`` are absolute; ``info["final_state"]`` too.
    """

    def __init__(
        self, scenario, num_envs: int, seed=0, *, world, coordinates: str = "absolute", **kwargs
    ):
        if coordinates not in ("absolute", "deviation"):
            raise ConfigError(
                f"coordinates: expected 'absolute' or 'deviation', found {coordinates!r}"
            )
        if not callable(world):
            raise ConfigError(
                f"world: expected a callable (t, X, U) -> X1, found {type(world).__name__}"
            )
        self.scenario = scenario
        self.coordinates = coordinates
        self._world = world
        self._ref_x = np.ascontiguousarray(scenario.reference_states)
        self._ref_u = np.ascontiguousarray(scenario.reference_inputs)
        super().__init__(scenario.game, num_envs, seed, **kwargs)

    def _new_episode(self) -> None:
        super()._new_episode()
        self._X = self._X + self._ref_x[0]

    def _observe(self) -> np.ndarray:
        if self.coordinates == "absolute":
            return super()._observe()
        X = self._X
        self._X = self.scenario.to_deviation(self._t, X)
        try:
            return super()._observe()
        finally:
            self._X = X

    def _advance(self, t: int, U: np.ndarray) -> np.ndarray:
        return self._world(t, self._X, U) + self._W[t]

    def _game_coords(self, t: int, X1: np.ndarray, U: np.ndarray):
        return self.scenario.to_deviation(t + 1, X1), U - self._ref_u[t]


def make_batched(env_id: str, num_envs: int, seed=0, **kwargs):
    """The batched version of a registered env (module docstring).

    Args:
        env_id: a registered id (``ilqg_envs.list_envs()``), except ``ilqg/IntersectionHighway-v0``.
        num_envs: B >= 1.
        seed: int or ``numpy.random.SeedSequence`` of the copies' generators.
        **kwargs: the single env's options (scenario options, ``observation``, bounds ...); the
            batched env takes ``action_low``, ``action_high``, ``clip_actions``, ``observation``,
            and the rest builds the single env whose game, scenario and bounds are used.

    Returns:
        :class:`BatchedLQGameEnv` (linear games) or :class:`BatchedWorldEnv`.

    Raises:
        ConfigError: unknown id, the highway env, or bad options.
    """
    env_spec(env_id)  # a registered id
    if env_id not in BATCHED_KINDS:
        raise ConfigError(
            f"env_id: {env_id!r} has no batched version (highway-env steps one simulator per env); "
            f"expected one of {sorted(BATCHED_KINDS)}"
        )
    batched_kw = {k: kwargs.pop(k) for k in _BATCHED_KEYS if k in kwargs}
    single = make(env_id, **kwargs)
    single = getattr(single, "unwrapped", single)
    kind = BATCHED_KINDS[env_id]
    if single._bounded:  # the single env's bounds (e.g. the robots' wheel limits) unless overridden
        lows = np.split(single._low, np.cumsum(single._dims)[:-1])
        highs = np.split(single._high, np.cumsum(single._dims)[:-1])
        batched_kw.setdefault("action_low", lows)
        batched_kw.setdefault("action_high", highs)
        batched_kw.setdefault("clip_actions", single.clip_actions)
    batched_kw.setdefault("observation", single.observation_layout)
    if kind == "linear":
        return BatchedLQGameEnv(single.game, num_envs, seed, **batched_kw)
    sc = single.scenario
    if kind == "cars":
        dt, N = float(sc.dt), int(sc.n_cars)

        def world(t, X, U):
            return unicycle_rk4_batched(X, U, dt, N)

        return BatchedWorldEnv(sc, num_envs, seed, world=world, **batched_kw)
    integrator = single.integrator

    def robots(t, X, U):
        return sc.nonlinear_step(t, X, U, integrator=integrator)

    return BatchedWorldEnv(
        sc, num_envs, seed, world=robots, coordinates=single.coordinates, **batched_kw
    )
