"""Save one rgb_array frame of every registered env (for the README), after a seeded episode prefix.

    python -m baselines.experiments.render_envs [--out docs/images] [--steps 15] [--quick]

The linear-Gaussian envs and the robots are driven by their feedback Nash strategy (the
robots on each of the four surfaces), the other envs by zero actions; an env that fails to
import or construct is skipped with the reason.  Files: ``<out>/<env name>.png``.  The linear
games have no picture of their own (their ``rgb_array`` frame is a bare line chart), so theirs is
a labelled matplotlib chart of the same episode: each state coordinate against time, with the
equilibrium's mean and one-sigma band over the whole horizon behind it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from baselines.config import ExperimentConfig, param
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
        return {a: u[2 * i : 2 * i + 2] for i, a in enumerate(e.possible_agents)}

    return policy


LINEAR = {
    "ilqg/LinearGaussian-v0": "the paper's 3-player linear-Gaussian game (Sec. IV.A)",
    "ilqg/RandomLQGame-v0": "a random LQ game",
}


def linear_episode_figure(env, env_id: str, path, seed: int):
    """The episode so far (states x_0..x_t of ``env``) against time, over the equilibrium's mean and
    one-sigma band for t = 0..T; axes, legend and title."""
    from baselines.plotting import pyplot, save_figure
    from ilqg_envs.core.evaluate import propagate

    plt = pyplot()
    game = env.game.replace(constraints=None) if env.game.is_constrained else env.game
    mu, _, S = propagate(game, solve_nash(game).strategy)
    sd = np.sqrt(np.clip(np.diagonal(S, axis1=1, axis2=2), 0, None))
    X = env.trajectory()[0]
    fig, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    t_all = np.arange(mu.shape[0])
    for k in range(mu.shape[1]):
        c = f"C{k % 10}"
        ax.fill_between(t_all, mu[:, k] - sd[:, k], mu[:, k] + sd[:, k], color=c, alpha=0.12)
        ax.plot(t_all, mu[:, k], color=c, lw=1, ls="--")
        ax.plot(
            np.arange(len(X)),
            X[:, k],
            color=c,
            lw=2,
            marker="o",
            ms=3,
            label=f"state $x^{{{k + 1}}}$",
        )
    ax.plot([], [], color="0.4", ls="--", lw=1, label="equilibrium mean $\\pm$ 1 s.d.")
    ax.axvline(len(X) - 1, color="0.6", lw=1, ls=":")
    ax.set_xlim(0, mu.shape[0] - 1)
    ax.set_xlabel("time step t")
    ax.set_ylabel("state")
    ax.set_title(
        f"{env_id}: {LINEAR[env_id]}\none seeded episode (seed {seed}) under the feedback Nash policy"
        f"{' (constraints dropped)' if env.game.is_constrained else ''}, first {len(X) - 1} steps",
        fontsize=9,
    )
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


@dataclass(frozen=True)
class Config(ExperimentConfig):
    QUICK: ClassVar[dict] = dict(steps=3)
    DESCRIPTION: ClassVar[str] = __doc__

    out: str = param("docs/images", "output folder")
    steps: int = param(15, "steps before the frame is taken", min=0)


def main(argv=None) -> dict:
    """Parse ``argv`` and write one picture per env (``--quick``: 3 steps, linear and robot envs only)."""
    args = Config.from_argv(argv)
    import matplotlib.image as mpimg

    os.makedirs(args.out, exist_ok=True)
    steps = args.steps
    saved, figures = {}, {}
    for env_id in ENV_SPECS:
        if args.quick and "Intersection" in env_id:
            continue
        name = env_id.split("/")[-1].replace("-", "_").lower()
        try:
            if env_id == "ilqg/UnicycleRobots-v0":
                for surface in SURFACES:
                    env = UnicycleRobotsEnv(surface, render_mode="rgb_array")
                    frame = _drive(env, steps, _robot_policy(env), seed=args.seed)
                    saved[f"{name}_{surface}"] = frame
                continue
            env = make(env_id, render_mode="rgb_array")
            if env_id in LINEAR:
                _drive(env, steps, _nash_policy(env), seed=args.seed)
                figures[name] = linear_episode_figure(
                    env, env_id, os.path.join(args.out, f"{name}.png"), args.seed
                )
                print(f"  {figures[name]}")
            else:
                saved[name] = _drive(env, steps, None, seed=args.seed)
            env.close()
        except Exception as exc:  # a missing optional env
            print(f"  {env_id}: skipped ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})")
    for key, frame in saved.items():
        path = os.path.join(args.out, f"{key}.png")
        mpimg.imsave(path, frame)
        print(f"  {path}  {frame.shape}")
    return {
        **{k: os.path.join(args.out, f"{k}.png") for k in saved},
        **{k: str(v) for k, v in figures.items()},
    }


if __name__ == "__main__":
    main()
