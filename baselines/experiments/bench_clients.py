"""Env-steps/s of every registered env, bare and through TorchRL's PettingZooWrapper.

    python -m baselines.experiments.bench_clients [--repeats 5] [--steps 200] [--env ID ...]

For each env (default arguments): the bare ParallelEnv stepped with fixed mid-range actions
(resetting at the episode end), and ``PettingZooWrapper(env=..., use_mask=False)`` stepped with
``rollout(steps, break_when_any_done=False)`` (fixed zero-mean actions from the action spec,
automatic resets included).  One env-step advances every agent once.  Each figure is the
median over ``--repeats`` timed runs of ``--steps`` steps, after one warm-up run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ilqg_envs.envs.registry import ENV_SPECS, make


def _bare_run(env, steps: int) -> float:
    actions = {a: ((env.action_space(a).low + env.action_space(a).high) / 2).astype(np.float32)
               for a in env.possible_agents}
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


def measure(env_ids, steps: int, repeats: int) -> dict:
    """{env id: (bare steps/s, TorchRL steps/s)}, medians of ``repeats`` runs."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    out = {}
    for env_id in env_ids:
        bare = make(env_id)
        wrapped = PettingZooWrapper(env=make(env_id), use_mask=False, seed=0)
        _bare_run(bare, steps)
        _torchrl_run(wrapped, steps)
        tb = [_bare_run(bare, steps) for _ in range(repeats)]
        tw = [_torchrl_run(wrapped, steps) for _ in range(repeats)]
        out[env_id] = (steps / float(np.median(tb)), steps / float(np.median(tw)))
        bare.close()
        wrapped.close()
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per figure (median)")
    ap.add_argument("--steps", type=int, default=200, help="env-steps per timed run")
    ap.add_argument("--env", nargs="*", default=None, help="env ids (default: every registered env)")
    args = ap.parse_args(argv)
    ids = args.env or list(ENV_SPECS)
    res = measure(ids, args.steps, args.repeats)
    import torchrl

    print(f"env-steps/s, median of {args.repeats} runs of {args.steps} steps (torchrl {torchrl.__version__})")
    width = max(map(len, res))
    print(f"  {'env':<{width}}  {'bare':>10}  {'TorchRL':>10}  {'ratio':>6}")
    for env_id, (b, w) in res.items():
        print(f"  {env_id:<{width}}  {b:10.0f}  {w:10.0f}  {w / b:6.2f}")
    return res


if __name__ == "__main__":
    main()
