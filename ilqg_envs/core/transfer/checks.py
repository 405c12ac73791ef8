"""Argument checks and small helpers shared by the transferability modules.

* :func:`check_unconstrained`: Section III is for unconstrained games (a ConstrainedGameError otherwise).
* :func:`check_epsilon`, :func:`check_kind`, :func:`as_generator`: a perturbation size >= 0, a
  known kind, and a seed (int >= 0 or a numpy Generator) turned into the Generator every draw uses.
* :func:`spectral_norms`: largest singular values of a stack (..., p, q) -> (...).
* :func:`check_real_above`: a finite real number above a floor.
* :func:`check_costs_like`: two :class:`~ilqg_envs.core.game.QuadraticCosts` of the same shape.
"""

from __future__ import annotations

import numpy as np

from ...errors import ConfigError, GameDimensionError
from ..validation import require_unconstrained


def check_unconstrained(game, name: str) -> None:
    require_unconstrained(
        game,
        name,
        "the transferability analysis (Section III) is for unconstrained games, "
        "drop them with game.replace(constraints=None)",
    )


def check_epsilon(epsilon, name="epsilon") -> float:
    try:
        eps = float(epsilon)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a real number >= 0, found {epsilon!r}") from None
    if not np.isfinite(eps) or eps < 0:
        raise ConfigError(f"{name}: expected a finite real number >= 0, found {epsilon!r}")
    return eps


def as_generator(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, (bool, np.bool_)) or not isinstance(
        seed, (int, np.integer, np.random.SeedSequence)
    ):
        raise ConfigError(f"seed: expected an int >= 0 or a numpy Generator, found {seed!r}")
    if isinstance(seed, (int, np.integer)) and seed < 0:
        raise ConfigError(f"seed: expected an int >= 0 or a numpy Generator, found {seed!r}")
    return np.random.default_rng(seed)


def check_kind(kind, allowed) -> str:
    if kind not in allowed:
        raise ConfigError(f"kind: expected one of {list(allowed)}, found {kind!r}")
    return kind


def spectral_norms(stack: np.ndarray) -> np.ndarray:
    """Spectral norms of a stack (..., p, q) -> (...)."""
    if stack.shape[-1] == 0 or stack.shape[-2] == 0:
        return np.zeros(stack.shape[:-2])
    return np.linalg.norm(stack, ord=2, axis=(-2, -1))


def check_costs_like(costs, N, n, input_dims, T, name):
    if costs.n_players != N:
        raise GameDimensionError(f"{name}: expected {N} players, found {costs.n_players}")
    if costs.n_states != n:
        raise GameDimensionError(f"{name}: expected n = {n} states, found {costs.n_states}")
    if costs.input_dims != input_dims:
        raise GameDimensionError(
            f"{name}: expected input sizes {input_dims}, found {costs.input_dims}"
        )
    if T is not None and costs.T is not None and costs.T != T:
        raise GameDimensionError(f"{name}: expected horizon T = {T}, found {costs.T}")


def check_real_above(
    value, name: str, floor: float, note: str = "", show_converted: bool = False
) -> float:
    """``value`` as a float, finite and > ``floor``, else a ConfigError naming ``name``.

    ``note`` ends the expectation (e.g. the equation that defines the quantity); the message shows
    ``value`` as given, or as converted to float (nan when it is not a number) with ``show_converted``.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not np.isfinite(v) or v <= floor:
        raise ConfigError(
            f"{name}: expected a finite real number > {floor:g}{note}, "
            f"found {v if show_converted else value!r}"
        )
    return v
