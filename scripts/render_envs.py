"""Shim: ``python scripts/render_envs.py [options]`` runs :mod:`baselines.experiments.render_envs` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.render_envs", run_name="__main__", alter_sys=True)  # fmt: skip
