"""highway-env's intersection holding only the suite's cars: the simulator inside
``ilqg/IntersectionHighway-v0`` (:class:`~ilqg_envs.envs.highway_intersection.HighwayIntersectionEnv`).

This module imports highway-env; the env imports it only when it is made.  Its classes are
defined at module level (not built at run time), so pickle finds them and the env pickles.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.action import action_factory
from highway_env.envs.common.graphics import EnvViewer
from highway_env.envs.common.observation import ObservationType
from highway_env.envs.intersection_env import IntersectionEnv
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from .highway_intersection import ACCELERATION_RANGE, STEERING_RANGE
from .rendering import color

__all__ = ["ScenarioIntersectionEnv", "NoObservation"]


class NoObservation(ObservationType):
    """We read the vehicles' states ourselves: skip highway-env's (pandas-based) observations."""

    def space(self):
        return spaces.Box(0.0, 0.0, (0,), np.float32)

    def observe(self):
        return np.zeros(0, dtype=np.float32)


def _fixed_window_position() -> np.ndarray:
    return np.zeros(2)


class ScenarioIntersectionEnv(IntersectionEnv):
    """highway-env's intersection with exactly the given cars as controlled vehicles and no traffic.

    Config keys of our own: ``car_states`` (N, 4) highway-env (X, Y, psi, speed) of the cars at
    the next reset, ``car_size`` (length, width) in highway-env metres.
    """

    @classmethod
    def default_config(cls) -> dict:
        cfg = super().default_config()
        cfg.update(
            {
                "action": {
                    "type": "MultiAgentAction",
                    "action_config": {
                        "type": "ContinuousAction",
                        "longitudinal": True,
                        "lateral": True,
                        "acceleration_range": ACCELERATION_RANGE,
                        "steering_range": STEERING_RANGE,
                        "dynamical": False,
                        "clip": True,
                    },
                },
                "observation": {"type": "none"},
                "controlled_vehicles": 3,
                "initial_vehicle_count": 0,
                "spawn_probability": 0.0,
                "simulation_frequency": 15,
                "policy_frequency": 5,
                "duration": 10.0,
                "screen_width": 600,
                "screen_height": 600,
                "centering_position": [0.5, 0.5],
                "scaling": 30.0,
                "show_trajectories": True,
                "offroad_terminal": False,
                "car_states": np.zeros((0, 4)),
                "car_size": (Vehicle.LENGTH, Vehicle.WIDTH),
            }
        )
        return cfg

    def define_spaces(self) -> None:
        self.observation_type = NoObservation(self)
        self.action_type = action_factory(self, self.config["action"])
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    def _make_road(self) -> None:
        super()._make_road()
        # a plain Road: the RegulatedRoad's priority rules only act on IDM-like vehicles and
        # deep-copy every vehicle (with the road) twice a second
        self.road = Road(
            network=self.road.network,
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
        )

    def _make_vehicles(self, n_vehicles: int = 0) -> None:
        self.controlled_vehicles = []
        length, width = self.config["car_size"]
        for k, (X, Y, psi, speed) in enumerate(np.asarray(self.config["car_states"])):
            v = Vehicle(self.road, np.array([X, Y]), heading=float(psi), speed=float(speed))
            # per-vehicle size, as highway-env's parking env sizes its obstacles
            v.LENGTH, v.WIDTH = float(length), float(width)
            v.diagonal = np.sqrt(v.LENGTH**2 + v.WIDTH**2)
            v.color = color(k)  # the suite's colour of car k (highway-env draws all egos yellow)
            self.road.vehicles.append(v)
            self.controlled_vehicles.append(v)

    def step(self, action):
        return AbstractEnv.step(self, action)  # no spawning or clearing of other traffic

    def _reward(self, action) -> float:
        return 0.0

    def _rewards(self, action) -> dict:
        return {}

    def _is_terminated(self) -> bool:
        return False

    def _is_truncated(self) -> bool:
        return False

    def _info(self, obs, action=None) -> dict:
        return {}

    def render(self):
        if self.viewer is None:
            self.viewer = EnvViewer(self)
            self.viewer.window_position = _fixed_window_position  # a fixed view on the junction
        return super().render()

    def __getstate__(self):
        # the pygame viewer is not picklable (highway-env's __deepcopy__ skips it too); a copy
        # opens its own on its first render
        state = self.__dict__.copy()
        state["viewer"] = None
        state["_record_video_wrapper"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
