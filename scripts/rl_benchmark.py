"""Shim: ``python scripts/rl_benchmark.py [options]`` runs :mod:`baselines.experiments.rl_benchmark` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.rl_benchmark", run_name="__main__", alter_sys=True)  # fmt: skip
