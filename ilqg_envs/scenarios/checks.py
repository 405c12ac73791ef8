"""Well-posedness checks of a scenario's LQ game.

:func:`check_bounded_below`: every player's stage state cost x'Q_t x + l_t'x (eq. (2)) is bounded
below, i.e. Q_t is positive semidefinite and l_t lies in the range of Q_t.  Then its minimum is
-l_t'Q_t^+ l_t / 4; otherwise the cost falls without bound along a null direction v of Q_t with
v'l_t != 0 (a best response on other dynamics can exploit it).  Every built-in scenario is
checked at construction (``docs/scenarios.md``, "Costs bounded below").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.game import LQGame
from ..errors import GameDimensionError, InvalidGameError

__all__ = ["BOUNDED_BELOW_TOL", "BoundedBelowReport", "check_bounded_below"]

#: Relative tolerance of :func:`check_bounded_below` (see there).
BOUNDED_BELOW_TOL = 1e-8


@dataclass(frozen=True)
class BoundedBelowReport:
    """What :func:`check_bounded_below` measured.

    Attributes:
        min_eigenvalue: (N, T) smallest eigenvalue of Q^i_t divided by max(1, ||Q^i_t||_2).
        null_residual: (N, T) ||P_null l^i_t|| / max(1, ||l^i_t||), P_null the projector on the
            eigenvectors of Q^i_t with eigenvalue <= tol max(1, ||Q^i_t||_2).
        lower_bound: (N, T) min over x of x'Q^i_t x + l^i_t'x = -l'Q^+ l / 4 on the range part
            (-inf where the null residual exceeds the tolerance).
        tol: the tolerance used.
    """

    min_eigenvalue: np.ndarray
    null_residual: np.ndarray
    lower_bound: np.ndarray
    tol: float

    @property
    def bounded(self) -> bool:
        return bool(
            np.all(self.min_eigenvalue >= -self.tol) and np.all(self.null_residual <= self.tol)
        )


def check_bounded_below(
    game: LQGame, tol: float = BOUNDED_BELOW_TOL, raise_error: bool = True
) -> BoundedBelowReport:
    """Check that every player's stage cost x'Q^i_t x + l^i_t'x is bounded below, for every t.

    Criterion (scale-free, per player i and array index t = 0..T-1, which weighs x_{t+1}):
    with s = max(1, ||Q||_2), lambda_min(Q) >= -tol s (PSD), and the component of l on the
    eigenvectors of Q with eigenvalue <= tol s has norm <= tol max(1, ||l||) (l in range(Q)).

    Args:
        game: an :class:`~ilqg_envs.core.game.LQGame`.
        tol: the relative tolerance (``BOUNDED_BELOW_TOL`` = 1e-8).
        raise_error: raise on failure (default) or only report.

    Returns:
        a :class:`BoundedBelowReport`.

    Raises:
        InvalidGameError: some Q^i_t is not PSD or some l^i_t has a component in its null space
            (the message names the first player and time).
    """
    if not isinstance(game, LQGame):
        raise GameDimensionError(f"game: expected an LQGame, found {type(game).__name__}")
    if not (isinstance(tol, (int, float)) and np.isfinite(tol) and tol > 0):
        raise GameDimensionError(f"tol: expected a finite number > 0, found {tol!r}")
    Q = np.stack(game.costs.Q)  # (N, T, n, n)
    l = np.stack(game.costs.l)  # (N, T, n)
    w, V = np.linalg.eigh(0.5 * (Q + np.swapaxes(Q, -1, -2)))  # ascending
    scale = np.maximum(1.0, np.abs(w).max(axis=-1))  # (N, T)
    min_eig = w[..., 0] / scale
    coef = np.einsum("...nk,...n->...k", V, l)  # l in the eigenbasis
    null = w <= tol * scale[..., None]
    resid = np.sqrt(np.sum(np.where(null, coef, 0.0) ** 2, axis=-1)) / np.maximum(
        1.0, np.linalg.norm(l, axis=-1)
    )
    inv = np.where(null, 0.0, 1.0 / np.where(null, 1.0, w))
    lower = -0.25 * np.sum(coef**2 * inv, axis=-1)
    lower = np.where(resid <= tol, lower, -np.inf)
    report = BoundedBelowReport(min_eig, resid, lower, float(tol))
    if raise_error and not report.bounded:
        bad = (min_eig < -tol) | (resid > tol)
        i, t = (int(v) for v in np.argwhere(bad)[0])
        what = (
            f"Q is not positive semidefinite (smallest eigenvalue {min_eig[i, t] * scale[i, t]:.3g})"
            if min_eig[i, t] < -tol
            else f"l has a component {resid[i, t]:.3g} (relative) in the null space of Q"
        )
        raise InvalidGameError(
            f"game: expected stage costs bounded below (Q PSD, l in range(Q)); player {i}, "
            f"array index t = {t} (weighing x_{t + 1}): {what}; {int(bad.sum())} (player, t) "
            "pairs fail"
        )
    return report
