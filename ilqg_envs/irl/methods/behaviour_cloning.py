"""Behaviour cloning: the affine policy fitted to the demonstrations, no reward (the reference to beat).

u_t = -K_t x_t - alpha_t fitted by per-t ridge least squares on the (reconstructed, see
:mod:`._common`) states and inputs.  With ``incomplete`` data the last observed step's gain and
offset are kept for the unobserved steps.  Scored on transfer by keeping this policy unchanged
on the held-out dynamics.
"""

from __future__ import annotations

from ...core.game import AffineStrategy
from ._common import affine_fit, extend_strategy, reconstruct, require_dataset


def fit(dataset, ridge: float = 1e-8) -> AffineStrategy:
    """The fitted :class:`AffineStrategy` of horizon T (``policy`` regime: the given policy itself)."""
    ds = require_dataset(dataset)
    if ds.strategy is not None:
        return ds.strategy
    X, U = reconstruct(ds)
    K, alpha = affine_fit(X, U, ridge)
    return extend_strategy(K, alpha, ds.T, ds.input_dims)
