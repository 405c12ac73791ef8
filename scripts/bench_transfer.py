"""Shim: ``python scripts/bench_transfer.py [options]`` runs :mod:`baselines.experiments.bench_transfer` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.bench_transfer", run_name="__main__", alter_sys=True)  # fmt: skip
