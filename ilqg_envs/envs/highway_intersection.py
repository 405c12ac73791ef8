"""The three intersection cars driven in highway-env's intersection (kinematic bicycle), as a PettingZoo env.

``ilqg/IntersectionHighway-v0`` -> :class:`HighwayIntersectionEnv`.  highway-env is imported only
when the env is made.  The simulator is highway-env's own ``IntersectionEnv`` road network with our
three cars as its only vehicles (``_make_vehicles`` is overridden, so no IDM traffic is spawned),
each a ``controlled_vehicles`` entry driven through ``MultiAgentAction`` of ``ContinuousAction``
(normalised actions in [-1, 1] -> acceleration (-5, 5) m/s^2 and steering +-pi/4).
"""

from __future__ import annotations

import numpy as np

from ..core.validation import check_bool
from ..errors import ConfigError
from ..extras import require
from ..scenarios.intersection import IntersectionScenario
from .intersection_env import IntersectionWorldEnv
from .registry import metadata_name

__all__ = ["HighwayIntersectionEnv", "to_highway", "from_highway", "bicycle_steering"]

#: highway-env's ContinuousAction ranges (normalised action +-1 maps to these).
ACCELERATION_RANGE = (-5.0, 5.0)
STEERING_RANGE = (-np.pi / 4, np.pi / 4)


def to_highway(s: np.ndarray, scale: float) -> np.ndarray:
    """Our car states (..., 4) = (p_x, p_y, theta, v) -> highway-env (X, Y, psi, speed).

    highway-env's world has y pointing down the screen, so X = scale p_x, Y = -scale p_y,
    psi = -theta, speed = scale v (time is not scaled; the frame shows our north up).
    """
    s = np.asarray(s, dtype=float)
    return np.stack([scale * s[..., 0], -scale * s[..., 1], -s[..., 2], scale * s[..., 3]], axis=-1)


def from_highway(h: np.ndarray, scale: float) -> np.ndarray:
    """Inverse of :func:`to_highway`: (X, Y, psi, speed) (..., 4) -> (p_x, p_y, theta, v)."""
    h = np.asarray(h, dtype=float)
    return np.stack([h[..., 0] / scale, -h[..., 1] / scale, -h[..., 2], h[..., 3] / scale], axis=-1)


def bicycle_steering(heading_rate, speed, length: float) -> np.ndarray:
    """Front-wheel angle delta giving highway-env's kinematic bicycle the heading rate ``heading_rate``.

    highway-env's ``Vehicle.step``: beta = arctan(tan(delta) / 2), psi' = speed sin(beta) / (length / 2).
    So sin(beta) = psi' length / (2 speed) (clipped to [-1, 1]) and delta = arctan(2 tan(beta)).
    At (near) zero speed no steering turns the car; delta = 0 is returned there.
    """
    rate = np.asarray(heading_rate, dtype=float)
    v = np.asarray(speed, dtype=float)
    moving = np.abs(v) > 1e-6
    sin_beta = np.clip(rate * length / (2.0 * np.where(moving, v, 1.0)), -1.0, 1.0)
    beta = np.arcsin(sin_beta)
    return np.where(moving, np.arctan(2.0 * np.tan(beta)), 0.0)


def _highway_frame(env: HighwayIntersectionEnv) -> np.ndarray:
    return env.core.render()


