"""Scenario builders: functions that return an :class:`~ilqg_envs.LQGame` (plus metadata)."""

from .intersection import intersection_game, intersection_scenario
from .linear_gaussian import paper_constraints, paper_linear_game, random_game
from .unicycle import SURFACE_GAINS, SURFACES, unicycle_game, unicycle_scenario
from .authors import AuthorsGame, authors_game  # noqa: E402  (the authors' published games)

__all__ = [
    "paper_linear_game", "paper_constraints", "random_game",
    "intersection_game", "intersection_scenario",
    "unicycle_game", "unicycle_scenario", "SURFACES", "SURFACE_GAINS",
]
__all__ += ["AuthorsGame", "authors_game"]
