"""Shim: ``python scripts/reproduce_example1.py [options]`` runs :mod:`baselines.experiments.reproduce_example1` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.reproduce_example1", run_name="__main__", alter_sys=True)  # fmt: skip
