"""Shim: ``python scripts/rl_search.py [options]`` runs :mod:`baselines.experiments.rl_search` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.rl_search", run_name="__main__", alter_sys=True)  # fmt: skip
