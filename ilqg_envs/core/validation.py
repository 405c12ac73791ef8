"""Argument checks shared by the core's public functions (public names, internal use).

Public functions validate their arguments and raise a typed error from :mod:`ilqg_envs.errors`
that names the argument, what was expected and what was found; internals trust their inputs.
The checks used by more than one module live here, so no module imports another's private
helpers.
"""

from __future__ import annotations

from ..errors import GameDimensionError
from .game import AffineStrategy, LQGame

__all__ = ["check_game_strategy"]


def check_game_strategy(game, strategy, need_game: bool = True) -> None:
    """Raise unless ``strategy`` is an :class:`AffineStrategy` that fits ``game``.

    ``game`` must be an :class:`LQGame` when ``need_game`` (else dynamics are accepted: anything
    :meth:`AffineStrategy.check_compatible` takes).
    """
    if need_game and not isinstance(game, LQGame):
        raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
    if not isinstance(strategy, AffineStrategy):
        raise GameDimensionError(f"strategy: expected an AffineStrategy, found {type(strategy).__name__}")
    strategy.check_compatible(game)
