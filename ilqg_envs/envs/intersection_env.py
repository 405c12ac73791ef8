"""The three-car intersection as PettingZoo envs: the linearised LQ game and the nonlinear (RK4) model.

* :func:`make_intersection_linear_env` (``ilqg/IntersectionLinear-v0``): the generic
  :class:`~ilqg_envs.envs.lq_env.LQGameParallelEnv` over
  :func:`~ilqg_envs.scenarios.intersection.intersection_game`, in the game's (re-centred) coordinates,
  with a picture of the road, the cars and their trails.
* :class:`IntersectionNonlinearEnv` (``ilqg/IntersectionNonlinear-v0``): the same cars stepped on
  the nonlinear unicycle model with RK4, in absolute coordinates, rewards = minus the true stage
  costs, so that an LQ policy of the game meets real model mismatch.
* :func:`lq_action_fn`: turns an :class:`~ilqg_envs.core.game.AffineStrategy` of the game into a
  per-step action function for either env.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable

import numpy as np

from ..core.game import AffineStrategy
from ..errors import ConfigError, GameDimensionError
from ..scenarios.intersection import (
    IntersectionScenario,
    intersection_scenario,
    pair_distances,
    stage_costs,
)
from .batched_worlds import unicycle_rk4_batched
from .lq_env import LQGameParallelEnv
from .registry import metadata_name
from .rendering import Canvas, Viewport, color, lighten

__all__ = [
    "make_intersection_linear_env",
    "IntersectionNonlinearEnv",
    "IntersectionWorldEnv",
    "IntersectionRenderer",
    "lq_action_fn",
    "HEADING_RATE_LIMIT",
    "ACCELERATION_LIMIT",
    "car_input_bounds",
]

#: Default actuator limits of every car (the envs' default action bounds): |theta_dot| <= 2.5 rad/s
#: (about 140 deg/s, a car turning hard at walking pace) and |v_dot| <= 2.5 m/s^2 (highway-env's
#: +-5 m/s^2 actuator range at the default world scale 2 of ``ilqg/IntersectionHighway-v0``).  The
#: scenario's reference uses at most 0.61 rad/s and 0.62 m/s^2, and its equilibrium's inputs stay
#: within about 7 standard deviations of these limits.
HEADING_RATE_LIMIT = 2.5
ACCELERATION_LIMIT = 2.5


def car_input_bounds(scenario: IntersectionScenario, coordinates: str = "absolute"):
    """(low, high), lists of N arrays (2,), of the cars' inputs (theta_dot, v_dot) under the limits.

    ``"absolute"``: +-(HEADING_RATE_LIMIT, ACCELERATION_LIMIT).  ``"deviation"`` (the linear env's
    du_t = u_t - u_bar_t): the largest constant box, the same for every car (so the agents share one
    action space), that keeps every car's u_bar_t + du_t within the limits at every t, i.e.
    [-lim - min_{t,i} u_bar_t^i, lim - max_{t,i} u_bar_t^i].
    """
    lim = np.array([HEADING_RATE_LIMIT, ACCELERATION_LIMIT])
    N = scenario.config.n_cars
    if coordinates == "absolute":
        return [-lim.copy() for _ in range(N)], [lim.copy() for _ in range(N)]
    ref = np.asarray(scenario.reference_inputs).reshape(-1, N, 2)
    low, high = -lim - ref.min(axis=(0, 1)), lim - ref.max(axis=(0, 1))
    return [low.copy() for _ in range(N)], [high.copy() for _ in range(N)]


#: Keyword arguments that go to the env rather than to the scenario's configuration.
_ENV_KEYS = tuple(
    p
    for p in inspect.signature(LQGameParallelEnv.__init__).parameters
    if p not in ("self", "game", "renderer", "name")
)


def _split_kwargs(kwargs: dict) -> tuple[dict, dict]:
    env_kw = {k: v for k, v in kwargs.items() if k in _ENV_KEYS}
    return env_kw, {k: v for k, v in kwargs.items() if k not in _ENV_KEYS}


def _scenario(scenario, scenario_kw) -> IntersectionScenario:
    if scenario is None:
        return intersection_scenario(**scenario_kw)
    if not isinstance(scenario, IntersectionScenario):
        raise ConfigError(
            f"scenario: expected an IntersectionScenario, found {type(scenario).__name__}"
        )
    if scenario_kw:
        raise ConfigError(
            f"scenario: given together with scenario options {sorted(scenario_kw)}; pass one or the other"
        )
    return scenario


# ----------------------------------------------------------------------------------------------
# rendering


class IntersectionRenderer:
    """Draws the road, the goals, the reference paths, the cars and their trails: callable(env) -> frame.

    Args:
        scenario: the :class:`~ilqg_envs.scenarios.intersection.IntersectionScenario`.
        coordinates: ``"deviation"`` when the env's states are the game's coordinates (offsets from
            ``scenario.reference_states``: the linear env), ``"absolute"`` for the nonlinear env.
        size: frame side in pixels (square frames).
        extent: half width of the drawn world square, in metres (5.0).
    """

    CAR_LENGTH = 0.8  # m: the collision distance of the scenario
    CAR_WIDTH = 0.4
    ROAD_HALF_WIDTH = 2.0  # two lanes of 2 m, lane centres at +-1 m

    def __init__(
        self,
        scenario: IntersectionScenario,
        coordinates: str = "absolute",
        size: int = 400,
        extent: float = 5.0,
    ):
        if coordinates not in ("absolute", "deviation"):
            raise ConfigError(
                f"coordinates: expected 'absolute' or 'deviation', found {coordinates!r}"
            )
        if not isinstance(size, (int, np.integer)) or size < 64:
            raise ConfigError(f"render_size: expected an integer >= 64, found {size!r}")
        self.scenario = scenario
        self.coordinates = coordinates
        self.size = int(size)
        self.view = Viewport((-extent, extent, -extent, extent), (0, 0, self.size, self.size))
        self._px_per_m = self.view.scale_x
        self._background = self._draw_background()

    def _draw_background(self) -> np.ndarray:
        s, v, ppm = self.size, self.view, self._px_per_m
        c = Canvas(s, s, (196, 220, 180))
        w = self.ROAD_HALF_WIDTH
        x0, y0 = v(-w, w)
        x1, y1 = v(w, -w)
        c.rect(x0, 0, x1, s, (105, 105, 110))
        c.rect(0, y0, s, y1, (105, 105, 110))
        # dashed centre lines outside the junction
        e = self.view.x_max
        dash = np.arange(-e, e, 0.5)
        for a in dash[::2]:
            if abs(a) < w and abs(a + 0.25) < w:
                continue
            for p, q in ((v(a, 0.0), v(a + 0.25, 0.0)), (v(0.0, a), v(0.0, a + 0.25))):
                c.line(p[0], p[1], q[0], q[1], (235, 235, 235), max(1, int(0.05 * ppm)))
        # the wall box of the cost
        h = self.scenario.config.wall_half_size
        bx, by = v([-h, h, h, -h, -h], [-h, -h, h, h, -h])
        c.polyline(bx, by, (150, 60, 60), 1)
        self._draw_paths_and_goals(c, v, ppm, self.scenario.linearisation_car_states)
        return c.image

    def _draw_paths_and_goals(self, c: Canvas, v, ppm: float, ref: np.ndarray) -> None:
        """Each car's reference path ``ref`` (T+1, N, 4) in a light colour and its goal as a cross."""
        for i in range(self.scenario.n_cars):
            px, py = v(ref[:, i, 0], ref[:, i, 1])
            c.polyline(px, py, lighten(color(i), 0.65), 1)
            gx, gy = v(*np.asarray(self.scenario.config.goals[i][:2]))
            c.cross(float(gx), float(gy), 0.15 * ppm, color(i), 2)

    def _car(self, c: Canvas, s: np.ndarray, rgb) -> None:
        """A filled rotated rectangle (CAR_LENGTH x CAR_WIDTH) at s = (p_x, p_y, theta, v), nose darker."""
        px, py, th = float(s[0]), float(s[1]), float(s[2])
        if not (np.isfinite(px) and np.isfinite(py) and np.isfinite(th)):
            return
        ct, st = np.cos(th), np.sin(th)
        hl, hw = 0.5 * self.CAR_LENGTH, 0.5 * self.CAR_WIDTH
        loc = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        wx = px + loc[:, 0] * ct - loc[:, 1] * st
        wy = py + loc[:, 0] * st + loc[:, 1] * ct
        X, Y = self.view(wx, wy)
        _fill_convex(c, X, Y, rgb)
        nx, ny = self.view(px + 0.7 * hl * ct, py + 0.7 * hl * st)
        c.disc(float(nx), float(ny), max(1.5, 0.08 * self._px_per_m), (30, 30, 30))

    def draw(self, states: np.ndarray) -> np.ndarray:
        """Frame for absolute car states (k+1, N, 4) of the episode so far (last row = now)."""
        c = Canvas(self.size, self.size)
        c.image[:] = self._background
        v = self.view
        for i in range(states.shape[1]):
            px, py = v(states[:, i, 0], states[:, i, 1])
            c.polyline(px, py, color(i), 2)
        now = states[-1]
        d = pair_distances(now)
        crashed = set()
        for (i, j), dist in zip(zip(*np.triu_indices(states.shape[1], 1)), d):
            if dist < self.scenario.config.collision_distance:
                crashed |= {int(i), int(j)}
        for i in range(states.shape[1]):
            if i in crashed:
                cx, cy = v(now[i, 0], now[i, 1])
                c.disc(float(cx), float(cy), 0.55 * self.CAR_LENGTH * self._px_per_m, (230, 30, 30))
            self._car(c, now[i], color(i))
        # progress bar: elapsed fraction of the horizon
        frac = (states.shape[0] - 1) / max(self.scenario.T, 1)
        c.rect(0, self.size - 4, frac * self.size, self.size, (40, 40, 40))
        return c.image

    def __call__(self, env) -> np.ndarray:
        states, _ = env.trajectory()
        N = self.scenario.n_cars
        states = states.reshape(states.shape[0], N, 4)
        if self.coordinates == "deviation":
            states = states + self.scenario.reference_car_states[: states.shape[0]]
        return self.draw(states)


