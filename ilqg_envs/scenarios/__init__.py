"""Scenario builders: functions that return an :class:`~ilqg_envs.LQGame` (plus metadata)."""

from .linear_gaussian import paper_constraints, paper_linear_game, random_game

__all__ = ["paper_linear_game", "paper_constraints", "random_game"]
