"""PettingZoo environments of the suite (registered on ``import ilqg_envs``)."""

from .batched import BatchedLQGameEnv
from .lq_env import (
    OBSERVATION_LAYOUTS,
    LQGameParallelEnv,
    make_paper_linear_env,
    make_random_game_env,
)
from .registry import ENV_SPECS, EnvSpec, env_spec, list_envs, make, metadata_name, register_all
from .unicycle_env import UnicycleRobotsEnv

register_all()

__all__ = [
    "ENV_SPECS",
    "EnvSpec",
    "env_spec",
    "metadata_name",
    "list_envs",
    "make",
    "register_all",
    "LQGameParallelEnv",
    "OBSERVATION_LAYOUTS",
    "make_paper_linear_env",
    "make_random_game_env",
    "BatchedLQGameEnv",
    "UnicycleRobotsEnv",
]