def _fill_convex(c: Canvas, xs: np.ndarray, ys: np.ndarray, rgb) -> None:
    """Fill the convex polygon with pixel vertices (xs, ys) (either orientation)."""
    x_lo, x_hi = max(int(np.floor(xs.min())), 0), min(int(np.ceil(xs.max())) + 1, c.width)
    y_lo, y_hi = max(int(np.floor(ys.min())), 0), min(int(np.ceil(ys.max())) + 1, c.height)
    if x_lo >= x_hi or y_lo >= y_hi:
        return
    yy, xx = np.mgrid[y_lo:y_hi, x_lo:x_hi]
    x0, y0 = xs, ys
    x1, y1 = np.roll(xs, -1), np.roll(ys, -1)
    cross = (x1 - x0)[:, None, None] * (yy - y0[:, None, None]) - (y1 - y0)[:, None, None] * (
        xx - x0[:, None, None]
    )
    inside = np.all(cross >= 0, axis=0) | np.all(cross <= 0, axis=0)
    c.image[y_lo:y_hi, x_lo:x_hi][inside] = rgb


# ----------------------------------------------------------------------------------------------
# the linear env


def make_intersection_linear_env(
    scenario: IntersectionScenario | None = None, render_size: int = 400, **kwargs
) -> LQGameParallelEnv:
    """``ilqg/IntersectionLinear-v0``: the intersection LQ game as a :class:`LQGameParallelEnv`.

    The env steps the game's coordinates (re-centred, see :mod:`ilqg_envs.scenarios.intersection`):
    observations are [z_t, t] with z_t = x_t - (x_bar_t + s_t) (n = 12, car-major
    (p_x, p_y, theta, v)), actions are the cars' *absolute* inputs (theta_dot, v_dot) (the game's
    inputs), and rewards are minus the game's stage costs, i.e. minus the quadratic model of the
    true stage cost plus the constant ``scenario.stage_cost_offsets[t, i]``.  ``env.scenario``
    holds the reference; its ``to_absolute(t, z)`` maps a state back to the road.  Rendering draws
    the cars on the road.

    Args:
        scenario: a prebuilt :class:`~ilqg_envs.scenarios.intersection.IntersectionScenario`;
            otherwise scenario options (``IntersectionConfig`` fields, e.g. ``proximity_weight=``)
            are taken from ``kwargs``.
        render_size: frame side in pixels.
        **kwargs: :class:`LQGameParallelEnv` options (``seed``, ``render_mode``, ``observation``,
            ``action_low``, ``action_high``, ``clip_actions``, ``max_cycles``, ``dtype``) and
            scenario options.  Default bounds: the deviations that keep the absolute inputs within
            the cars' limits (:func:`car_input_bounds`, ``"deviation"``); ``None, None``: unbounded.
    """
    env_kw, scen_kw = _split_kwargs(kwargs)
    sc = _scenario(scenario, scen_kw)
    if (
        env_kw.get("action_low", "default") == "default"
        or env_kw.get("action_high", "default") == "default"
    ):
        low, high = car_input_bounds(sc, "deviation")
        if isinstance(env_kw.get("action_low", "default"), str):
            env_kw["action_low"] = low
        if isinstance(env_kw.get("action_high", "default"), str):
            env_kw["action_high"] = high
    env = LQGameParallelEnv(
        sc.game,
        renderer=IntersectionRenderer(sc, "deviation", render_size),
        name=metadata_name(
            "ilqg/IntersectionConstrained-v0"
            if sc.game.is_constrained
            else "ilqg/IntersectionLinear-v0"
        ),
        **env_kw,
    )
    env.scenario = sc
    return env


