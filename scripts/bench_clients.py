"""Shim: ``python scripts/bench_clients.py [options]`` runs :mod:`baselines.experiments.bench_clients` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.bench_clients", run_name="__main__", alter_sys=True)  # fmt: skip
