"""Shim: ``python scripts/reproduce_robots.py [options]`` runs :mod:`baselines.experiments.reproduce_robots` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.reproduce_robots", run_name="__main__", alter_sys=True)  # fmt: skip
