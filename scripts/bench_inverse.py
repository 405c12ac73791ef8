"""Shim: ``python scripts/bench_inverse.py [options]`` runs :mod:`baselines.experiments.bench_inverse` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.bench_inverse", run_name="__main__", alter_sys=True)  # fmt: skip