# ----------------------------------------------------------------------------------------------
# the nonlinear env


class IntersectionWorldEnv(LQGameParallelEnv):
    """Common part of the envs that step the intersection's cars in absolute coordinates.

    Subclasses implement ``_transition(t, x, u, w)`` (absolute joint state (n,), absolute inputs
    (2N,), the episode's noise draw) and may override ``_initial_state``.  This class holds the
    scenario, the reward choice (``"lq"``: minus the game's stage cost on the deviations from the
    reference; ``"true"``: minus the nonlinear stage cost) and adds the true cost terms, distances
    and collisions to ``info``.
    """

    REWARDS = ("lq", "true")
    is_linear_game = False  # absolute coordinates of the cars; ``scenario`` maps to the game's

    def __init__(
        self,
        scenario: IntersectionScenario | None = None,
        reward: str = "lq",
        render_size: int = 400,
        name: str = "intersection_world_v0",
        renderer: Callable | None = None,
        **kwargs,
    ):
        env_kw, scen_kw = _split_kwargs(kwargs)
        sc = _scenario(scenario, scen_kw)
        if reward not in self.REWARDS:
            raise ConfigError(f"reward: expected one of {list(self.REWARDS)}, found {reward!r}")
        self.scenario = sc
        self.reward_type = reward
        cfg = sc.config
        self._cfg = cfg
        self._N_cars = cfg.n_cars
        self._ref_x = np.ascontiguousarray(sc.reference_states)
        self._ref_u = np.ascontiguousarray(sc.reference_inputs)
        self._zeros = np.zeros(cfg.n_cars)
        self._last_terms = None
        if renderer is None:
            renderer = IntersectionRenderer(sc, "absolute", render_size)
        super().__init__(sc.game, renderer=renderer, name=name, **env_kw)

    def _linear_coords(self, t: int, x: np.ndarray, u: np.ndarray):
        return x - self._ref_x[t], u - self._ref_u[t]

    def _precompute(self) -> None:
        super()._precompute()
        if self._constrained:
            # the shared constraints are on the game's state z = x - reference_states; this env steps
            # absolute states x, so sum_k C[o, k] z_{k+1} + d[o] = sum_k C[o, k] x_{k+1} + d'[o] with
            # d' = d - sum_k C[o, k] reference_states[k+1]: the reported values are the game's
            ref = self.scenario.reference_states[1:]
            self._c_d = np.asarray(self.game.constraints.d) - np.einsum(
                "okn,kn->o", self.game.constraints.C, ref
            )

    def default_action_bounds(self):
        """The cars' actuator limits (:func:`car_input_bounds`, absolute inputs)."""
        return car_input_bounds(self.scenario, "absolute")

    def _reset_info_extras(self) -> list[dict]:
        """The keys :meth:`step` adds, at reset: costs 0.0 (none paid yet), distances of x_0."""
        dmin = stage_costs(
            self._cfg, 0, self._x.reshape(self._N_cars, 4), np.zeros((self._N_cars, 2))
        )["min_distance"]
        cd = self._cfg.collision_distance
        return [
            dict(
                goal_cost=0.0,
                speed_cost=0.0,
                wall_cost=0.0,
                proximity_cost=0.0,
                true_input_cost=0.0,
                true_cost=0.0,
                min_distance=float(d),
                collision=bool(d < cd),
            )
            for d in dmin
        ]

    def _initial_state(self, z0: np.ndarray) -> np.ndarray:
        # the game's mu0 and Sigma0 are those of z_0 = x_0 - reference_states[0]
        return self._ref_x[0] + self._mu0 + self._L0 @ z0

    def _cost_terms(self, t: int, x1: np.ndarray, u: np.ndarray):
        c = stage_costs(self._cfg, t + 1, x1.reshape(self._N_cars, 4), u.reshape(self._N_cars, 2))
        self._last_terms = c
        if self.reward_type == "lq":
            return self._lq_cost_terms(t, x1 - self._ref_x[t + 1], u - self._ref_u[t])
        return c["total"] - c["input"], self._zeros, c["input"]

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = super().step(actions)
        c = self._last_terms
        goal, inp, speed, wall, prox, dmin = (
            c[k].tolist() for k in ("goal", "input", "speed", "wall", "proximity", "min_distance")
        )
        cd = self._cfg.collision_distance
        for i, a in enumerate(self.possible_agents):
            infos[a].update(
                goal_cost=goal[i],
                speed_cost=speed[i],
                wall_cost=wall[i],
                proximity_cost=prox[i],
                true_input_cost=inp[i],
                true_cost=goal[i] + inp[i] + speed[i] + wall[i] + prox[i],
                min_distance=dmin[i],
                collision=dmin[i] < cd,
            )
        return observations, rewards, terminations, truncations, infos

    def deviation(self) -> np.ndarray:
        """The current state in the game's coordinates, x_t - reference_states[t] (re-centred), float64 (n,)."""
        return self._x - self._ref_x[self._t]


