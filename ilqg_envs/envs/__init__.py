"""PettingZoo environments of the suite (registered on ``import ilqg_envs``)."""

from .registry import ENV_SPECS, list_envs, make, register_all

__all__ = ["ENV_SPECS", "list_envs", "make", "register_all"]
