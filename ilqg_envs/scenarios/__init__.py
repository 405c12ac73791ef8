"""Scenarios: LQ games with the world they approximate (:class:`Scenario`, ``docs/scenarios.md``)."""

from .authors import AuthorsGame, authors_game  # noqa: E402  (the authors' published games)
from .base import LinearScenario, ReferenceScenario, Scenario, is_scenario
from .checks import BOUNDED_BELOW_TOL, BoundedBelowReport, check_bounded_below
from .intersection import intersection_game, intersection_scenario
from .lane_change import LaneChangeScenario, lane_change_scenario  # noqa: E402
from .linear_gaussian import paper_constraints, paper_linear_game, random_game
from .registry import SCENARIOS, make_scenario
from .unicycle import SURFACE_GAINS, SURFACES, unicycle_game, unicycle_scenario

__all__ = [
    "Scenario",
    "ReferenceScenario",
    "LinearScenario",
    "is_scenario",
    "check_bounded_below",
    "BoundedBelowReport",
    "BOUNDED_BELOW_TOL",
    "SCENARIOS",
    "make_scenario",
    "paper_linear_game",
    "paper_constraints",
    "random_game",
    "intersection_game",
    "intersection_scenario",
    "unicycle_game",
    "unicycle_scenario",
    "SURFACES",
    "SURFACE_GAINS",
]
__all__ += ["AuthorsGame", "authors_game", "LaneChangeScenario", "lane_change_scenario"]
