"""The built-in scenarios by name: a new scenario is one module plus one line here.

``SCENARIOS[name]`` is a builder ``(**kwargs) -> Scenario`` (:class:`~ilqg_envs.scenarios.base.Scenario`);
:func:`make_scenario` validates the name.  Tests run every entry through the protocol and
:func:`~ilqg_envs.scenarios.checks.check_bounded_below`.
"""

from __future__ import annotations

from collections.abc import Callable

from ..errors import ConfigError
from .base import LinearScenario, Scenario
from .intersection import intersection_scenario
from .lane_change import lane_change_scenario
from .linear_gaussian import paper_linear_game, random_game
from .unicycle import unicycle_scenario

__all__ = ["SCENARIOS", "make_scenario"]


def _paper_linear(**kwargs) -> LinearScenario:
    return LinearScenario(paper_linear_game(**kwargs))


def _random(
    n_players: int = 3, n_states: int = 4, n_inputs=2, horizon: int = 20, **kwargs
) -> LinearScenario:
    return LinearScenario(random_game(n_players, n_states, n_inputs, horizon, **kwargs))


#: name -> builder(**kwargs) -> Scenario
SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "paper_linear": _paper_linear,
    "random": _random,
    "intersection": intersection_scenario,
    "intersection_constrained": lambda **kw: intersection_scenario(constrained=True, **kw),
    "robots": unicycle_scenario,
    "lane_change": lane_change_scenario,
}


def make_scenario(name: str, **kwargs) -> Scenario:
    """The built-in scenario ``name`` (a key of :data:`SCENARIOS`) built with ``kwargs``."""
    if name not in SCENARIOS:
        raise ConfigError(f"name: expected one of {sorted(SCENARIOS)}, found {name!r}")
    return SCENARIOS[name](**kwargs)
