"""Env-steps/s of every registered env, bare, through TorchRL's PettingZooWrapper, and TorchRL-native.

    python -m baselines.experiments.bench_clients [--repeats 5] [--steps 200] [--num-envs 1024]
        [--env ID ...] [--quick] [--json docs/results/bench/bench_clients.json]

For each env (default arguments): the bare ParallelEnv stepped with fixed mid-range actions
(resetting at the episode end); ``PettingZooWrapper(env=..., use_mask=False)`` stepped with
``rollout(steps, break_when_any_done=False)`` (fixed zero actions from the action spec, automatic
resets included); and, for every env with a batched version, ``ilqg_envs.make_torchrl(env_id,
num_envs)`` stepped the same way (``steps`` batched steps of ``num_envs`` copies).  One env-step
advances every agent of one copy once.  Each figure is the median over ``--repeats`` timed runs
of ``--steps`` steps, after one warm-up run, the wrapper's and the native env's runs interleaved;
the ratios are medians over medians: TorchRL's over the bare env's, and the native env's over
TorchRL's (the speed-up a TorchRL user gets from ``make_torchrl``).  An env that fails to
construct or to wrap is skipped, with the reason; without TorchRL (``pip install
'ilqg-envs[clients]'``) nothing is measured and the results say so.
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
from ilqg_envs.envs.batched_worlds import BATCHED_KINDS
from ilqg_envs.envs.registry import ENV_SPECS, make

_USAGE = __doc__


def _bare_run(env, steps: int) -> float:
    actions = {
        a: ((env.action_space(a).low + env.action_space(a).high) / 2).astype(np.float32)
        for a in env.possible_agents
    }
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            env.reset()
        env.step(actions)
    return time.perf_counter() - t0


def _torchrl_run(wrapped, steps: int) -> float:
    def policy(td):
        td.set(wrapped.action_key, wrapped.full_action_spec[wrapped.action_key].zero())
        return td

    t0 = time.perf_counter()
    wrapped.rollout(steps, policy=policy, break_when_any_done=False)
    return time.perf_counter() - t0


def make_torchrl(env_id: str, num_envs: int):
    """``ilqg_envs.make_torchrl`` (imported here: it imports torchrl, which is optional)."""
    from ilqg_envs.wrappers.torchrl_env import make_torchrl

    return make_torchrl(env_id, num_envs, seed=0)


def measure_env(
    env_id: str, steps: int, repeats: int, num_envs: int = 0
) -> tuple[float, float, float | None]:
    """(bare, TorchRL's PettingZooWrapper, TorchRL-native with ``num_envs`` copies) env-steps/s of
    ``env_id``, medians of ``repeats`` runs; the native figure is None without a batched version
    (or with ``num_envs=0``)."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    bare = make(env_id)
    wrapped = PettingZooWrapper(env=make(env_id), use_mask=False, seed=0)
    native = make_torchrl(env_id, num_envs) if num_envs and env_id in BATCHED_KINDS else None
    try:
        _bare_run(bare, steps)
        tb = [_bare_run(bare, steps) for _ in range(repeats)]
        runs = [(wrapped, [])] + ([(native, [])] if native is not None else [])
        for env, _ in runs:
            _torchrl_run(env, steps)
        for _ in range(repeats):
            for env, times in runs:
                times.append(_torchrl_run(env, steps))
    finally:
        bare.close()
        wrapped.close()
    tw = runs[0][1]
    tn = steps * num_envs / float(np.median(runs[1][1])) if native is not None else None
    return steps / float(np.median(tb)), steps / float(np.median(tw)), tn


def measure(env_ids, steps: int, repeats: int, num_envs: int = 0) -> dict:
    """{env id: (bare, TorchRL, TorchRL-native) env-steps/s}, medians of ``repeats`` runs."""
    return {env_id: measure_env(env_id, steps, repeats, num_envs) for env_id in env_ids}


@dataclass(frozen=True)
class Config(BenchConfig):
    QUICK: ClassVar[dict] = dict(repeats=2, steps=50)
    DESCRIPTION: ClassVar[str] = _USAGE

    repeats: int = param(5, "timed runs per figure (the median is reported)", min=1)
    steps: int = param(200, "env-steps per timed run", min=1)
    num_envs: int = param(
        1024, "copies of the TorchRL-native batched env (make_torchrl); 0: not measured", min=0
    )
    env: tuple[str, ...] | None = param(
        None, "env ids (default: every registered env)", choices=tuple(ENV_SPECS)
    )


def main(argv=None) -> dict:
    """Parse ``argv``, measure, print; returns {label: env-steps/s, ratio, or the reason it was skipped}."""
    return run_benchmark(Config, _measure, argv)


def _measure(cfg: Config) -> dict:
    results: dict[str, float | str] = {}
    try:
        import torch
        import torchrl
    except ImportError as exc:
        header = "env-steps/s through TorchRL: not measured (TorchRL is not installed)"
        results["torchrl"] = (
            f"skipped: {type(exc).__name__}: {exc} (pip install 'ilqg-envs[clients]')"
        )
        print(f"{header}: {results['torchrl']}")
    else:
        ids = list(ENV_SPECS) if cfg.env is None else list(cfg.env)
        B = cfg.num_envs
        header = (
            f"env-steps/s, median of {cfg.repeats} runs of {cfg.steps} steps, bare env, TorchRL "
            f"{torchrl.__version__} PettingZooWrapper and TorchRL-native make_torchrl with B = {B} "
            f"copies ({platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"numpy {np.__version__}, torch {torch.__version__})"
        )
        print(header)
        width = max(map(len, ids))
        print(
            f"  {'env':<{width}}  {'bare':>10}  {'TorchRL':>10}  {'/ bare':>6}  "
            f"{f'native B={B}':>12}  {'native / TorchRL':>16}"
        )
        for env_id in ids:
            try:
                b, w, n = measure_env(env_id, cfg.steps, cfg.repeats, B)
            except Exception as exc:  # an env that lacks a dependency, or that TorchRL cannot wrap
                results[env_id] = f"skipped: {type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
                print(f"  {env_id:<{width}}  skipped ({results[env_id][9:]})")
                continue
            results[f"{env_id} bare"] = b
            results[f"{env_id} TorchRL"] = w
            results[f"{env_id} TorchRL / bare"] = w / b
            native = ("", "")
            if n is not None:
                results[f"{env_id} TorchRL-native B={B}"] = n
                results[f"{env_id} TorchRL-native / TorchRL"] = n / w
                native = (f"{n:12.0f}", f"{n / w:16.1f}")
            print(
                f"  {env_id:<{width}}  {b:10.0f}  {w:10.0f}  {w / b:6.2f}  "
                f"{native[0]:>12}  {native[1]:>16}"
            )
    if cfg.json:
        write_json(
            cfg.json,
            {
                "title": "env-steps/s through TorchRL's PettingZooWrapper and TorchRL-native",
                "header": header,
                "results": results,
            },
            run_metadata(cfg),
        )
    return results


if __name__ == "__main__":
    main()
