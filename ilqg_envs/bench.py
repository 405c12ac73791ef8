"""Helpers of the benchmark scripts: the median of repeated wall-clock runs, and one printout."""

from __future__ import annotations

import json
import platform
import time

import numpy as np


def median_time(fn, repeats: int, warmup: int = 3) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeats`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def report(title: str, results: dict, repeats: int, json_path=None) -> dict:
    """Print ``results`` ({label: value}) under a header naming the versions; optionally write JSON."""
    from . import __version__

    print(f"ilqg-envs {__version__} {title}, median of {repeats} runs, Python {platform.python_version()}, numpy {np.__version__}")
    width = max(map(len, results))
    for k, v in results.items():
        print(f"  {k:<{width}}  {v:12.3f}")
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(results, fh, indent=2)
    return results
