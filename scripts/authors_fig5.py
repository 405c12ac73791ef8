"""Shim: ``python scripts/authors_fig5.py [options]`` runs :mod:`baselines.experiments.authors_fig5` (see its docstring)."""

import runpy

runpy.run_module("baselines.experiments.authors_fig5", run_name="__main__", alter_sys=True)  # fmt: skip
