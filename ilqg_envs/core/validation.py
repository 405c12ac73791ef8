"""Argument checks shared by the core's public functions (public names, internal use).

Public functions validate their arguments and raise a typed error from :mod:`ilqg_envs.errors`
that names the argument, what was expected and what was found; internals trust their inputs.
The checks used by more than one module live here, so no module imports another's private
helpers.
"""

from __future__ import annotations

from ..errors import ConfigError, ConstrainedGameError, GameDimensionError
from .game import AffineStrategy, LQGame, as_float

__all__ = ["as_float", "check_game_strategy", "require_unconstrained", "require_constrained"]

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