class HighwayIntersectionEnv(IntersectionWorldEnv):
    """The three intersection cars in highway-env's intersection road network (no other traffic).

    ## Description

    Each step holds the three cars' commands for dt = 0.2 s (highway-env's ``policy_frequency``
    5 Hz) while highway-env integrates its kinematic bicycle (``Vehicle``: explicit Euler at
    ``simulation_frequency`` = 15 Hz, slip angle beta = arctan(tan(delta) / 2),
    psi' = speed sin(beta) / (L / 2)) and checks collisions between the cars' rectangles (a
    crashed car brakes to a stop, highway-env's behaviour).  This is the high-fidelity world for
    transfer tests of policies of the intersection game.

    **Coordinate map** (:func:`to_highway`, :func:`from_highway`): highway-env metres = ``scale``
    (2.0) x ours, so our lane centres +-1 m fall on highway-env's lane centres +-2 m (4 m lanes);
    highway-env's y axis points down the screen, so X = 2 p_x, Y = -2 p_y, psi = -theta,
    speed = 2 v; time is not scaled.  The cars are 0.8 x 0.4 of our metres (1.6 m x 0.8 m in
    highway-env), so a highway-env crash means centres about 0.8 of our metres apart, the
    scenario's collision distance.  Cars 1 and 2 of the authors' scenario drive on the left of
    their road, so in highway-env's right-hand network they use the lane of the opposite
    direction; with no other traffic this only affects highway-env's lane bookkeeping.

    **Control map**: agent i's action is its *absolute* (theta_dot, v_dot) in our units, as in
    :class:`~ilqg_envs.envs.intersection_env.IntersectionNonlinearEnv`; it becomes
    acceleration = 2 v_dot and steering delta = :func:`bicycle_steering` (-theta_dot, speed, L)
    at the step's initial speed, i.e. the front-wheel angle whose bicycle heading rate equals the
    commanded one, then highway-env's normalised continuous action
    (acceleration / 5, delta / (pi / 4)), clipped to [-1, 1] by highway-env.  Saturation (speed too
    low for the heading rate, or a command beyond highway-env's ranges) is reported in
    ``info["saturated"]``.  The car's body heading psi is our theta (its velocity points along
    psi + beta: part of the model mismatch).

    x_0 ~ N(starts, initial_std^2 I) is drawn as in the other intersection envs (same seed, same
    draw) and placed in highway-env; with ``process_noise=True`` (default) the scenario's
    N(0, noise_std^2 I) noise is added to each car's state after every step, as in the other
    envs.

    ## Spaces, rewards, episode end, errors

    As :class:`~ilqg_envs.envs.intersection_env.IntersectionNonlinearEnv`: agents ``agent_0..2``;
    actions ``Box((2,), float32)`` of absolute (theta_dot, v_dot), within the cars' limits by
    default (2.5 rad/s, 2.5 m/s^2, i.e. highway-env's +-5 m/s^2 at the default scale); observation ``[x_t, t]`` with
    x_t the highway-env state mapped to our coordinates (12,); ``reward="lq"`` (default): minus
    the intersection game's stage cost at the mapped state's game coordinates (``scenario.to_deviation``)
    (``"true"``: the nonlinear stage cost); termination at T = 50 steps; bad actions raise
    :class:`~ilqg_envs.errors.InvalidActionError` before anything moves.

    ## Info

    As the nonlinear env (cost terms, ``min_distance``, ``collision``) plus highway-env's
    ``crashed`` flag, the applied ``acceleration`` [m/s^2] and ``steering`` [rad] in highway-env
    units, and ``saturated``.

    ## Rendering

    ``render_mode="rgb_array"``: highway-env's own frame (pygame, offscreen; 600 x 600 by default,
    fixed on the junction, +-7.5 of our metres, with the cars' recent trails).  Works headless; do not set
    ``SDL_VIDEODRIVER=dummy``, which makes highway-env draw nothing.  ``"human"``: the same frame
    in a matplotlib window.

    ## Speed

    highway-env steps at a few hundred env-steps/s here (it recomputes every car's closest lane
    at each of its 3 simulation substeps).

    ## Version history

    * v0: initial version.
    """

    def __init__(
        self,
        scenario: IntersectionScenario | None = None,
        reward: str = "lq",
        scale: float = 2.0,
        simulation_frequency: int = 15,
        process_noise: bool = True,
        render_size: int = 600,
        **kwargs,
    ):
        if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
            raise ConfigError(f"scale: expected a finite number > 0, found {scale!r}")
        if not isinstance(render_size, (int, np.integer)) or render_size < 64:
            raise ConfigError(f"render_size: expected an integer >= 64, found {render_size!r}")
        super().__init__(
            scenario,
            reward=reward,
            name=metadata_name("ilqg/IntersectionHighway-v0"),
            renderer=_highway_frame,
            **kwargs,
        )
        dt = self._cfg.dt
        if (
            not isinstance(simulation_frequency, (int, np.integer))
            or simulation_frequency < 1
            or abs(simulation_frequency * dt - round(simulation_frequency * dt)) > 1e-9
        ):
            raise ConfigError(
                f"simulation_frequency: expected an integer multiple of 1/dt = {1 / dt:g} Hz, "
                f"found {simulation_frequency!r}"
            )
        self.scale = float(scale)
        self.process_noise = check_bool(process_noise, "process_noise")
        require("highway_env", feature="ilqg/IntersectionHighway-v0")
        # imports highway-env: only now, when the env is made
        from .highway_core import ScenarioIntersectionEnv
        from .intersection_env import IntersectionRenderer

        length, width = (
            self.scale * IntersectionRenderer.CAR_LENGTH,
            self.scale * IntersectionRenderer.CAR_WIDTH,
        )
        self.car_length = length
        extent = (
            7.5 * self.scale
        )  # the drawn square, +-7.5 of our metres (the junction and its entries)
        config = {
            "controlled_vehicles": self._N_cars,
            "simulation_frequency": int(simulation_frequency),
            "policy_frequency": round(1.0 / dt),
            "duration": self._cfg.horizon * dt,
            "screen_width": int(render_size),
            "screen_height": int(render_size),
            "scaling": render_size / (2.0 * extent),
            "car_states": to_highway(np.asarray(self._cfg.starts), self.scale),
            "car_size": (length, width),
        }
        if abs(round(1.0 / dt) * dt - 1.0) > 1e-9:
            raise ConfigError(
                f"dt: highway-env needs 1/dt to be an integer (policy frequency), found dt = {dt}"
            )
        self.core = ScenarioIntersectionEnv(config=config, render_mode="rgb_array")
        self._applied = None

    # --- the world ------------------------------------------------------------------------------
    def _read_state(self) -> np.ndarray:
        h = np.array(
            [
                [v.position[0], v.position[1], v.heading, v.speed]
                for v in self.core.controlled_vehicles
            ]
        )
        return from_highway(h, self.scale).reshape(-1)

    def _write_state(self, x: np.ndarray) -> None:
        h = to_highway(x.reshape(self._N_cars, 4), self.scale)
        for v, (X, Y, psi, speed) in zip(self.core.controlled_vehicles, h):
            v.position = np.array([X, Y])
            v.heading, v.speed = float(psi), float(speed)
            v.on_state_update()

    def _initial_state(self, z0: np.ndarray) -> np.ndarray:
        x0 = super()._initial_state(z0)
        self.core.config["car_states"] = to_highway(x0.reshape(self._N_cars, 4), self.scale)
        self.core.reset(seed=int(self.np_random.integers(2**31 - 1)))
        return self._read_state()

    def _transition(self, t: int, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        u = u.reshape(self._N_cars, 2)
        speed = np.array([v.speed for v in self.core.controlled_vehicles])
        acc = self.scale * u[:, 1]
        steer = bicycle_steering(-u[:, 0], speed, self.car_length)
        a_norm = acc / ACCELERATION_RANGE[1]
        s_norm = steer / STEERING_RANGE[1]
        achieved = np.abs(
            -u[:, 0] * self.car_length / (2.0 * np.where(np.abs(speed) > 1e-6, speed, 1.0))
        )
        saturated = (
            (np.abs(a_norm) > 1.0)
            | (np.abs(s_norm) > 1.0)
            | (achieved > 1.0)
            | ((np.abs(speed) <= 1e-6) & (u[:, 0] != 0.0))
        )
        actions = tuple(np.array([a, s], dtype=np.float32) for a, s in zip(a_norm, s_norm))
        self.core.step(actions)
        self._applied = (
            np.clip(a_norm, -1, 1) * ACCELERATION_RANGE[1],
            np.clip(s_norm, -1, 1) * STEERING_RANGE[1],
            saturated,
        )
        x1 = self._read_state()
        if self.process_noise:
            x1 = x1 + w
            self._write_state(x1)
        return x1

    def _perturb_transition(self, t, x, u, x1):
        x1 = super()._perturb_transition(t, x, u, x1)
        self._write_state(x1)  # the simulator carries on from the perturbed state
        return x1

    def _reset_info_extras(self) -> list[dict]:
        out = super()._reset_info_extras()
        for d, v in zip(out, self.core.controlled_vehicles):
            d.update(crashed=bool(v.crashed), acceleration=0.0, steering=0.0, saturated=False)
        return out

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = super().step(actions)
        acc, steer, sat = self._applied
        for i, (a, v) in enumerate(zip(self.possible_agents, self.core.controlled_vehicles)):
            infos[a].update(
                crashed=bool(v.crashed),
                acceleration=float(acc[i]),
                steering=float(steer[i]),
                saturated=bool(sat[i]),
            )
        return observations, rewards, terminations, truncations, infos

    def close(self):
        super().close()
        self.core.close()
