"""``ilqg/UnicycleRobots-v0``: three nonlinear differential-drive robots on a chosen floor surface."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..scenarios.unicycle import WHEEL_COMMAND_LIMIT, UnicycleScenario, unicycle_scenario
from .lq_env import LQGameParallelEnv
from .registry import metadata_name
from .rendering import Canvas, Viewport, color, lighten

__all__ = ["UnicycleRobotsEnv", "FLOOR_COLORS"]

#: Floor colour of each surface in the rendered frames.
FLOOR_COLORS = {
    "lab_floor": (205, 203, 196),
    "paper": (248, 246, 238),
    "fabric": (128, 146, 178),
    "wet_floor": (172, 204, 228),
    "custom": (215, 215, 215),
}
#: Drawn robot radius and heading-tick length, metres (a JetBot is about 0.1 m wide).
ROBOT_RADIUS = 0.05


class UnicycleRobotsEnv(LQGameParallelEnv):
    """Three JetBots (unicycle model, paper Section IV.C) driving to their own goals on a floor surface.

    ## Description

    The robots of :func:`~ilqg_envs.scenarios.unicycle_scenario` are stepped with the NONLINEAR
    model on the chosen surface's wheel gains (``integrator="euler"``: x + dt f(x, u), the
    model the LQ game linearises; ``"rk4"``: the same ODE integrated accurately), plus process
    noise w_t ~ N(0, W) of the game.  x_0 ~ N(xbar_0, Sigma0).  Only the surface's gains differ
    between surfaces: the nominal, A and the costs are the lab floor's (as in the paper), so a
    policy computed for one surface meets real model mismatch on another.

    ## Agents

    ``agent_0 .. agent_2``: robot i.

    ## Action space

    Robot i's absolute wheel commands (u^l, u^r): ``Box(-1, 1, (2,), float32)`` (normalised motor
    commands, ``WHEEL_COMMAND_LIMIT``); out-of-range commands are clipped and reported in
    ``info["clipped"]`` (or rejected with ``clip_actions=False``).  An LQ strategy of the game
    acts through ``scenario.absolute_inputs(strategy, t, state)`` = ubar_t - K_t dx_t - alpha_t.

    ## Observation space

    As :class:`LQGameParallelEnv` (default ``[x_t, t]``, shape (10,)), on the absolute state
    x = (p_x, p_y, phi) per robot (``coordinates="absolute"``, heading not wrapped) or on the
    deviation from the nominal dx_t = x_t - xbar_t (``coordinates="deviation"``, headings wrapped).
    ``state()`` is always the absolute state.

    ## Rewards

    Minus robot i's LQ stage cost of the game, in deviation coordinates: the cost of
    dx_{t+1} = x_{t+1} - xbar_{t+1} (heading difference wrapped) and du_t = u_t - ubar_t (the
    applied, clipped commands).  This equals minus the absolute cost of the scenario (distance to
    goal, heading, formation, input) up to the constant ``scenario.stage_cost_offsets[t, i]`` the
    deviation form drops, so rewards can be positive.  Returns are therefore minus the realised
    cost of eq. (2) of the LQ game, and their mean is comparable with ``expected_costs``.

    ## Episode end

    After T = 25 steps (5 s) by default, the game's horizon: all agents terminated, ``agents``
    emptied (truncated only for ``max_cycles`` < T).

    ## Info

    As :class:`LQGameParallelEnv`, plus ``distance_to_goal`` (m) per robot (at reset: of x_0).

    ## Rendering

    ``rgb_array``: a top-down (H, W, 3) uint8 view of the floor (coloured by surface), goals
    (crosses), nominal paths (light), the paths driven so far and the robots with heading ticks.

    ## Version history

    * v0: initial version.
    """

    metadata = dict(LQGameParallelEnv.metadata, name=metadata_name("ilqg/UnicycleRobots-v0"))
    is_linear_game = False  # the nonlinear robots; ``scenario`` maps to the game's coordinates

    def __init__(
        self,
        surface="lab_floor",
        *,
        scenario: UnicycleScenario | None = None,
        integrator: str = "euler",
        coordinates: str = "absolute",
        observation: str = "full_state_time",
        clip_actions: bool = True,
        render_mode: str | None = None,
        seed: int | None = None,
        max_cycles: int | None = None,
        dtype=np.float32,
        reward_scale: float = 1.0,
        frame_size: tuple[int, int] = (320, 320),
        **scenario_kwargs,
    ):
        if integrator not in ("euler", "rk4"):
            raise ConfigError(f"integrator: expected 'euler' or 'rk4', found {integrator!r}")
        if coordinates not in ("absolute", "deviation"):
            raise ConfigError(
                f"coordinates: expected 'absolute' or 'deviation', found {coordinates!r}"
            )
        if scenario is not None and not isinstance(scenario, UnicycleScenario):
            raise ConfigError(
                f"scenario: expected a UnicycleScenario or None, found {type(scenario).__name__}"
            )
        if scenario is not None and scenario_kwargs:
            raise ConfigError(
                f"scenario_kwargs: expected none when scenario= is given, found {sorted(scenario_kwargs)}"
            )
        self.scenario = (
            scenario if scenario is not None else unicycle_scenario(surface, **scenario_kwargs)
        )
        self.integrator = integrator
        self.coordinates = coordinates
        self.frame_size = tuple(int(v) for v in frame_size)
        super().__init__(
            self.scenario.game,
            action_low=-WHEEL_COMMAND_LIMIT,
            action_high=WHEEL_COMMAND_LIMIT,
            clip_actions=clip_actions,
            observation=observation,
            render_mode=render_mode,
            renderer=_robots_frame,
            name=metadata_name("ilqg/UnicycleRobots-v0"),
            seed=seed,
            max_cycles=max_cycles,
            dtype=dtype,
            reward_scale=reward_scale,
        )
        sc = self.scenario
        self._xbar = np.ascontiguousarray(sc.reference_states)
        self._ubar = np.ascontiguousarray(sc.reference_inputs)
        self._goals = np.asarray(sc.goals)

    def set_surface(self, surface) -> None:
        """Put the robots on another floor surface: the scenario and game of ``surface`` (only B
        changes; the nominal, A and the costs stay the lab floor's).  The hook
        :class:`~ilqg_envs.wrappers.SurfaceSwitch` calls."""
        sc = self.scenario.on_surface(surface)
        self.set_game(sc.game)
        self.scenario = sc

    # --- hooks of LQGameParallelEnv ------------------------------------------------------------------
    def _initial_state(self, z0):
        return self._xbar[0] + self._mu0 + self._L0 @ z0

    def _transition(self, t, x, u, w):
        return self.scenario.nonlinear_step(t, x, u, integrator=self.integrator) + w

    def _linear_coords(self, t, x, u):
        return self._deviation(t, x), u - self._ubar[t]

    def _deviation(self, t, x):
        return self.scenario.to_deviation(t, x)

    def _cost_terms(self, t, x1, u):
        return self._lq_cost_terms(t, self._deviation(t + 1, x1), u - self._ubar[t])

    def _observe(self, t, x):
        return super()._observe(t, self._deviation(t, x) if self.coordinates == "deviation" else x)

    def _reset_info_extras(self) -> list[dict]:
        dist = np.linalg.norm(self._x.reshape(-1, 3)[:, :2] - self._goals, axis=1)
        return [{"distance_to_goal": float(d)} for d in dist]

    def step(self, actions):
        out = super().step(actions)
        pos = self._x.reshape(-1, 3)[:, :2]
        dist = np.linalg.norm(pos - self._goals, axis=1).tolist()
        for a, dd in zip(self.possible_agents, dist):
            out[4][a]["distance_to_goal"] = dd
        return out


def _robots_frame(env: UnicycleRobotsEnv) -> np.ndarray:
    """Top-down picture of the floor, goals, nominal paths, driven paths and robots."""
    sc = env.scenario
    H, W = env.frame_size
    states, _ = env.trajectory()
    N = sc.n_robots
    pts = np.concatenate([sc.reference_states.reshape(-1, N, 3)[..., :2].reshape(-1, 2), sc.goals])
    lo, hi = pts.min(axis=0) - 0.35, pts.max(axis=0) + 0.35
    span = max(hi[0] - lo[0], hi[1] - lo[1])
    mid = 0.5 * (lo + hi)
    bounds = (mid[0] - span / 2, mid[0] + span / 2, mid[1] - span / 2, mid[1] + span / 2)
    side = min(H, W)
    ox, oy = (W - side) / 2, (H - side) / 2
    view = Viewport(bounds, (ox, oy, ox + side, oy + side))
    canvas = Canvas(H, W, FLOOR_COLORS.get(sc.surface, FLOOR_COLORS["custom"]))
    grid = lighten(FLOOR_COLORS.get(sc.surface, FLOOR_COLORS["custom"]), 0.35)
    for g in np.arange(np.ceil(bounds[0] / 0.25) * 0.25, bounds[1], 0.25):
        px, _ = view([g], [0.0])
        canvas.line(px[0], 0, px[0], H - 1, grid, 1)
    for g in np.arange(np.ceil(bounds[2] / 0.25) * 0.25, bounds[3], 0.25):
        _, py = view([0.0], [g])
        canvas.line(0, py[0], W - 1, py[0], grid, 1)
    r_px = ROBOT_RADIUS * view.scale_x
    traj = states.reshape(states.shape[0], N, 3)
    for i in range(N):
        c = color(i)
        nx, ny = view(sc.reference_states[:, 3 * i], sc.reference_states[:, 3 * i + 1])
        canvas.polyline(nx, ny, lighten(c, 0.55), 1)
        gx, gy = view([sc.goals[i, 0]], [sc.goals[i, 1]])
        canvas.cross(gx[0], gy[0], 0.6 * r_px, c, 2)
        px, py = view(traj[:, i, 0], traj[:, i, 1])
        canvas.polyline(px, py, c, 2)
        x, y, phi = traj[-1, i]
        cx, cy = view([x], [y])
        canvas.disc(cx[0], cy[0], r_px, c)
        hx, hy = view(
            [x + 1.6 * ROBOT_RADIUS * np.cos(phi)], [y + 1.6 * ROBOT_RADIUS * np.sin(phi)]
        )
        canvas.line(cx[0], cy[0], hx[0], hy[0], (30, 30, 30), 2)
    return canvas.image
