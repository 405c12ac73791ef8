"""Shim: ``python scripts/irl_benchmark.py [options]`` runs :mod:`baselines.experiments.irl_benchmark` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.irl_benchmark", run_name="__main__", alter_sys=True)  # fmt: skip