class IntersectionNonlinearEnv(IntersectionWorldEnv):
    """Three cars crossing an unsignalised intersection, nonlinear unicycle model stepped with RK4.

    ## Description

    Car i has state (p_x, p_y, theta, v) and input (theta_dot, v_dot); each step holds the inputs
    for dt = 0.2 s and takes one classical RK4 step of p_x' = v cos theta, p_y' = v sin theta,
    theta' = theta_dot, v' = v_dot (vectorised over the cars), then adds process noise
    w_t ~ N(0, noise_std^2 I).  x_0 ~ N(starts, initial_std^2 I).  Starts, goals, weights: see
    :mod:`ilqg_envs.scenarios.intersection` (the authors' numbers; T = 50).  All randomness comes
    from ``self.np_random`` seeded by ``reset(seed=...)``, with the same draws as the linear env
    (``ilqg/IntersectionLinear-v0``) for the same seed: one (T+1, 12) standard normal array per
    episode, so the two envs see common random numbers.

    ## Agents

    ``agent_0 .. agent_2``: agent i drives car i (player i of the game).

    ## Action space

    ``Box(low, high, (2,), float32)``: the *absolute* inputs (theta_dot [rad/s], v_dot [m/s^2]),
    by default within the cars' limits |theta_dot| <= ``HEADING_RATE_LIMIT`` = 2.5 rad/s,
    |v_dot| <= ``ACCELERATION_LIMIT`` = 2.5 m/s^2; ``action_low``/``action_high`` as in
    :class:`LQGameParallelEnv` (``None, None``: unbounded; clipping reported in
    ``info["clipped"]``).  An LQ strategy of the game (deviation coordinates) is applied with
    :func:`lq_action_fn`, which adds the reference inputs.

    ## Observation space

    As :class:`LQGameParallelEnv` on the absolute joint state x_t (12,), car-major
    (p_x, p_y, theta, v): by default ``[x_t, t]`` (13,), float32, the same vector for every agent.
    ``state()`` is x_t; ``deviation()`` is the game's state x_t - reference_states[t] in float64.

    ## Rewards

    ``reward="lq"`` (default, as the suite's other nonlinear envs): minus the game's stage cost
    of eq. (2) at the game's coordinates of the realised step, z_{t+1} = ``scenario.to_deviation``
    (t+1, x_{t+1}) and the absolute inputs u_t, so the return is minus the LQ game's cost of the
    realised (nonlinear) trajectory; adding ``scenario.stage_cost_offsets[t, i]`` to the stage
    cost gives the quadratic model of the true cost (see :mod:`ilqg_envs.scenarios.intersection`).
    ``reward="true"``: minus the nonlinear stage cost
    (:func:`~ilqg_envs.scenarios.intersection.stage_costs`: goal tracking for t+1 > 20, speed,
    wall, proximity and input terms).

    ## Episode end

    Termination of every agent after T = 50 steps, the game's horizon (``agents`` emptied;
    truncation only for ``max_cycles`` < T); collisions do not end the episode (they are
    reported in ``info``).

    ## Info

    As :class:`LQGameParallelEnv` (``t``, ``cost`` = -reward, ``state_cost``, ``linear_cost``,
    ``input_cost``, ``clipped``; for ``reward="true"`` ``state_cost`` is the whole state-dependent
    cost and ``linear_cost`` 0), plus the true cost terms ``goal_cost``, ``speed_cost``,
    ``wall_cost``, ``proximity_cost``, ``true_input_cost``, ``true_cost``, ``min_distance`` (car i
    to the nearest other car, m) and ``collision`` (min_distance < collision_distance = 0.8 m).
    With ``constrained=True`` (the chance-constrained game, ``docs/scenarios.md``) also
    ``constraint_rows`` / ``constraint_values`` as in the linear env: the rows completed at this
    step and sum_k C[o, k] z_{k+1} + d[o] on the game's coordinates z of the realised states.
    At reset the cost terms are 0.0 and the distances those of x_0.

    ## Errors

    Bad actions (missing/unknown agent, wrong shape, NaN/inf) raise
    :class:`~ilqg_envs.errors.InvalidActionError` before any state changes.

    ## Rendering

    ``"rgb_array"``: the road, the wall box, reference paths (light), goals (crosses), each car's
    trail and the cars (red disc on a collision); ``"human"``: the same in a matplotlib window.

    ## Arguments

    ``scenario`` (a prebuilt :class:`~ilqg_envs.scenarios.intersection.IntersectionScenario`) or
    scenario options (``IntersectionConfig`` fields such as ``noise_std=0.0``), ``reward``,
    ``render_size``, and the :class:`LQGameParallelEnv` options (``seed``, ``render_mode``,
    ``observation``, bounds, ``clip_actions``, ``max_cycles``, ``dtype``).

    ## Version history

    * v0: initial version.
    """

    def __init__(
        self,
        scenario: IntersectionScenario | None = None,
        reward: str = "lq",
        render_size: int = 400,
        **kwargs,
    ):
        super().__init__(
            scenario,
            reward=reward,
            render_size=render_size,
            name=metadata_name("ilqg/IntersectionNonlinear-v0"),
            **kwargs,
        )
        dt = self._cfg.dt
        self._dt = dt

    def _transition(self, t: int, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        # the same RK4 step as the batched world (one implementation: Simpson's rule, see there)
        return unicycle_rk4_batched(x[None], u[None], self._dt, self._N_cars)[0] + w


# ----------------------------------------------------------------------------------------------


def lq_action_fn(env, strategy: AffineStrategy | None = None) -> Callable[..., dict]:
    """A per-step action function ``act(observations=None) -> {agent: action}`` for a game strategy.

    Works for every intersection env: it reads the env's current time ``env.t`` and state (so it
    does not depend on the observation layout; ``observations`` is accepted and ignored so that it
    drops into the usual ``actions = policy(obs)`` loop).  Actions are float32 arrays.

    * :class:`IntersectionNonlinearEnv` and the highway env (``is_linear_game`` False):
      ``scenario.absolute_inputs(strategy, t, x_t)``.
    * the linear env (:func:`make_intersection_linear_env`): the game's inputs -K_t z_t - alpha_t
      (which are absolute inputs too, the game being re-centred).

    Args:
        env: an env made by :func:`make_intersection_linear_env` or :class:`IntersectionNonlinearEnv`.
        strategy: an :class:`AffineStrategy` of ``env.scenario.game`` (deviation coordinates);
            default its feedback Nash strategy.
    """
    sc = getattr(env, "scenario", None)
    if not isinstance(sc, IntersectionScenario) or not isinstance(env, LQGameParallelEnv):
        raise ConfigError(
            f"env: expected an intersection env (linear or nonlinear), found {type(env).__name__}"
        )
    strategy = sc.nash_strategy() if strategy is None else strategy
    if not isinstance(strategy, AffineStrategy):
        raise GameDimensionError(
            f"strategy: expected an AffineStrategy, found {type(strategy).__name__}"
        )
    strategy.check_compatible(sc.game)
    K, alpha = strategy.K_all, strategy.alpha_all
    agents = list(env.possible_agents)
    absolute = not env.is_linear_game
    ref_u = sc.reference_inputs

    def act(observations=None) -> dict:
        t = env.t
        if t >= sc.T:
            raise GameDimensionError(
                f"lq_action_fn: the episode is over (t = {t}); call env.reset()"
            )
        dx = env.deviation() if absolute else env.state().astype(np.float64)
        u = -(K[t] @ dx) - alpha[t]
        if absolute:
            u = u + ref_u[t]
        return {a: u[2 * i : 2 * i + 2].astype(np.float32) for i, a in enumerate(agents)}

    return act
