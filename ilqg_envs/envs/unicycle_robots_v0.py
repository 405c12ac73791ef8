"""PettingZoo's module layout of ``ilqg/UnicycleRobots-v0``: env, parallel_env, raw_env."""

from .pettingzoo_layout import module_api

env, parallel_env, raw_env = module_api(__name__)
