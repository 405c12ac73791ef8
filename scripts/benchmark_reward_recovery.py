"""Shim: ``python scripts/benchmark_reward_recovery.py [options]`` runs :mod:`baselines.experiments.benchmark_reward_recovery` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.benchmark_reward_recovery", run_name="__main__", alter_sys=True)  # fmt: skip
