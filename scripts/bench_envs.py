"""Shim: ``python scripts/bench_envs.py [options]`` runs :mod:`baselines.experiments.bench_envs` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.bench_envs", run_name="__main__", alter_sys=True)  # fmt: skip
