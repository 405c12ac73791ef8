"""Algorithm 1 from demonstrations (ours): estimate the policy, then identify the costs.

The policy is ``dataset.strategy`` in the ``policy`` regime; otherwise the least-squares affine
fit :func:`ilqg_envs.core.estimate.estimate_strategy` on the (reconstructed) states and inputs,
or, when that is rank deficient (E <= n) or the data is incomplete, the ridge fit of behaviour
cloning with the last step kept for the unobserved steps.  Then
:func:`ilqg_envs.core.inverse.identify` (the paper's Algorithm 1; unconstrained games) finds
costs (Q_t, l_t, R_t, time-varying, full matrices) whose equilibrium is that policy.
"""

from __future__ import annotations

from ...core.estimate import estimate_strategy
from ...core.inverse import identify
from ...errors import InsufficientDataError
from ._common import affine_fit, extend_strategy, reconstruct, require_dataset


def estimated_policy(ds):
    """The policy Algorithm 1 starts from (module docstring)."""
    if ds.strategy is not None:
        return ds.strategy
    X, U = reconstruct(ds)
    if ds.T_obs == ds.T:
        try:
            return estimate_strategy(X, [U[..., s] for s in ds.dynamics.input_slices])
        except InsufficientDataError:
            pass
    K, alpha = affine_fit(X, U)
    return extend_strategy(K, alpha, ds.T, ds.input_dims)


def fit(dataset, **identify_options):
    """Identified :class:`QuadraticCosts` (``identify_options`` go to :func:`ilqg_envs.core.inverse.identify`)."""
    ds = require_dataset(dataset)
    ident = identify(ds.dynamics, estimated_policy(ds), None, **identify_options)
    return ident.costs
