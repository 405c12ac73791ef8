"""Pages of the documentation site generated at build time (run by the mkdocs-gen-files plugin).

* ``envs/<name>.md`` for every registered env, from the registry and a live instance: id, what it
  models (the entry point's docstring), agents, spaces, reward, info keys (read off a real
  ``reset`` and ``step``), default arguments, and an animated GIF of an equilibrium episode
  rendered headless (``envs/<name>.gif``);
* ``envs/index.md``: the table of envs;
* ``api/<module>.md`` for every public module of the library (mkdocstrings renders the
  docstrings), and ``api/index.md``.

Nothing here is typed by hand: a new env or module gets its page by being registered or added.
Environment variable ``ILQG_DOCS_NO_GIFS=1`` skips the GIFs (fast local previews).
"""

from __future__ import annotations

import inspect
import io
import os
import pkgutil

import mkdocs_gen_files
import numpy as np

import ilqg_envs
from ilqg_envs.envs.registry import ENV_SPECS, make

ENV_MODULES = {spec.module for spec in ENV_SPECS.values()}
GIF_FRAMES_MAX = 60
GIF_WIDTH = 320


def page_name(env_id: str) -> str:
    return ENV_SPECS[env_id].name


def _defaults(fn) -> list[tuple[str, str]]:
    target = fn.__init__ if inspect.isclass(fn) else fn
    rows = []
    for name, p in inspect.signature(target).parameters.items():
        if name == "self" or p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
            continue
        rows.append((name, "required" if p.default is p.empty else repr(p.default)))
    return rows


def _describe_space(space) -> str:
    low, high = np.asarray(space.low), np.asarray(space.high)
    lo = f"{low.min():.4g}" if np.all(np.isfinite(low)) else "-inf"
    hi = f"{high.max():.4g}" if np.all(np.isfinite(high)) else "inf"
    bounded = "bounded" if np.all(np.isfinite(low)) and np.all(np.isfinite(high)) else "unbounded"
    return f"`Box{tuple(space.shape)}`, {space.dtype}, {bounded} (smallest low {lo}, largest high {hi})"


def _describe_value(v) -> str:
    a = np.asarray(v)
    if a.ndim == 0:
        return f"{type(v).__name__}" if not isinstance(v, np.generic) else str(a.dtype)
    return f"array {a.shape} {a.dtype}"


def _equilibrium_episode(env_id: str, seed: int = 0):
    """Frames of one episode under the env's LQ equilibrium strategy (game coordinates)."""
    from ilqg_envs.wrappers.policies import StrategyPolicy, game_view

    env = make(env_id, render_mode="rgb_array")
    obs, _ = env.reset(seed=seed)
    policy = StrategyPolicy(game_view(env))
    frames = [env.render()]
    while env.agents:
        obs, *_ = env.step(policy.act(obs))
        frames.append(env.render())
    env.close()
    return frames


