"""Save one rgb_array frame of every registered env (for the README), after a seeded episode prefix.

    python scripts/render_envs.py [--out docs/images] [--steps 15] [--quick]

The linear-Gaussian envs and the robots are driven by their feedback Nash strategy (the
robots on each of the four surfaces), the other envs by zero actions; an env that fails to
import or construct is skipped with the reason.  Files: ``<out>/<env name>.png``.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from ilqg_envs.core.nash import solve_nash
from ilqg_envs.envs import ENV_SPECS, UnicycleRobotsEnv, make
from ilqg_envs.scenarios.unicycle import SURFACES


def _drive(env, steps: int, policy=None, seed: int = 0):
    env.reset(seed=seed)
    for _ in range(steps):
        if not env.agents:
            break
        if policy is None:
            acts = {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents}
        else:
            acts = policy(env)
        env.step(acts)
    return env.render()


def _nash_policy(env):
    game = env.game.replace(constraints=None) if env.game.is_constrained else env.game
    strategy = solve_nash(game).strategy

    def policy(e):
        us = strategy.act(e.t, e.trajectory()[0][-1])
        return {a: u for a, u in zip(e.possible_agents, us)}
    return policy


def _robot_policy(env):
    strategy = solve_nash(env.scenario.game).strategy

    def policy(e):
        u = e.scenario.absolute_inputs(strategy, e.t, e.trajectory()[0][-1])
        return {a: u[2 * i: 2 * i + 2] for i, a in enumerate(e.possible_agents)}
    return policy


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/images", help="output directory")
    ap.add_argument("--steps", type=int, default=15, help="steps before the frame is taken")
    ap.add_argument("--quick", action="store_true", help="3 steps, linear and robot envs only")
    args = ap.parse_args(argv)
    import matplotlib.image as mpimg

    os.makedirs(args.out, exist_ok=True)
    steps = 3 if args.quick else args.steps
    saved = {}
    for env_id in ENV_SPECS:
        if args.quick and "Intersection" in env_id:
            continue
        name = env_id.split("/")[-1].replace("-", "_").lower()
        try:
            if env_id == "ilqg/UnicycleRobots-v0":
                for surface in SURFACES:
                    env = UnicycleRobotsEnv(surface, render_mode="rgb_array")
                    frame = _drive(env, steps, _robot_policy(env))
                    saved[f"{name}_{surface}"] = frame
                continue
            env = make(env_id, render_mode="rgb_array")
            policy = _nash_policy(env) if env_id in ("ilqg/LinearGaussian-v0", "ilqg/RandomLQGame-v0") else None
            saved[name] = _drive(env, steps, policy)
            env.close()
        except Exception as exc:  # a missing optional env
            print(f"  {env_id}: skipped ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})")
    for key, frame in saved.items():
        path = os.path.join(args.out, f"{key}.png")
        mpimg.imsave(path, frame)
        print(f"  {path}  {frame.shape}")
    return {k: os.path.join(args.out, f"{k}.png") for k in saved}


if __name__ == "__main__":
    main()
