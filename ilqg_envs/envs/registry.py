"""Env ids of the suite and their registration with PettingZoo's registry.

Entry points are ``module:attr`` strings, so registering imports nothing heavy (highway-env is
imported only when its env is made).  ``ilqg_envs.make(env_id, **kwargs)`` is a thin wrapper
around ``pettingzoo.make("parallel", env_id, **kwargs)`` when the installed PettingZoo has a
registry (``pettingzoo.register``/``parallel_registry``, from 1.27 on); on older versions (the
package supports ``pettingzoo>=1.24``) it loads the entry point itself with the same kwargs, and
:func:`register_all` does nothing.
"""

from __future__ import annotations

import importlib

import pettingzoo

#: True when the installed PettingZoo has a registry (pettingzoo >= 1.27).
HAS_PETTINGZOO_REGISTRY = hasattr(pettingzoo, "parallel_registry") and hasattr(
    pettingzoo, "register"
)

#: id -> (entry point, default kwargs, one-line description)
ENV_SPECS: dict[str, tuple[str, dict, str]] = {
    "ilqg/LinearGaussian-v0": (
        "ilqg_envs.envs.lq_env:make_paper_linear_env",
        {},
        "The paper's 3-player linear-Gaussian game (Section IV.A), shared constraints reported in info",
    ),
    "ilqg/RandomLQGame-v0": (
        "ilqg_envs.envs.lq_env:make_random_game_env",
        {},
        "A random time-varying LQG game (ilqg_envs.scenarios.random_game)",
    ),
    "ilqg/IntersectionLinear-v0": (
        "ilqg_envs.envs.intersection_env:make_intersection_linear_env",
        {},
        "Three cars at an unsignalised intersection, stepping the linearised LQ game",
    ),
    "ilqg/IntersectionConstrained-v0": (
        "ilqg_envs.envs.intersection_env:make_intersection_linear_env",
        {"constrained": True},
        "The paper's Example 1: the linear intersection game with collision chance constraints, values in info",
    ),
    "ilqg/IntersectionNonlinear-v0": (
        "ilqg_envs.envs.intersection_env:IntersectionNonlinearEnv",
        {},
        "Three cars at an unsignalised intersection, nonlinear unicycle model (RK4)",
    ),
    "ilqg/IntersectionHighway-v0": (
        "ilqg_envs.envs.highway_intersection:HighwayIntersectionEnv",
        {},
        "Three cars in highway-env's intersection (kinematic bicycle), headless frames",
    ),
    "ilqg/UnicycleRobots-v0": (
        "ilqg_envs.envs.unicycle_env:UnicycleRobotsEnv",
        {},
        "Three differential-drive robots (JetBots) on a chosen surface, nonlinear model",
    ),
    "ilqg/LaneChange-v0": (
        "ilqg_envs.envs.lane_change_env:LaneChangeEnv",
        {},
        "Three cars changing lanes along the authors' reference, nonlinear unicycles (RK4)",
    ),
}


def register_all() -> None:
    """Register every env of the suite with PettingZoo's registry (idempotent; a no-op without one)."""
    if not HAS_PETTINGZOO_REGISTRY:
        return
    for env_id, (entry, kwargs, _) in ENV_SPECS.items():
        if env_id not in pettingzoo.parallel_registry:
            pettingzoo.register("parallel", env_id, entry_point=entry, kwargs=dict(kwargs))


def list_envs() -> dict[str, str]:
    """{env id: description} of the registered envs."""
    return {k: v[2] for k, v in ENV_SPECS.items()}


def make(env_id: str, **kwargs):
    """Make a registered env: ``ilqg_envs.make("ilqg/LinearGaussian-v0", render_mode="rgb_array")``."""
    from ..errors import ConfigError

    if env_id not in ENV_SPECS:
        raise ConfigError(f"env_id: expected one of {sorted(ENV_SPECS)}, found {env_id!r}")
    if not HAS_PETTINGZOO_REGISTRY:
        return _load_entry_point(ENV_SPECS[env_id][0])(**dict(ENV_SPECS[env_id][1], **kwargs))
    register_all()
    return pettingzoo.make("parallel", env_id, **kwargs)


def _load_entry_point(entry: str):
    module, _, attr = entry.partition(":")
    return getattr(importlib.import_module(module), attr)
