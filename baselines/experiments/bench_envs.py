"""Benchmark of the environments: env-steps per second of every registered env, median of repeats, printed.

    python -m baselines.experiments.bench_envs [--repeats 5] [--steps 20000] [--quick]
        [--json docs/results/bench/bench_envs.json]

Each registered env (``ilqg_envs.envs.ENV_SPECS``) is made with its default kwargs and stepped
with actions sampled once from its action spaces before timing (a pool of 64 joint actions,
cycled), so the figure is the env's own cost per ``step``; resets at the episode ends are
included.  An env whose entry point fails to import or construct is skipped, with the reason.
Slow envs get fewer steps (each repeat is capped at about ``--budget`` seconds).  The batched
env (``BatchedLQGameEnv``) on the paper's example counts ``num_envs`` env-steps per call.  For
comparison, ``dict-loop`` is a bare Python loop over the paper's linear dynamics with dict actions,
observations and rewards (:func:`bench_dict_loop`: no spaces, checks or info), the least a
dict-based multi-agent env can do per step.
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from baselines.bench import run_benchmark
from baselines.config import BenchConfig, param
from baselines.results import run_metadata, write_json
from ilqg_envs.envs import ENV_SPECS, BatchedLQGameEnv, make
from ilqg_envs.scenarios import paper_linear_game


def _episode_steps(env, pool, n_steps: int, seed: int) -> float:
    """Time ``n_steps`` env.step calls (with resets at episode ends); returns seconds."""
    env.reset(seed=seed)
    k = 0
    t0 = time.perf_counter()
    for _ in range(n_steps):
        if not env.agents:
            env.reset()
        env.step(pool[k])
        k = (k + 1) % len(pool)
    return time.perf_counter() - t0


def bench_parallel_env(env_id: str, repeats: int, steps: int, budget: float) -> float:
    env = make(env_id)
    env.reset(seed=0)
    pool = []
    for k, a in enumerate(env.possible_agents):
        env.action_space(a).seed(k)
    for _ in range(64):
        pool.append({a: env.action_space(a).sample() for a in env.possible_agents})
    probe = max(5, min(steps // 20, 200))
    rate = probe / _episode_steps(env, pool, probe, seed=0)  # also the warm-up
    n = int(max(10, min(steps, rate * budget)))
    rates = [n / _episode_steps(env, pool, n, seed=r) for r in range(repeats)]
    env.close()
    return float(np.median(rates))


def bench_batched(num_envs: int, repeats: int, calls: int) -> float:
    game = paper_linear_game()
    env = BatchedLQGameEnv(game, num_envs, seed=0)
    rng = np.random.default_rng(0)
    pool = [[rng.standard_normal((num_envs, m)) for m in game.input_dims] for _ in range(game.T)]
    env.reset()
    for k in range(game.T):
        env.step(pool[k])
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(calls):
            env.step(pool[k % game.T])
        rates.append(num_envs * calls / (time.perf_counter() - t0))
    return float(np.median(rates))


#: Nonlinear worlds benchmarked batched (``make_batched``) beside their single env.
BATCHED_WORLDS = ("ilqg/IntersectionNonlinear-v0", "ilqg/LaneChange-v0")


def bench_batched_world(env_id: str, num_envs: int, repeats: int, calls: int) -> float:
    """env-steps/s of ``make_batched(env_id, num_envs)`` stepped with inputs near the reference."""
    from ilqg_envs.envs.batched_worlds import make_batched

    env = make_batched(env_id, num_envs, seed=0)
    rng = np.random.default_rng(0)
    ref = env.scenario.reference_inputs
    pool = [
        [
            ref[k, s] + 0.1 * rng.standard_normal((num_envs, s.stop - s.start))
            for s in env.game.dynamics.input_slices
        ]
        for k in range(env.T)
    ]
    env.reset()
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            env.step(pool[env.t])
        rates.append(num_envs * calls / (time.perf_counter() - t0))
    return float(np.median(rates))


def bench_dict_loop(repeats: int, steps: int) -> float:
    """Env-steps/s of a bare dict-based loop over the paper's linear dynamics (see the module docstring)."""
    game = paper_linear_game(constrained=False)
    dyn, costs = game.dynamics, game.costs
    agents = [f"agent_{i}" for i in range(game.n_players)]
    rng = np.random.default_rng(0)
    pool = [{a: rng.standard_normal(m) for a, m in zip(agents, game.input_dims)} for _ in range(64)]
    L = np.linalg.cholesky(dyn.W[0] + 1e-12 * np.eye(dyn.n_states))

    def episode_steps(n):
        x, t = dyn.mu0.copy(), 0
        t0 = time.perf_counter()
        for k in range(n):
            if t == dyn.T:
                x, t = dyn.mu0.copy(), 0
            u = pool[k % 64]
            x = (
                dyn.A[t] @ x
                + sum(dyn.B[i][t] @ u[a] for i, a in enumerate(agents))
                + L @ rng.standard_normal(dyn.n_states)
            )
            obs = {a: x.copy() for a in agents}  # noqa: F841 - what a dict env hands back
            {
                a: -(x @ costs.Q[i][t] @ x + costs.l[i][t] @ x + u[a] @ costs.R[i][t] @ u[a])  # noqa: F841
                for i, a in enumerate(agents)
            }
            t += 1
        return time.perf_counter() - t0

    episode_steps(min(steps, 200))
    return float(np.median([steps / episode_steps(steps) for _ in range(repeats)]))