def _gif(frames) -> bytes:
    from PIL import Image

    step = max(1, len(frames) // GIF_FRAMES_MAX)
    images = []
    for f in frames[::step] + ([frames[-1]] if (len(frames) - 1) % step else []):
        im = Image.fromarray(np.asarray(f, dtype=np.uint8))
        h = round(im.height * GIF_WIDTH / im.width)
        images.append(im.resize((GIF_WIDTH, h)).convert("P", palette=Image.ADAPTIVE, colors=64))
    buf = io.BytesIO()
    images[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=120,
        loop=0,
        optimize=True,
    )
    return buf.getvalue()


def env_page(env_id: str) -> str:
    spec = ENV_SPECS[env_id]
    fn, kwargs, description = spec.load(), dict(spec.kwargs), spec.description
    env = make(env_id)
    obs, infos0 = env.reset(seed=0)
    agents = list(env.possible_agents)
    a0 = agents[0]
    actions = {a: env.action_space(a).sample() * 0 for a in env.agents}
    _, rew, term, trunc, infos1 = env.step(actions)
    game = getattr(env.unwrapped, "game", None)
    name = page_name(env_id)
    doc = inspect.getdoc(fn) or ""
    lines = [f"# `{env_id}`", "", description + ".", ""]
    if not os.environ.get("ILQG_DOCS_NO_GIFS"):
        lines += [
            f"![An equilibrium episode of {env_id}]({name}.gif){{ .env-gif }}",
            "",
            "*One episode under the LQ game's equilibrium strategy (seed 0), rendered headless.*",
            "",
        ]
    lines += [
        "```python",
        "import ilqg_envs",
        "",
        f'env = ilqg_envs.make("{env_id}")',
        "observations, infos = env.reset(seed=0)",
        "```",
        "",
    ]
    lines += [
        "## At a glance",
        "",
        "| | |",
        "| --- | --- |",
        f"| id | `{env_id}` |",
        f"| entry point | `{spec.entry_point.replace(':', '.')}` |",
        f"| PettingZoo name and module | `{spec.name}`, `{spec.module}` "
        "(`env()`, `parallel_env()`, `raw_env`) |",
        f"| agents | {', '.join(f'`{a}`' for a in agents)} |",
    ]
    if game is not None:
        lines += [
            f"| game | N = {game.n_players} players, n = {game.n_states} states, T = {game.T} steps, "
            f"inputs m = {list(game.dynamics.input_dims)}, "
            f"{'with' if game.is_constrained else 'no'} shared constraints |"
        ]
    for a in agents[:1]:
        lines += [
            f"| observation space (`{a}`) | {_describe_space(env.observation_space(a))} |",
            f"| action space (`{a}`) | {_describe_space(env.action_space(a))} |",
        ]
    lines += ["| reward | minus the agent's stage cost (no 1/2 factors); see below |", ""]
    lines += [
        "## Info keys",
        "",
        "Read off a real `reset(seed=0)` and one `step` with zero actions.",
        "",
        "| key | at reset | at step |",
        "| --- | --- | --- |",
    ]
    keys = list(dict.fromkeys(list(infos0.get(a0, {})) + list(infos1.get(a0, {}))))
    for k in keys:
        r = _describe_value(infos0[a0][k]) if k in infos0.get(a0, {}) else "absent"
        s = _describe_value(infos1[a0][k]) if k in infos1.get(a0, {}) else "absent"
        lines.append(f"| `{k}` | {r} | {s} |")
    lines += [
        "",
        "## Arguments and defaults",
        "",
        f"Registered kwargs: `{kwargs or {}}`. Signature of the entry point:",
        "",
        "| argument | default |",
        "| --- | --- |",
    ]
    lines += [f"| `{n}` | `{d}` |" for n, d in _defaults(fn)]
    lines += ["", "## Documentation of the entry point", "", doc, ""]
    env.close()
    return "\n".join(lines)


def public_modules() -> list[str]:
    mods = []
    for m in pkgutil.walk_packages(ilqg_envs.__path__, "ilqg_envs."):
        if any(part.startswith("_") for part in m.name.split(".")[1:]):
            continue
        if m.name in ENV_MODULES:  # three-line modules of PettingZoo's layout: on the env pages
            continue
        mods.append(m.name)
    return sorted(mods)


def main() -> None:
    rows = []
    for env_id, spec in ENV_SPECS.items():
        description = spec.description
        name = page_name(env_id)
        with mkdocs_gen_files.open(f"envs/{name}.md", "w") as fh:
            fh.write(env_page(env_id))
        if not os.environ.get("ILQG_DOCS_NO_GIFS"):
            with mkdocs_gen_files.open(f"envs/{name}.gif", "wb") as fh:
                fh.write(_gif(_equilibrium_episode(env_id)))
        rows.append(f"| [`{env_id}`]({name}.md) | {description} |")
    with mkdocs_gen_files.open("envs/index.md", "w") as fh:
        fh.write(
            "\n".join(
                [
                    "# Environments",
                    "",
                    "Every env is a PettingZoo `ParallelEnv` made with `ilqg_envs.make(env_id)`; "
                    "one page per env, generated from the registry and a live instance.",
                    "",
                    "| id | what it models |",
                    "| --- | --- |",
                    *rows,
                    "",
                ]
            )
        )
    mods = ["ilqg_envs"] + public_modules()
    for mod in mods:
        with mkdocs_gen_files.open(f"api/{mod}.md", "w") as fh:
            fh.write(f"# `{mod}`\n\n::: {mod}\n")
    with mkdocs_gen_files.open("api/index.md", "w") as fh:
        fh.write(
            "\n".join(
                [
                    "# API reference",
                    "",
                    "Generated from the docstrings (shapes, units and the paper's equation numbers "
                    "are given there). The top-level package `ilqg_envs` re-exports the core API.",
                    "",
                    *[f"* [`{m}`]({m}.md)" for m in mods],
                    "",
                ]
            )
        )


main()
