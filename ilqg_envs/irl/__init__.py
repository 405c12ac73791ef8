"""A reward-recovery benchmark for inverse LQG games (math only: numpy, scipy, cvxpy; no RL library).

* :mod:`.datasets` -- ``make_dataset`` (seeded demonstrations in five regimes), the pickle-free
  file format, and the held-out perturbed dynamics used for scoring;
* :mod:`.scoring` -- ``score``: reproduction and transfer regret of a method's output;
* :mod:`.epic` -- ``epic_distance``: the EPIC reward distance per agent;
* :mod:`.rewards` -- reward callables, coverage distributions, least-squares quadratic fits;
* :mod:`.methods` -- the methods on the leaderboard, by name in :data:`METHODS`.

See docs/irl.md.
"""

from .datasets import (
    REGIMES,
    SCENARIOS,
    Dataset,
    HeldOut,
    held_out_dynamics,
    load_dataset,
    make_dataset,
    save_dataset,
)
from .epic import epic_distance
from .methods import METHODS
from .rewards import Coverage, coverage_of, fit_quadratic, quadratic_rewards
from .scoring import Score, score

__all__ = [
    "make_dataset",
    "save_dataset",
    "load_dataset",
    "Dataset",
    "HeldOut",
    "held_out_dynamics",
    "REGIMES",
    "SCENARIOS",
    "score",
    "Score",
    "epic_distance",
    "Coverage",
    "coverage_of",
    "fit_quadratic",
    "quadratic_rewards",
    "METHODS",
]
