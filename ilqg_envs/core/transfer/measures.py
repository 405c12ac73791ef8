"""The size of a perturbation, as the paper measures it (Section III).

* :func:`dynamics_epsilon`: eq. (15), max over t and i of the spectral norms ||A'_t - A_t||_2 and
  ||B'^i_t - B^i_t||_2.
* :func:`costs_epsilon`: eq. (13), max over t and i of the Euclidean norm of the change of
  theta^i_{k+1} = [vec Q^i_{k+1}; l^i_{k+1}; vec R^i_k] (array index k of Q[i], l[i], R[i]).
"""

from __future__ import annotations

import numpy as np

from ...errors import GameDimensionError
from ..game import LinearGaussianDynamics, QuadraticCosts
from .checks import check_costs_like, spectral_norms

__all__ = ["dynamics_epsilon", "costs_epsilon"]


def _same_dynamics_shape(a, b):
    for name, d in (("dynamics_a", a), ("dynamics_b", b)):
        if not isinstance(d, LinearGaussianDynamics):
            raise GameDimensionError(
                f"{name}: expected LinearGaussianDynamics, found {type(d).__name__}"
            )
    if a.n_states != b.n_states:
        raise GameDimensionError(
            f"dynamics_b: expected n = {a.n_states} states (as dynamics_a), found {b.n_states}"
        )
    if a.input_dims != b.input_dims:
        raise GameDimensionError(
            f"dynamics_b: expected input sizes {a.input_dims} (as dynamics_a), found {b.input_dims}"
        )
    if a.T is not None and b.T is not None and a.T != b.T:
        raise GameDimensionError(
            f"dynamics_b: expected horizon T = {a.T} (as dynamics_a), found {b.T}"
        )


def dynamics_epsilon(
    dynamics_a: LinearGaussianDynamics, dynamics_b: LinearGaussianDynamics
) -> float:
    """eq. (15): max over t and i of ||A^a_t - A^b_t||_2 and ||B^{a,i}_t - B^{b,i}_t||_2.

    Spectral norms (largest singular value).  A time-invariant object with an open horizon is
    compared at every t of the other.
    """
    _same_dynamics_shape(dynamics_a, dynamics_b)
    eps = float(spectral_norms(dynamics_a.A - dynamics_b.A).max())
    for ba, bb in zip(dynamics_a.B, dynamics_b.B):
        eps = max(eps, float(spectral_norms(ba - bb).max()))
    return eps


def costs_epsilon(costs_a: QuadraticCosts, costs_b: QuadraticCosts) -> float:
    """eq. (13): max over t and i of ||theta^{a,i}_t - theta^{b,i}_t||_2.

    theta^i_{k+1} = [vec Q^i_{k+1}; l^i_{k+1}; vec R^i_k] (array index k of Q, l and R), so the norm
    is sqrt(||dQ||_F^2 + ||dl||^2 + ||dR||_F^2) at each index k.
    """
    for name, c in (("costs_a", costs_a), ("costs_b", costs_b)):
        if not isinstance(c, QuadraticCosts):
            raise GameDimensionError(f"{name}: expected QuadraticCosts, found {type(c).__name__}")
    check_costs_like(
        costs_b, costs_a.n_players, costs_a.n_states, costs_a.input_dims, costs_a.T, "costs_b"
    )
    out = 0.0
    for qa, la, ra, qb, lb, rb in zip(
        costs_a.Q, costs_a.l, costs_a.R, costs_b.Q, costs_b.l, costs_b.R
    ):
        sq = (
            np.sum((qa - qb) ** 2, axis=(-2, -1))
            + np.sum((la - lb) ** 2, axis=-1)
            + np.sum((ra - rb) ** 2, axis=(-2, -1))
        )
        out = max(out, float(np.sqrt(sq.max())))
    return out
