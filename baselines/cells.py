"""Experiment cells: one unit of a sweep each, importable (so every executor can pickle them).

A cell function takes a JSON-serialisable dict (its parameters, seeds included) and returns a
JSON-serialisable dict; :func:`baselines.sweep.run_sweep` runs lists of them serially, on a process
pool or on Ray, with the same rows for the same cells.
"""

from __future__ import annotations

import time

import numpy as np

from ilqg_envs.core.evaluate import expected_costs, propagate, simulate
from ilqg_envs.core.gne import solve_gne
from ilqg_envs.core.inverse import identify, reproduction_errors
from ilqg_envs.core.nash import solve_nash
from ilqg_envs.errors import IlqgError
from ilqg_envs.scenarios.linear_gaussian import paper_linear_game, random_game

__all__ = ["nash_cost_cell", "constrained_game_cell", "compare_reproduction", "flat_strategy"]


def nash_cost_cell(cell: dict) -> dict:
    """Solve ``random_game(**cell["game"])``; its exact expected costs and a Monte-Carlo estimate
    seeded by ``cell["seed"]`` (``cell["n_rollouts"]`` rollouts, default 200)."""
    game = random_game(**cell["game"])
    strategy = solve_nash(game).strategy
    mc = simulate(
        game, strategy, int(cell.get("n_rollouts", 200)), seed=int(cell["seed"])
    ).costs.mean(axis=0)
    return {"expected_costs": expected_costs(game, strategy).tolist(), "mc_costs": mc.tolist()}


def flat_strategy(strategy) -> np.ndarray:
    """[vec K_all, vec alpha_all] of a strategy."""
    return np.concatenate([strategy.K_all.ravel(), strategy.alpha_all.ravel()])


def compare_reproduction(game, truth, ident, tol) -> dict:
    """Re-solve an identified game; relative and absolute deviations from the true equilibrium.

    ``reproduces`` is True when the relative deviations of the policy, the mean states and the mean
    inputs are all <= ``tol``; ``strategy`` is the re-solved strategy (None if re-solving failed).
    """
    try:
        rep = reproduction_errors(ident, reference=truth)
    except IlqgError as exc:
        nan = float("nan")
        return dict(
            policy=nan,
            mean_states=nan,
            inputs=nan,
            policy_abs=nan,
            states_abs=nan,
            inputs_abs=nan,
            reproduces=False,
            resolve_error=str(exc)[:200],
            strategy=None,
        )
    hat = rep["solution"].strategy
    pt, ph = propagate(game, truth), propagate(game, hat)
    out = {k: rep[k] for k in ("policy", "mean_states", "inputs")}
    out.update(
        policy_abs=float(np.linalg.norm(flat_strategy(hat) - flat_strategy(truth))),
        states_abs=float(np.linalg.norm(ph.mean_states - pt.mean_states)),
        inputs_abs=float(
            np.linalg.norm(np.concatenate(ph.mean_inputs, 1) - np.concatenate(pt.mean_inputs, 1))
        ),
        reproduces=bool(max(out.values()) <= tol),
        resolve_error="",
        strategy=hat,
    )
    return out


def constrained_game_cell(cell: dict) -> dict:
    """Section IV.A for one game: ``paper_linear_game(seed, horizon, noise)``; its GNE; Algorithm 1
    with our dual step and with the paper's; both identified games re-solved and compared (at
    relative tolerance ``reproduce_tol``).  Returns the per-game row of ``paper_games.csv``."""
    game = paper_linear_game(
        seed=int(cell["seed"]), horizon=int(cell["horizon"]), noise=float(cell["noise"])
    )
    tol = float(cell["reproduce_tol"])
    t0 = time.perf_counter()
    gne = solve_gne(game)
    t1 = time.perf_counter()
    ident = identify(game.dynamics, gne.strategy, game.constraints)
    t2 = time.perf_counter()
    paper = ident.with_dual("paper")
    row = dict(
        seed=int(cell["seed"]),
        gne_lcp_status=gne.lcp.status,
        gne_lcp_pivots=int(gne.lcp.iterations),
        gne_complementarity=float(gne.complementarity_residual),
        gne_feasibility=float(gne.feasibility_residual),
        n_active=int(gne.active.sum()),
        lam_true_sum=float(gne.lam.sum()),
        identify_success=bool(ident.success),
        constraint_set=ident.constraint_set,
        qp_residual_max=float(ident.max_qp_residual),
        qp_relative_residual_max=float(ident.qp_relative_residuals.max()),
        ours_dual_status=ident.dual_status,
        ours_lcp_residual=float(ident.lcp_residual),
        ours_lam_sum=float(ident.lam.sum()),
        ours_n_active_detected=int(ident.active.sum()),
        paper_dual_status=paper.dual_status,
        paper_lcp_residual=float(paper.lcp_residual),
        paper_lam_sum=float(paper.lam.sum()),
        time_solve_gne_s=t1 - t0,
        time_identify_s=t2 - t1,
    )
    for prefix, ident_k in (("ours", ident), ("paper", paper)):
        c = compare_reproduction(game, gne.strategy, ident_k, tol)
        for k in (
            "policy",
            "mean_states",
            "inputs",
            "policy_abs",
            "states_abs",
            "inputs_abs",
            "reproduces",
            "resolve_error",
        ):
            row[f"{prefix}_{k}"] = c[k]
    return row
