"""Shim: ``python scripts/rl_transfer.py [options]`` runs :mod:`baselines.experiments.rl_transfer` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.rl_transfer", run_name="__main__", alter_sys=True)  # fmt: skip
