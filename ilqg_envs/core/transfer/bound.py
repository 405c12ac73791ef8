"""Theorem 1's explicit transferability bound.

* :func:`uniform_norm_bound`: xi of eq. (14), the largest norm of the game's matrices and the
  strategy's gains and offsets, forced strictly above 1.
* :func:`transfer_bound_log10` / :func:`transfer_bound`: the appendix "Derivation of the
  transferability cost bound" with every O-constant set to one (eqs. (33), (36) and the final
  displays), in log10 because the bound overflows a float for T >~ 10.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import ConfigError
from ..game import AffineStrategy, LQGame
from ..nash import solve_nash
from ..validation import check_game_strategy
from .checks import check_real_above, check_unconstrained, spectral_norms

__all__ = [
    "NormBound",
    "uniform_norm_bound",
    "TransferBound",
    "transfer_bound_log10",
    "transfer_bound",
]


@dataclass(frozen=True, eq=False)
class NormBound:
    """xi of eq. (14).

    Attributes:
        xi: the value used in the bound: ``max(raw, nextafter(1, 2))``, the smallest float > 1
            when every norm is <= 1 (the lemma needs xi > 1; any larger xi is also valid but looser).
        raw: the largest of the norms below.
        terms: {name: max over t (and i) of that norm} for A, B, W, Q, l, R, K, alpha, mu0,
            Sigma0 (spectral norms of matrices, Euclidean of vectors; K_t and alpha_t stacked
            over players).
    """

    xi: float
    raw: float
    terms: dict


def uniform_norm_bound(game: LQGame, strategy: AffineStrategy) -> NormBound:
    """xi of eq. (14) for a game and a strategy (normally its Nash equilibrium).

    max over i and t of ||A_t||, ||B_t^i||, ||W_t||, ||Q_{t+1}^i||, ||l_{t+1}^i||, ||R_t^i||,
    ||K_t||, ||alpha_t||, ||mu0||, ||Sigma0||, then forced strictly above 1.  The paper's xi must
    also bound the perturbed games' quantities; this evaluates it at the nominal pair given.
    """
    check_game_strategy(game, strategy)
    d, c = game.dynamics, game.costs
    terms = {
        "A": float(spectral_norms(d.A).max()),
        "B": max(float(spectral_norms(b).max()) for b in d.B),
        "W": float(spectral_norms(d.W).max()),
        "Q": max(float(spectral_norms(q).max()) for q in c.Q),
        "l": max(float(np.linalg.norm(v, axis=-1).max()) for v in c.l),
        "R": max(float(spectral_norms(r).max()) for r in c.R),
        "K": float(spectral_norms(strategy.K_all).max()),
        "alpha": float(np.linalg.norm(strategy.alpha_all, axis=-1).max()),
        "mu0": float(np.linalg.norm(d.mu0)),
        "Sigma0": float(spectral_norms(d.Sigma0[None])[0]),
    }
    raw = max(terms.values())
    return NormBound(max(raw, float(np.nextafter(1.0, 2.0))), raw, terms)


@dataclass(frozen=True, eq=False)
class TransferBound:
    """Theorem 1's bound with every O-constant set to one, in log10 (see :func:`transfer_bound_log10`).

    All ``log10_*`` fields have the shape of ``epsilon`` (a float for a scalar epsilon); -inf at
    epsilon = 0.

    Attributes:
        epsilon, T, N, xi: the inputs.
        log10_nu: per-player bound nu, the appendix's chain with constants one (see
            :func:`transfer_bound_log10`); Definition 2 holds with this nu for every player.
        log10_nu_printed: the appendix's last display as printed,
            eps T^6 N^(T^2+5T+11/2) xi^(2T^2+12T+16) (smaller than ``log10_nu`` by 4^T and the trace term).
        log10_total: N nu, the bound on eq. (16)'s sum over players.
        log10_delta_K, log10_delta_alpha: eq. (33), the worst-case policy perturbations
            N^((T+2)^2) xi^(2(T+2)^2) eps and N^((T+2)^2/2) xi^(2(T+2)^2) eps (Proposition 2 at t = 0).
        log10_trace: eq. (36), T^3 4^T N^(T^2+5T+9/2) xi^(2T^2+12T+13) eps.
        log10_F_bar: the closed-loop norm bound F_bar = 2 sqrt(N) xi^2.
        xi_report: the :class:`NormBound` when xi was computed from a game, else None.
    """

    epsilon: object
    T: int
    N: int
    xi: float
    log10_nu: object
    log10_nu_printed: object
    log10_total: object
    log10_delta_K: object
    log10_delta_alpha: object
    log10_trace: object
    log10_F_bar: float
    xi_report: NormBound | None = None

    @property
    def nu(self):
        """10 ** log10_nu as a float (inf when it overflows)."""
        with np.errstate(over="ignore"):
            v = np.power(10.0, np.asarray(self.log10_nu, dtype=float))
        return float(v) if v.ndim == 0 else v

    @property
    def total(self):
        """10 ** log10_total as a float (inf when it overflows)."""
        with np.errstate(over="ignore"):
            v = np.power(10.0, np.asarray(self.log10_total, dtype=float))
        return float(v) if v.ndim == 0 else v


def _as_eps_array(epsilon):
    try:
        e = np.asarray(epsilon, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            f"epsilon: expected a real number >= 0 or an array of them, found {epsilon!r}"
        ) from None
    if not np.all(np.isfinite(e)) or np.any(e < 0):
        raise ConfigError(f"epsilon: expected finite real numbers >= 0, found {epsilon!r}")
    return e


def transfer_bound_log10(epsilon, T: int, N: int, xi: float) -> TransferBound:
    """Theorem 1 / appendix "Derivation of the transferability cost bound", constants set to one.

    The appendix chains, with every O(.) read as "<= 1 times":

        dK = N^((T+2)^2) xi^(2(T+2)^2) eps,   dalpha = N^((T+2)^2/2) xi^(2(T+2)^2) eps     (eq. (33))
        F_bar = 2 sqrt(N) xi^2                                                   (closed-loop norm)
        E_trace = T^3 4^T N^(T^2+5T+9/2) xi^(2T^2+12T+13) eps                   (eq. (36))
        nu = T^6 N F_bar^(2T) xi^7 (sqrt(N) xi dK + dalpha) + E_trace     (display before the last)

    and ``log10_nu`` is this nu.  The last display prints its leading term without the 4^T of
    F_bar^(2T) and without E_trace, nu_printed = eps T^6 N^(T^2+5T+11/2) xi^(2T^2+12T+16)
    (``log10_nu_printed``); with constants one, nu_printed / E_trace = T^3 N xi^3 / 4^T, so for
    T >~ 10 the printed expression is below one of its own terms.  We therefore report the chain
    as the bound and the printed expression beside it.  Theorem 1
    summarises both as O(eps T^6 (N xi^2)^(O(T^2))).  Everything is in log10 because the bound
    overflows float64 already for moderate T (T = 20, N = 3, xi = 1.44 gives about 10^420 eps).

    Args:
        epsilon: float or array >= 0, the common size of the dynamics and cost perturbations
            (eq. (15) and eq. (13)).
        T: horizon >= 1.  N: number of players >= 1.  xi: the uniform norm bound, > 1.
    """
    e = _as_eps_array(epsilon)
    if isinstance(T, (bool, np.bool_)) or not isinstance(T, (int, np.integer)) or T < 1:
        raise ConfigError(f"T: expected an integer >= 1, found {T!r}")
    if isinstance(N, (bool, np.bool_)) or not isinstance(N, (int, np.integer)) or N < 1:
        raise ConfigError(f"N: expected an integer >= 1, found {N!r}")
    xi_f = check_real_above(xi, "xi", 1.0, " (eq. (14))")
    T, N = int(T), int(N)
    lN, lx, lT = np.log10(N), np.log10(xi_f), np.log10(T)
    with np.errstate(divide="ignore"):
        le = np.log10(e)

    def out(v):
        return float(v) if np.ndim(v) == 0 else v

    s = (T + 2) ** 2
    l4 = np.log10(4.0)
    log_dK = le + s * lN + 2 * s * lx
    log_dalpha = le + 0.5 * s * lN + 2 * s * lx
    log_Fbar = np.log10(2.0) + 0.5 * lN + 2 * lx
    log_trace = le + 3 * lT + T * l4 + (T * T + 5 * T + 4.5) * lN + (2 * T * T + 12 * T + 13) * lx
    log_lead = (
        6 * lT + lN + 2 * T * log_Fbar + 7 * lx + _log10_add(0.5 * lN + lx + log_dK, log_dalpha)
    )
    log_nu = _log10_add(log_lead, log_trace)
    log_printed = le + 6 * lT + (T * T + 5 * T + 5.5) * lN + (2 * T * T + 12 * T + 16) * lx
    return TransferBound(
        epsilon=out(e),
        T=T,
        N=N,
        xi=xi_f,
        log10_nu=out(log_nu),
        log10_nu_printed=out(log_printed),
        log10_total=out(log_nu + lN),
        log10_delta_K=out(log_dK),
        log10_delta_alpha=out(log_dalpha),
        log10_trace=out(log_trace),
        log10_F_bar=float(log_Fbar),
    )


def _log10_add(a, b):
    """log10(10^a + 10^b) without overflow (-inf + -inf = -inf)."""
    ln10 = np.log(10.0)
    with np.errstate(invalid="ignore"):
        return np.logaddexp(np.asarray(a) * ln10, np.asarray(b) * ln10) / ln10


def transfer_bound(game: LQGame, strategy: AffineStrategy | None, epsilon) -> TransferBound:
    """Theorem 1's bound for a game: :func:`transfer_bound_log10` with T, N from the game and xi
    from :func:`uniform_norm_bound` (eq. (14)) of the game and strategy.

    Args:
        game: the expert :class:`LQGame`.
        strategy: the expert strategy entering xi through ||K_t||, ||alpha_t||; None solves the
            game's feedback Nash equilibrium (unconstrained games).
        epsilon: float or array >= 0.
    """
    if strategy is None:
        check_unconstrained(game, "game")
        strategy = solve_nash(game).strategy
    nb = uniform_norm_bound(game, strategy)
    b = transfer_bound_log10(epsilon, game.T, game.n_players, nb.xi)
    return TransferBound(**{**b.__dict__, "xi_report": nb})