@dataclass(frozen=True)
class Config(BenchConfig):
    QUICK: ClassVar[dict] = dict(repeats=2, steps=200, budget=0.3, batch_calls=40)
    DESCRIPTION: ClassVar[str] = __doc__

    repeats: int = param(5, "timed repetitions per env (the median is reported)", min=1)
    steps: int = param(20000, "env steps per repetition (fewer for slow envs)", min=1)
    budget: float = param(3.0, "seconds per repetition at most (approximately)", gt=0.0)
    batch: tuple[int, ...] = param((1024,), "num_envs of the batched env", min=1)
    batch_calls: int = param(2000, "step calls per repetition of the batched env", min=1)
    only: tuple[str, ...] | None = param(
        None, "env ids to run, 'batched', 'batched_worlds' and/or 'dict-loop' (default: all)"
    )


def main(argv=None) -> dict:
    """Parse ``argv``, measure, print; returns {label: env-steps/s or the reason it was skipped}."""
    return run_benchmark(Config, _measure, argv)


def _measure(args: Config) -> dict:

    results: dict[str, float | str] = {}
    header = (
        f"env-steps/s, median of {args.repeats} repeats ({platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, numpy {np.__version__})"
    )
    print(header)
    for env_id in ENV_SPECS:
        if args.only is not None and env_id not in args.only:
            continue
        try:
            rate = bench_parallel_env(env_id, args.repeats, args.steps, args.budget)
        except Exception as exc:  # an env that is not there yet, or lacks a dependency
            results[env_id] = f"skipped: {type(exc).__name__}: {exc}"
            print(
                f"  {env_id:34s} skipped ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})"
            )
            continue
        results[env_id] = rate
        print(f"  {env_id:34s} {rate:14,.0f}")
    if args.only is None or "batched" in args.only:
        for B in args.batch:
            rate = bench_batched(B, args.repeats, args.batch_calls)
            key = f"BatchedLQGameEnv(paper, num_envs={B})"
            results[key] = rate
            print(f"  {key:34s} {rate:14,.0f}")
    if args.only is None or "batched_worlds" in args.only:
        for env_id in BATCHED_WORLDS:
            single = results.get(env_id)
            if not isinstance(single, float):
                single = bench_parallel_env(env_id, args.repeats, args.steps, args.budget)
            for B in args.batch:
                rate = bench_batched_world(env_id, B, args.repeats, args.batch_calls)
                key = f"make_batched({env_id}, {B})"
                results[key] = rate
                print(f"  {key:34s} {rate:14,.0f}   single env {single:,.0f}: {rate / single:.0f}x")

    if args.only is None or "dict-loop" in args.only:
        rate = bench_dict_loop(args.repeats, args.steps)
        key = "dict-loop (bare Python loop, paper's game)"
        results[key] = rate
        print(f"  {key:34s} {rate:14,.0f}")
    if args.json:
        write_json(
            args.json,
            {"title": "env-steps/s", "header": header, "results": results},
            run_metadata(args),
        )
    return results


if __name__ == "__main__":
    main()
