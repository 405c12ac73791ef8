"""``ilqg/LaneChange-v0``: three cars changing lanes, nonlinear unicycles (RK4) along the authors' reference.

The scenario is :func:`~ilqg_envs.scenarios.lane_change.lane_change_scenario`; its picture is
:class:`LaneChangeRenderer` (the intersection's car drawing on a straight three-lane road).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..extras import require
from ..scenarios.intersection import pair_distances
from ..scenarios.lane_change import (
    LANE_CENTRES,
    LANE_WIDTH,
    LaneChangeScenario,
    lane_change_scenario,
)
from .intersection_env import ACCELERATION_LIMIT, HEADING_RATE_LIMIT, IntersectionRenderer
from .lq_env import LQGameParallelEnv
from .registry import metadata_name
from .rendering import Canvas

__all__ = ["LaneChangeEnv", "LaneChangeRenderer", "nash_episode_frames", "save_picture"]

_SCENARIO_KEYS = ("noise_std", "initial_std", "linearisation")


class LaneChangeRenderer(IntersectionRenderer):
    """Road (three 2 m lanes centred at y = -2, 0, 2), reference paths, goals, trails and cars.

    Args as :class:`~ilqg_envs.envs.intersection_env.IntersectionRenderer` (``extent`` 4.5 m).
    """

    def __init__(
        self,
        scenario: LaneChangeScenario,
        coordinates: str = "absolute",
        size: int = 400,
        extent: float = 4.5,
    ):
        super().__init__(scenario, coordinates, size, extent)

    def _draw_background(self) -> np.ndarray:
        s, v, ppm = self.size, self.view, self._px_per_m
        c = Canvas(s, s, (196, 220, 180))
        half = 0.5 * LANE_WIDTH * len(LANE_CENTRES)
        _, y_top = v(0.0, half)
        _, y_bot = v(0.0, -half)
        c.rect(0, y_top, s, y_bot, (105, 105, 110))
        e = self.view.x_max
        lw = max(1, int(0.05 * ppm))
        for yb in (-half, half):  # solid road edges
            p, q = v(-e, yb), v(e, yb)
            c.line(p[0], p[1], q[0], q[1], (235, 235, 235), lw)
        for k in range(1, len(LANE_CENTRES)):  # dashed lane lines
            yl = -half + k * LANE_WIDTH
            for a in np.arange(-e, e, 0.5)[::2]:
                p, q = v(a, yl), v(a + 0.25, yl)
                c.line(p[0], p[1], q[0], q[1], (235, 235, 235), lw)
        self._draw_paths_and_goals(c, v, ppm, self.scenario.reference_car_states)
        return c.image


class LaneChangeEnv(LQGameParallelEnv):
    """Three cars on a straight road: the outer two swap lanes, the middle one drives on.

    ## Description

    The authors' lane-change configuration (:mod:`ilqg_envs.scenarios.lane_change`): car 0 from
    (-3, -2) to (2, 2), car 1 from (-3.1, 2) to (2, -2), car 2 from (-3, 0) to (3, 0).  Car i has
    state (p_x, p_y, theta, v) and input (theta_dot, v_dot); each step holds the inputs for
    dt = 0.2 s and takes one classical RK4 step of the unicycle, then adds process noise
    w_t ~ N(0, W_t) of the scenario's game (noise_std^2 I, 0.01 by default).  x_0 = x_bar_0 + dx_0
    with dx_0 ~ N(0, Sigma0) (the authors' 0.1 I by default).  T = 49 steps.  All randomness comes
    from ``self.np_random`` seeded by ``reset(seed=...)``: one (T+1, 12) standard normal array per
    episode, drawn as :class:`LQGameParallelEnv` does (common random numbers across policies).

    ## Agents

    ``agent_0 .. agent_2``: agent i drives car i (player i of the game).

    ## Action space

    ``Box(low, high, (2,), float32)``: the *absolute* inputs (theta_dot [rad/s], v_dot [m/s^2]);
    unbounded by default (``action_low``/``action_high`` as in :class:`LQGameParallelEnv`).  A
    strategy of the game (deviation coordinates) is applied with
    ``env.scenario.absolute_inputs(strategy, env.t, env.deviation() + x_bar_t)``, i.e.
    u_t = u_bar_t - K_t (x_t - x_bar_t) - alpha_t.

    ## Observation space

    ``[x_t, t]`` (13,) float32 by default, x_t the absolute joint state (other layouts as
    :class:`LQGameParallelEnv`); ``state()`` is x_t, ``deviation()`` is x_t - x_bar_t (float64).

    ## Rewards

    Minus the game's stage cost of eq. (2) at the realised deviations dx_{t+1} = x_{t+1} - x_bar_{t+1},
    du_t = u_t - u_bar_t: the return is exactly minus the LQ game's cost of the realised nonlinear
    trajectory, so its expectation under the game's Nash strategy is close to minus
    ``expected_costs(game, strategy)`` when the deviations are small.

    ## Episode end

    Truncation of every agent after T = 49 steps; no termination, also not on collisions.

    ## Info

    As :class:`LQGameParallelEnv` (``t``, ``cost``, ``state_cost``, ``linear_cost``, ``input_cost``,
    ``clipped``) plus ``min_distance`` (car i to the nearest other car, m) and ``collision``
    (min_distance < 0.8 m, the authors' collision distance).

    ## Rendering

    ``"rgb_array"``: the road, reference paths, goals, trails and cars (red disc on a collision).

    ## Arguments

    ``scenario`` (a prebuilt :class:`~ilqg_envs.scenarios.lane_change.LaneChangeScenario`) or
    its options ``noise_std``, ``initial_std``, ``linearisation``; ``render_size``; and the
    :class:`LQGameParallelEnv` options.

    ## Version history

    * v0: initial version.
    """

    is_linear_game = False

    def __init__(
        self, scenario: LaneChangeScenario | None = None, render_size: int = 400, **kwargs
    ):
        scen_kw = {k: kwargs.pop(k) for k in _SCENARIO_KEYS if k in kwargs}
        if scenario is None:
            scenario = lane_change_scenario(**scen_kw)
        elif not isinstance(scenario, LaneChangeScenario):
            raise ConfigError(
                f"scenario: expected a LaneChangeScenario, found {type(scenario).__name__}"
            )
        elif scen_kw:
            raise ConfigError(
                f"scenario: given together with scenario options {sorted(scen_kw)}; pass one or the other"
            )
        self.scenario = scenario
        self._ref_x = np.ascontiguousarray(scenario.reference_states)
        self._ref_u = np.ascontiguousarray(scenario.reference_inputs)
        self._collision = scenario.config.collision_distance
        super().__init__(
            scenario.game,
            renderer=LaneChangeRenderer(scenario, "absolute", render_size),
            name=metadata_name("ilqg/LaneChange-v0"),
            **kwargs,
        )

    def _linear_coords(self, t: int, x: np.ndarray, u: np.ndarray):
        return x - self._ref_x[t], u - self._ref_u[t]

    def _initial_state(self, z0: np.ndarray) -> np.ndarray:
        return self._ref_x[0] + self._mu0 + self._L0 @ z0

    def _transition(self, t: int, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        return self.scenario.nonlinear_step(t, x, u) + w

    def _cost_terms(self, t: int, x1: np.ndarray, u: np.ndarray):
        return self._lq_cost_terms(t, x1 - self._ref_x[t + 1], u - self._ref_u[t])

    def default_action_bounds(self):
        """The cars' actuator limits on the absolute inputs: |theta_dot| <= HEADING_RATE_LIMIT [rad/s],
        |v_dot| <= ACCELERATION_LIMIT [m/s^2] (as the intersection's cars)."""
        lim = np.array([HEADING_RATE_LIMIT, ACCELERATION_LIMIT])
        return [-lim.copy() for _ in self.possible_agents], [
            lim.copy() for _ in self.possible_agents
        ]

    def _distance_infos(self) -> list[dict]:
        d = pair_distances(self._x.reshape(3, 4))  # pairs (0,1), (0,2), (1,2)
        dmin = [min(d[0], d[1]), min(d[0], d[2]), min(d[1], d[2])]
        return [dict(min_distance=float(m), collision=bool(m < self._collision)) for m in dmin]

    def _reset_info_extras(self) -> list[dict]:
        """The keys :meth:`step` adds, at reset: the distances of x_0."""
        return self._distance_infos()

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = super().step(actions)
        for a, extra in zip(self.possible_agents, self._distance_infos()):
            infos[a].update(extra)
        return observations, rewards, terminations, truncations, infos

    def deviation(self) -> np.ndarray:
        """The current state as the game's deviation from the reference, float64 (12,)."""
        return self._x - self._ref_x[self._t]


def nash_episode_frames(env: LaneChangeEnv, seed: int = 0, at=(16, 31, 49)) -> list[np.ndarray]:
    """Drive ``env`` (``render_mode="rgb_array"``) with its game's Nash strategy; frames at times ``at``."""
    sc = env.scenario
    st = sc.nash_strategy()
    env.reset(seed=seed)
    frames = []
    while env.agents:
        t = env.t
        u = sc.absolute_inputs(st, t, env.deviation() + sc.reference_states[t])
        env.step(
            {a: u[2 * i : 2 * i + 2].astype(np.float32) for i, a in enumerate(env.possible_agents)}
        )
        if env.t in at:
            frames.append(env.render())
    return frames


def save_picture(path="docs/images/lanechange_v0.png", seed: int = 0) -> str:
    """The README picture: three frames of a Nash episode (headless, matplotlib's Agg backend)."""
    matplotlib = require("matplotlib", feature="save_picture")
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    at = (16, 31, 49)
    env = LaneChangeEnv(render_mode="rgb_array")
    frames = nash_episode_frames(env, seed, at)
    fig, axs = plt.subplots(1, len(at), figsize=(12, 4.2))
    for ax, f, t in zip(axs, frames, at):
        ax.imshow(f)
        ax.set_axis_off()
        ax.set_title(f"t = {t} ({t * env.scenario.dt:.1f} s)")
    fig.suptitle(
        f"ilqg/LaneChange-v0: Nash strategy of the authors' lane-change game on the RK4 world (seed {seed})"
    )
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return str(path)
