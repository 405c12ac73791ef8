"""Shim: ``python scripts/reproduce_intersection.py [options]`` runs :mod:`baselines.experiments.reproduce_intersection` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.reproduce_intersection", run_name="__main__", alter_sys=True)  # fmt: skip
