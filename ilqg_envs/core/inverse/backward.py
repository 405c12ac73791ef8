"""The backward pass of Algorithm 1 over t = T..1 (docs/derivations.md, "Identification"):
:func:`solve_stages` runs the Newton pass of :mod:`.newton_pass` for the PSD set (the default,
``stage_solver="newton"``) and otherwise the conic pass below, every stage by
:func:`~.stage_problems.conic_stage`, folded into the earlier stages' Delta, Omega
(:class:`~.stage_problems.StageResults`).
"""

from __future__ import annotations

from ..evaluate import closed_loop
from ..game import AffineStrategy, LinearGaussianDynamics
from .direct_psd import StagePool, default_threads
from .newton_pass import solve_stages_newton
from .options import IdentifyOptions
from .stage_matrix import stage_matrices
from .stage_problems import StageResults, conic_stage, stage_failure, uses_newton

__all__ = ["solve_stages"]


def solve_stages(
    dyn: LinearGaussianDynamics,
    st: AffineStrategy,
    opts: IdentifyOptions,
    kind: str,
    fail_fast: bool = False,
) -> dict | None:
    """Backward over t: the N stage problems with one constraint set, polishing, the fold into
    Delta, Omega.

    With ``fail_fast`` return None at the first stage some player's problem does not explain.
    The PSD set with ``opts.stage_solver == "newton"`` (the default) runs the pass of
    :mod:`.newton_pass`; otherwise every stage goes to :func:`conic_stage`.
    """
    if uses_newton(opts, kind):
        return solve_stages_newton(dyn, st, opts, fail_fast)
    N = dyn.n_players
    threads = default_threads(N) if opts.threads is None else opts.threads
    with StagePool(threads) as pool:
        return _conic_pass(dyn, st, opts, kind, fail_fast, pool)


def _conic_pass(dyn, st, opts, kind, fail_fast, pool):
    F, beta = closed_loop(dyn, st)
    T, n, N, dims = dyn.T, dyn.n_states, dyn.n_players, dyn.input_dims
    out = StageResults(T, n, dims, kind, "backward")
    for t in range(T, 0, -1):
        k = t - 1
        Ms, parts = [], []
        for i in range(N):
            M, Delta, Omega = stage_matrices(
                dyn, st, F, beta, out.R[i], out.P[i], out.zeta[i], i, t
            )
            Ms.append(M)
            parts.append((Delta, Omega))
        best, stat = conic_stage(Ms, n, dims, opts, kind, t, pool)
        if best is None:
            if fail_fast:
                return None
            raise stage_failure(t, kind, stat, opts)
        for i in range(N):
            out.set(k, i, best[i], *parts[i])
        if fail_fast and out.rel[k].max() > opts.residual_tol:
            return None
    return out.finish(F, beta, st)
