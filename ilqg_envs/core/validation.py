"""Argument checks shared by the core's public functions (public names, internal use).

Public functions validate their arguments and raise a typed error from :mod:`ilqg_envs.errors`
that names the argument, what was expected and what was found; internals trust their inputs.
The checks used by more than one module live here, so no module imports another's private
helpers.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError, ConstrainedGameError, GameDimensionError
from .game import AffineStrategy, LQGame, as_float

__all__ = [
    "as_float",
    "check_bool",
    "check_int",
    "check_number",
    "check_game_strategy",
    "require_unconstrained",
    "require_constrained",
]

# ``as_float(value, name)`` (a float64 array of finite values, or an InvalidGameError naming ``name``) is
# defined with the game's constructors in :mod:`ilqg_envs.core.game`, which cannot import this module;
# it is re-exported here so that every shared check is imported from one place.


def check_game_strategy(game, strategy, need_game: bool = True) -> None:
    """Raise unless ``strategy`` is an :class:`AffineStrategy` that fits ``game``.

    ``game`` must be an :class:`LQGame` when ``need_game`` (else dynamics are accepted: anything
    :meth:`AffineStrategy.check_compatible` takes).
    """
    if need_game and not isinstance(game, LQGame):
        raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
    if not isinstance(strategy, AffineStrategy):
        raise GameDimensionError(
            f"strategy: expected an AffineStrategy, found {type(strategy).__name__}"
        )
    strategy.check_compatible(game)


def require_unconstrained(
    game,
    name: str = "game",
    why: str = "solve_nash is for unconstrained games, use solve_gne for the generalized Nash "
    "equilibrium",
) -> None:
    """Raise unless ``game`` is an LQGame without shared constraints; ``why`` ends the message."""
    if not isinstance(game, LQGame):
        raise GameDimensionError(f"{name}: expected an LQGame, found {type(game).__name__}")
    if game.is_constrained:
        raise ConstrainedGameError(
            f"{name}: has {game.constraints.n_constraints} shared constraints; {why}"
        )


def require_constrained(game, name: str = "game") -> None:
    """Raise unless ``game`` is an LQGame with shared constraints."""
    if not isinstance(game, LQGame):
        raise GameDimensionError(f"{name}: expected an LQGame, found {type(game).__name__}")
    if not game.is_constrained:
        raise ConfigError(f"{name}: has no shared constraints; use solve_nash or solve_gne")


def check_bool(value, name: str) -> bool:
    """``value`` as a Python bool; only ``True``/``False`` (or numpy bools) are accepted.

    A string such as ``"no"`` is truthy, so ``bool(value)`` would read it as True: it is refused
    (a ConfigError naming ``name``) instead of guessed.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"{name}: expected True or False, found {value!r}")
    return bool(value)


def check_int(value, name: str, *, min: int | None = None) -> int:
    """``value`` as an int (numpy integers accepted, bools refused), at least ``min`` if given."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"{name}: expected an integer{_at_least(min)}, found {value!r}")
    if min is not None and value < min:
        raise ConfigError(f"{name}: expected an integer{_at_least(min)}, found {value!r}")
    return int(value)


def check_number(value, name: str, *, min: float | None = None) -> float:
    """``value`` as a finite float (ints and numpy numbers accepted, bools refused), at least
    ``min`` if given."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )
    if not ok or not math.isfinite(value) or (min is not None and value < min):
        raise ConfigError(f"{name}: expected a finite number{_at_least(min)}, found {value!r}")
    return float(value)


def _at_least(low) -> str:
    return "" if low is None else f" >= {low}"
