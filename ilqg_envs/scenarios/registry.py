"""The built-in scenarios by name: a new scenario is one module plus one line here.

``SCENARIOS[name]`` is a builder ``(**kwargs) -> Scenario`` (:class:`~ilqg_envs.scenarios.base.Scenario`);
:func:`make_scenario` validates the name.  Tests run every entry through the protocol and
:func:`~ilqg_envs.scenarios.checks.check_bounded_below`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

from ..errors import ConfigError
from .base import LinearScenario, Scenario
from .intersection import intersection_scenario
from .lane_change import lane_change_scenario
from .linear_gaussian import PAPER_NOISE, PAPER_T, paper_linear_game, random_game
from .unicycle import unicycle_scenario

__all__ = ["SCENARIOS", "make_scenario"]


# The builders' signatures and the first lines of their docstrings are what ``ilqg make-game``
# lists, so each builder spells out its options.


def _paper_linear(
    seed: int = 0,
    constrained: bool = True,
    horizon: int = PAPER_T,
    noise: float = PAPER_NOISE,
) -> LinearScenario:
    """The paper's 3-player linear-Gaussian game (Section IV.A), with its ordering constraints."""
    return LinearScenario(paper_linear_game(seed, constrained, horizon, noise))


def _random(
    n_players: int = 3,
    n_states: int = 4,
    n_inputs=2,
    horizon: int = 20,
    seed: int = 0,
    constrained: bool = False,
    n_constraints: int | None = None,
) -> LinearScenario:
    """A random time-varying LQG game (N = 3, n = 4, m_i = 2, T = 20 by default)."""
    return LinearScenario(
        random_game(n_players, n_states, n_inputs, horizon, seed, constrained, n_constraints)
    )


@functools.wraps(intersection_scenario, assigned=())  # its options: intersection_scenario's
def _intersection_constrained(**overrides) -> Scenario:
    """The paper's Example 1: the intersection with collision chance constraints."""
    return intersection_scenario(constrained=True, **overrides)


#: name -> builder(**kwargs) -> Scenario
SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "paper_linear": _paper_linear,
    "random": _random,
    "intersection": intersection_scenario,
    "intersection_constrained": _intersection_constrained,
    "robots": unicycle_scenario,
    "lane_change": lane_change_scenario,
}


def make_scenario(name: str, **kwargs) -> Scenario:
    """The built-in scenario ``name`` (a key of :data:`SCENARIOS`) built with ``kwargs``."""
    if name not in SCENARIOS:
        raise ConfigError(f"name: expected one of {sorted(SCENARIOS)}, found {name!r}")
    return SCENARIOS[name](**kwargs)
