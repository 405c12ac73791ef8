"""Shim: ``python scripts/bench_core.py [options]`` runs :mod:`baselines.experiments.bench_core` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.bench_core", run_name="__main__", alter_sys=True)  # fmt: skip
