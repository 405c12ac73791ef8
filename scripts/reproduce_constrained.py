"""Shim: ``python scripts/reproduce_constrained.py [options]`` runs :mod:`baselines.experiments.reproduce_constrained` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.reproduce_constrained", run_name="__main__", alter_sys=True)  # fmt: skip
