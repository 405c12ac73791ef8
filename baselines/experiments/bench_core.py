"""Benchmark of the math core: median wall time of repeated runs, printed (and written with --json).

    python -m baselines.experiments.bench_core [--repeats 30] [--json docs/results/bench/bench_core.json]

Measures solve_nash on the paper's example (N=3, n=3, T=20) and on a larger game (N=4, n=16,
m_i=2, T=100), each beside a plain per-player Python loop over the same coupled Riccati recursion
(:func:`solve_nash_loop`, checked to give the same policy), expected_costs on both, simulate with
100,000 rollouts of the paper's example, and solve_nash_batch on 100 copies of the paper's example
against a Python loop over solve_nash.

On the authors' published intersection (N = 3, n = 12, m_i = 2, T = 49) it puts solve_nash beside
the frozen reference copy of it (:mod:`baselines.experiments.reference_solvers`) and beside a
compiled floor (:func:`riccati_floor`: a numba loop doing only the recursion's matrix
operations, checked to give the same policy), as medians of rounds that run each once in rotated
order; the goal is solve_nash within 3x of the floor.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

import ilqg_envs as il
from baselines.bench import median_time, report, run_benchmark
from baselines.config import BenchConfig
from ilqg_envs.scenarios import paper_linear_game, random_game


@dataclass(frozen=True)
class Config(BenchConfig):
    QUICK: ClassVar[dict] = dict(repeats=3)
    DESCRIPTION: ClassVar[str] = __doc__


def solve_nash_loop(game) -> tuple[list, list]:
    """The feedback Nash policy by the textbook per-player loop (the comparison of the benchmark).

    Backwards over t, with player i's value x'P^i x + 2 zeta^i'x and S^i = Q^i_t + P^i_{t+1},
    s^i = l^i_t / 2 + zeta^i_{t+1} (eq. (2)'s costs, Q_t weighting x_{t+1}): the coupled first-order
    conditions sum_j M_ij K_j = B_i' S^i A, sum_j M_ij alpha_j = B_i' s^i with
    M_ii = R^i + B_i' S^i B_i, M_ij = B_i' S^i B_j, built block by block in Python loops over the
    players; then P^i = F' S^i F + K_i' R^i K_i and zeta^i = F' (S^i beta + s^i) + K_i' R^i alpha_i
    with F = A - sum_j B_j K_j, beta = -sum_j B_j alpha_j.  Returns (K[t][i], alpha[t][i]).
    """
    dyn, costs = game.dynamics, game.costs
    N, n, T, m = game.n_players, dyn.n_states, dyn.T, list(dyn.input_dims)
    off = np.concatenate([[0], np.cumsum(m)])
    P = [np.zeros((n, n)) for _ in range(N)]
    z = [np.zeros(n) for _ in range(N)]
    K_out, a_out = [None] * T, [None] * T
    for t in range(T - 1, -1, -1):
        A = dyn.A[t]
        B = [dyn.B[i][t] for i in range(N)]
        S = [costs.Q[i][t] + P[i] for i in range(N)]
        s = [0.5 * costs.l[i][t] + z[i] for i in range(N)]
        M = np.zeros((off[-1], off[-1]))
        rhs_K = np.zeros((off[-1], n))
        rhs_a = np.zeros(off[-1])
        for i in range(N):
            for j in range(N):
                M[off[i] : off[i + 1], off[j] : off[j + 1]] = B[i].T @ S[i] @ B[j]
            M[off[i] : off[i + 1], off[i] : off[i + 1]] += costs.R[i][t]
            rhs_K[off[i] : off[i + 1]] = B[i].T @ S[i] @ A
            rhs_a[off[i] : off[i + 1]] = B[i].T @ s[i]
        K_all = np.linalg.solve(M, rhs_K)
        a_all = np.linalg.solve(M, rhs_a)
        K = [K_all[off[i] : off[i + 1]] for i in range(N)]
        a = [a_all[off[i] : off[i + 1]] for i in range(N)]
        F = A - sum(B[j] @ K[j] for j in range(N))
        beta = -sum(B[j] @ a[j] for j in range(N))
        for i in range(N):
            Ri = costs.R[i][t]
            P[i] = F.T @ S[i] @ F + K[i].T @ Ri @ K[i]
            z[i] = F.T @ (S[i] @ beta + s[i]) + K[i].T @ Ri @ a[i]
        K_out[t], a_out[t] = K, a
    return K_out, a_out


@functools.cache
def riccati_floor():
    """The compiled floor of the coupled Riccati recursion, or None without numba (compiled once
    per process, at its first call).

    Returns ``floor(A, B_all, Qt, R_all, starts, dims) -> X (T, M, n+1)``: the recursion of
    :func:`ilqg_envs.core.nash.riccati_backward` in its augmented form (V = [[P, zeta/2],
    [zeta'/2, c]], Qt the augmented stage costs (N, T, n+1, n+1)) and nothing else: per t the
    stacked matrix Phi_t and right-hand side, one LAPACK solve for X_t = [K_t | alpha_t], the
    closed loop and each player's value update, compiled by numba (no condition numbers, noise
    constants or checks).
    """
    try:
        import numba
    except ImportError:
        return None

    @numba.njit(cache=False)
    def floor(A, B, Qt, R, starts, dims):
        T, n, M = B.shape
        N, n1 = Qt.shape[0], n + 1
        V = Qt[:, T - 1].copy()
        X_all = np.empty((T, M, n1))
        At, Bt = np.zeros((n1, n1)), np.zeros((n1, M))
        At[n, n] = 1.0
        for t in range(T - 1, -1, -1):
            At[:n, :n] = A[t]
            Bt[:n, :] = B[t]
            Phi = R[t].copy()
            rhs = np.empty((M, n1))
            for i in range(N):
                s0, m = starts[i], dims[i]
                Bi = np.ascontiguousarray(B[t][:, s0 : s0 + m].T)
                BV = Bi @ np.ascontiguousarray(V[i][:n, :])  # B_i'[P | zeta/2]
                BP = np.ascontiguousarray(BV[:, :n])
                Phi[s0 : s0 + m, :] += BP @ B[t]
                rhs[s0 : s0 + m, :n] = BP @ A[t]
                rhs[s0 : s0 + m, n] = BV[:, n]
            X = np.linalg.solve(Phi, rhs)
            X_all[t] = X
            Ft = At - Bt @ X
            for i in range(N):
                s0, m = starts[i], dims[i]
                Xi = np.ascontiguousarray(X[s0 : s0 + m, :])
                Ri = np.ascontiguousarray(R[t][s0 : s0 + m, s0 : s0 + m])
                Vi = Ft.T @ V[i] @ Ft + Xi.T @ Ri @ Xi
                if t >= 1:
                    Vi += Qt[i, t - 1]
                V[i] = 0.5 * (Vi + Vi.T)
        return X_all

    return floor


def floor_inputs(game) -> tuple:
    """The arguments of :func:`riccati_floor`'s function for ``game`` (contiguous float arrays)."""
    dyn, costs = game.dynamics, game.costs
    n, T = dyn.n_states, dyn.T
    Qt = np.zeros((game.n_players, T, n + 1, n + 1))
    for i in range(game.n_players):
        Qt[i, :, :n, :n] = costs.Q[i]
        Qt[i, :, :n, n] = Qt[i, :, n, :n] = 0.5 * costs.l[i]
    dims = np.array(dyn.input_dims, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(dims)[:-1]]).astype(np.int64)
    arrays = (dyn.A, dyn.B_all, Qt, costs.R_all)
    return tuple(np.ascontiguousarray(a, dtype=float) for a in arrays) + (starts, dims)


def rotated_medians(fns: dict, rounds: int) -> dict:
    """{name: median wall seconds} over ``rounds`` rounds that run every function once, the order
    rotated by one each round (so that none always runs first, or after the same one)."""
    names = list(fns)
    times = {k: [] for k in names}
    for r in range(rounds):
        for k in names[r % len(names) :] + names[: r % len(names)]:
            t0 = time.perf_counter()
            fns[k]()
            times[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def authors_nash_timings(rounds: int) -> dict:
    """solve_nash on the authors' intersection: current, frozen reference and compiled floor (ms,
    rotated medians), and the ratios."""
    from baselines.experiments import reference_solvers
    from ilqg_envs.scenarios.authors import authors_game

    game = authors_game("intersection").game
    sol = il.solve_nash(game)
    fns = {
        "solve_nash": lambda: il.solve_nash(game),
        "frozen": lambda: reference_solvers.solve_nash(game),
    }
    floor = riccati_floor()
    if floor is not None:
        args = floor_inputs(game)
        X = floor(*args)  # compiles
        gap = max(
            np.abs(X[..., :-1] - sol.strategy.K_all).max(),
            np.abs(X[..., -1] - sol.strategy.alpha_all).max(),
        )
        if not gap <= 1e-8 * max(1.0, float(np.abs(sol.strategy.K_all).max())):
            raise RuntimeError(f"the compiled floor disagrees with solve_nash by {gap:.2e}")
        fns["floor"] = lambda: floor(*args)
    med = rotated_medians(fns, rounds)
    key = "authors' intersection (N=3, n=12, m=2, T=49)"
    res = {
        f"solve_nash {key} [ms]": 1e3 * med["solve_nash"],
        "solve_nash frozen reference, same game [ms]": 1e3 * med["frozen"],
    }
    if floor is None:
        res["compiled floor (numba loop), same game"] = "not measured: numba is not installed"
    else:
        res["compiled floor (numba loop), same game [ms]"] = 1e3 * med["floor"]
        res["solve_nash / compiled floor [x]"] = med["solve_nash"] / med["floor"]
    return res


def loop_agrees(game, strategy) -> float:
    """Largest difference between :func:`solve_nash_loop`'s policy and ``strategy`` (K and alpha)."""
    K, a = solve_nash_loop(game)
    K_all = np.stack([np.concatenate(K[t], axis=0) for t in range(game.T)])
    a_all = np.stack([np.concatenate(a[t]) for t in range(game.T)])
    return float(
        max(np.abs(K_all - strategy.K_all).max(), np.abs(a_all - strategy.alpha_all).max())
    )


def main(argv=None) -> dict:
    return run_benchmark(Config, _measure, argv)


def _measure(cfg: Config) -> dict:
    paper = paper_linear_game(constrained=False)
    large = random_game(4, 16, 2, 100, seed=0)
    s_paper = il.solve_nash(paper).strategy
    s_large = il.solve_nash(large).strategy
    for name, g, s in (("paper", paper, s_paper), ("large", large, s_large)):
        gap = loop_agrees(g, s)
        if not gap <= 1e-8 * max(1.0, float(np.abs(s.K_all).max())):
            raise RuntimeError(
                f"the per-player loop disagrees with solve_nash on the {name} game by {gap:.2e}"
            )
    copies = [paper_linear_game(seed=k, constrained=False) for k in range(100)]
    r = cfg.repeats
    few = max(3, r // 5)
    res = {
        "solve_nash paper (N=3, n=3, T=20) [ms]": 1e3
        * median_time(lambda: il.solve_nash(paper), r),
        "per-player loop, paper [ms]": 1e3 * median_time(lambda: solve_nash_loop(paper), r),
        "solve_nash large (N=4, n=16, m=2, T=100) [ms]": 1e3
        * median_time(lambda: il.solve_nash(large), r),
        "per-player loop, large [ms]": 1e3 * median_time(lambda: solve_nash_loop(large), r),
        "expected_costs paper [ms]": 1e3
        * median_time(lambda: il.expected_costs(paper, s_paper), r),
        "expected_costs large [ms]": 1e3
        * median_time(lambda: il.expected_costs(large, s_large), r),
        "simulate paper, 100,000 rollouts [s]": median_time(
            lambda: il.simulate(paper, s_paper, 100_000, seed=0), few, 1
        ),
    }
    loop = median_time(lambda: [il.solve_nash(g) for g in copies], few, 1)
    batch = median_time(lambda: il.solve_nash_batch(copies), few, 1)
    res["100 x solve_nash loop [ms]"] = 1e3 * loop
    res["solve_nash_batch of 100 [ms]"] = 1e3 * batch
    res["batch speed-up per game [x]"] = loop / batch
    res.update(authors_nash_timings(max(3, r)))
    return report("core benchmark", res, cfg)


if __name__ == "__main__":
    main()
