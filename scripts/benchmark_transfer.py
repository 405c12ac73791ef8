"""Shim: ``python scripts/benchmark_transfer.py [options]`` runs :mod:`baselines.experiments.benchmark_transfer` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.benchmark_transfer", run_name="__main__", alter_sys=True)  # fmt: skip
