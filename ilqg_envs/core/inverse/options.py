"""The options of :func:`~ilqg_envs.core.inverse.identify` as one frozen, validated dataclass.

:class:`IdentifyOptions` (built from keyword arguments by ``from_kwargs``; unknown keys are an
error), and the admissible values of its two choices, ``CONSTRAINT_SETS`` (the constraint set of
eq. (11): the paper's box or the PSD cone) and ``DUAL_METHODS`` (our dual step or the paper's
eq. (12)).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cache

import numpy as np

from ...errors import ConfigError

__all__ = ["IdentifyOptions", "CONSTRAINT_SETS", "DUAL_METHODS", "STAGE_SOLVERS"]


CONSTRAINT_SETS = ("auto", "box", "psd")


DUAL_METHODS = ("nnls", "paper")


STAGE_SOLVERS = ("newton", "conic")


@cache
def installed_solvers() -> tuple:
    """cvxpy's installed solvers, looked up once per process (the look-up probes every solver
    interface each time, a few ms)."""
    import cvxpy as cp

    return tuple(cp.installed_solvers())


@dataclass(frozen=True)
class IdentifyOptions:
    """Options of :func:`identify` (pass them as keyword arguments; unknown keys are an error).

    Attributes:
        constraint_set: ``"auto"`` (default), ``"box"`` (the paper's) or ``"psd"``; see
            :mod:`ilqg_envs.core.inverse` for when each is appropriate.
        tau: lower bound on diag(R), diag(Q) (box) or on R's eigenvalues (psd); sets the scale of
            each player's identified costs.  Default 1.
        tau_bar: bound on |off-diagonal| entries (box); default tau / max(n - 1, m - 1, 1), the
            largest value that keeps diagonal dominance.
        dual: ``"nnls"`` (default, ours, always reproduces) or ``"paper"`` (eq. (12)).
        active_tol: relative tolerance for "active" constraints along the observed mean, default
            1e-6 (observations from :func:`solve_gne` are active to ~1e-15; estimated policies
            need a looser value).
        residual_tol: a stage counts as explained when its relative residual
            ||M theta|| / sum_j |theta_j| ||M[:, j]|| (the residual against the size of its terms) is at
            most this; the fallbacks and ``success`` use it.  Default 1e-8.
        polish: the least-squares polishing step (default on).
        regularization: weight eps of the tie-break term eps ||theta|| added to each stage's
            ||M theta|| (on M scaled to unit norm) when no exact explanation exists; default 1e-6.
            Without it the set of minimisers is unbounded (one can add c (P_t, zeta_t, R_{t-1}) for any
            c > 0) and the interior-point solver drifts to huge costs.  0 switches it off.
        joint_fallback: when the backward pass leaves a stage unexplained with every constraint set
            tried, identify all stages of each player at once (a convex problem, see
            :func:`solve_joint`); the result's ``stage_method`` says which was used.  Default on.
        verify: for ``dual="nnls"``, re-solve the identified constrained game and keep the fitted
            lambda only if the LCP returns the observed equilibrium (the identified game can have
            several generalized equilibria); otherwise use lambda = 0 (l = lbar), which always
            reproduces it, and say so in ``dual_status`` (``"zero_fallback"``).  Default on.
        stage_solver: how the exact PSD stage problems are solved.  ``"newton"`` (default): a
            semismooth Newton method on their dual, all players of a stage at once, exact to
            round-off (:mod:`~ilqg_envs.core.inverse.newton_psd`); a player it leaves unsolved
            (no exact explanation, or no convergence within its iteration limit) goes to the
            conic solver below.  ``"conic"``: every stage problem by the conic solver.  The box
            set always uses the conic solver.
        solver: cvxpy solver name of the conic problems, default ``"CLARABEL"`` (``"SCS"`` also
            handles the SDP).
        solver_options: extra keyword arguments of ``Problem.solve``.  With the PSD set, the default
            solver and no solver options, the conic exact problems are solved directly with
            Clarabel, the players of a stage in parallel threads
            (:mod:`~ilqg_envs.core.inverse.direct_psd`); giving solver options (or another
            solver) sends them through cvxpy instead.
        threads: players' conic exact PSD problems solved at once per stage; default None: one
            per player, at most the cores available.  1 solves them one after the other.
    """

    constraint_set: str = "auto"
    tau: float = 1.0
    tau_bar: float | None = None
    dual: str = "nnls"
    active_tol: float = 1e-6
    residual_tol: float = 1e-8
    polish: bool = True
    regularization: float = 1e-6
    verify: bool = True
    joint_fallback: bool = True
    stage_solver: str = "newton"
    solver: str = "CLARABEL"
    solver_options: dict | None = None
    threads: int | None = None

    def __post_init__(self):
        if self.constraint_set not in CONSTRAINT_SETS:
            raise ConfigError(
                f"constraint_set: expected one of {CONSTRAINT_SETS}, found {self.constraint_set!r}"
            )
        if self.dual not in DUAL_METHODS:
            raise ConfigError(f"dual: expected one of {DUAL_METHODS}, found {self.dual!r}")
        if self.stage_solver not in STAGE_SOLVERS:
            raise ConfigError(
                f"stage_solver: expected one of {STAGE_SOLVERS}, found {self.stage_solver!r}"
            )
        for name in ("tau", "active_tol", "residual_tol", "regularization"):
            v = getattr(self, name)
            floor_ok = name == "regularization"
            if (
                not isinstance(v, (int, float))
                or not np.isfinite(v)
                or v < 0
                or (v == 0 and not floor_ok)
            ):
                raise ConfigError(
                    f"{name}: expected a finite number {'>= 0' if floor_ok else '> 0'}, found {v!r}"
                )
        if self.tau_bar is not None and (
            not isinstance(self.tau_bar, (int, float))
            or not np.isfinite(self.tau_bar)
            or self.tau_bar <= 0
        ):
            raise ConfigError(
                f"tau_bar: expected None or a finite number > 0, found {self.tau_bar!r}"
            )
        for name in ("polish", "verify", "joint_fallback"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name}: expected True or False, found {getattr(self, name)!r}")
        if not isinstance(self.solver, str):
            raise ConfigError(f"solver: expected a cvxpy solver name, found {self.solver!r}")
        if self.solver.upper() not in installed_solvers():
            raise ConfigError(
                f"solver: expected one of the installed cvxpy solvers {list(installed_solvers())}, "
                f"found {self.solver!r}"
            )
        if self.solver_options is not None and not isinstance(self.solver_options, dict):
            raise ConfigError(
                f"solver_options: expected a dict or None, found {type(self.solver_options).__name__}"
            )
        if self.threads is not None and (
            isinstance(self.threads, bool) or not isinstance(self.threads, int) or self.threads < 1
        ):
            raise ConfigError(f"threads: expected None or an int >= 1, found {self.threads!r}")

    @classmethod
    def from_kwargs(cls, options: dict) -> IdentifyOptions:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(
                f"identify: unknown option(s) {unknown}; expected a subset of {sorted(known)}"
            )
        return cls(**options)
