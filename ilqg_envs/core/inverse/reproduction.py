"""How well an identification reproduces what was observed: :func:`reproduction_errors`.

The identified game is re-solved (:func:`~ilqg_envs.core.gne.solve_gne`; the Nash solve when
unconstrained) and compared with the observed policy: relative Frobenius deviations of the
stacked [K, alpha], of the mean states E[x_0..x_T] (T+1, n) and of the mean inputs.
"""

from __future__ import annotations

import numpy as np

from ..evaluate import propagate
from ..game import AffineStrategy
from .identification import Identification

__all__ = ["reproduction_errors"]


def reproduction_errors(
    identification: Identification, reference: AffineStrategy | None = None
) -> dict:
    """Re-solve the identified game and compare with ``reference`` (default: the observed policy).

    The identified game is solved with :func:`~ilqg_envs.core.gne.solve_gne` (the Nash solve
    when unconstrained).  Relative deviations, each ||hat - ref||_F / max(||ref||_F, 1e-12) over
    all players and times:

        policy: the stacked [K_all, alpha_all];  mean_states: E[x_0..x_T];  inputs: the mean
        inputs E[u_0..u_{T-1}];  also K and alpha separately, and the re-solved ``solution``.

    Raises what :func:`solve_gne` raises when the identified game has no equilibrium (e.g. after
    an identification that did not succeed).
    """
    from ..gne import solve_gne

    ref = identification.strategy if reference is None else reference
    game = identification.game()
    sol = solve_gne(game)
    hat = sol.strategy

    def rel(a, b):
        return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))

    pr, ph = propagate(game, ref), propagate(game, hat)
    pol_ref = np.concatenate([ref.K_all.reshape(-1), ref.alpha_all.reshape(-1)])
    pol_hat = np.concatenate([hat.K_all.reshape(-1), hat.alpha_all.reshape(-1)])
    return dict(
        policy=rel(pol_hat, pol_ref),
        K=rel(hat.K_all, ref.K_all),
        alpha=rel(hat.alpha_all, ref.alpha_all),
        mean_states=rel(ph.mean_states, pr.mean_states),
        inputs=rel(np.concatenate(ph.mean_inputs, axis=1), np.concatenate(pr.mean_inputs, axis=1)),
        solution=sol,
    )
