"""Helpers of the timing benchmarks: the median of repeated wall-clock runs, one printout, and a
results file in the format of ``docs/results/`` (``{"metadata": ..., "title": ..., "results": {label: value}}``,
the metadata of :func:`baselines.results.run_metadata`), read by :mod:`baselines.tables`."""

from __future__ import annotations

import platform
import time

import numpy as np

from .config import BenchConfig
from .results import run_metadata, write_json

__all__ = ["median_time", "blas_threads", "run_benchmark", "report"]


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


def blas_threads(n: int | None):
    """Context manager limiting BLAS to ``n`` threads (None or 0: leave as is).

    The core's matrices are tiny: BLAS threads buy nothing and, on a busy 2-core machine, their
    spin-waits cost up to 10x.  The benchmarks run single-threaded by default and say so.
    """
    from contextlib import nullcontext

    if not n:
        return nullcontext()
    from threadpoolctl import threadpool_limits

    return threadpool_limits(int(n))


def run_benchmark(config_cls: type[BenchConfig], measure, argv=None) -> dict:
    """Parse ``argv`` into ``config_cls`` (``--repeats``, ``--json``, ``--blas-threads``, ...), then
    ``measure(config)`` with BLAS limited as asked."""
    cfg = config_cls.from_argv(argv)
    with blas_threads(cfg.blas_threads):
        return measure(cfg)


def report(title: str, results: dict, config: BenchConfig) -> dict:
    """Print ``results`` ({label: value}) under a header naming the versions; write ``config.json``
    (when set) with the run's metadata."""
    from ilqg_envs import __version__

    threads = "library default" if not config.blas_threads else str(config.blas_threads)
    header = (
        f"ilqg-envs {__version__} {title}, median of {config.repeats} runs, Python {platform.python_version()}, "
        f"numpy {np.__version__}, BLAS threads: {threads}"
    )
    print(header)
    width = max(map(len, results))
    for k, v in results.items():
        print(
            f"  {k:<{width}}  {v:12.3f}" if isinstance(v, (int, float)) else f"  {k:<{width}}  {v}"
        )
    if config.json:
        write_json(
            config.json,
            {"title": title, "header": header, "results": results},
            run_metadata(config, seeds=None),
        )
    return results
