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


def blas_threads(n: int | None):
    """Context manager limiting BLAS to ``n`` threads (None: leave as is).

    The core's matrices are tiny: BLAS threads buy nothing and, on a busy 2-core machine, their
    spin-waits cost up to 10x.  The benchmarks run single-threaded by default and say so.
    """
    from contextlib import nullcontext

    if n is None:
        return nullcontext()
    from threadpoolctl import threadpool_limits

    return threadpool_limits(int(n))


def add_blas_argument(parser) -> None:
    parser.add_argument("--blas-threads", type=int, default=1,
                        help="BLAS threads during the measurements (default 1; 0 leaves the library default)")


def run_benchmark(description: str, measure, argv=None, repeats: int = 30) -> dict:
    """The common command line of the timing benchmarks (--repeats, --json, --blas-threads), then
    ``measure(args)`` with BLAS limited as asked."""
    import argparse

    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--repeats", type=int, default=repeats, help="timed repetitions per measurement")
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")
    add_blas_argument(ap)
    args = ap.parse_args(argv)
    with blas_threads(args.blas_threads or None):
        return measure(args)


def report(title: str, results: dict, repeats: int, json_path=None, blas: int | None = None) -> dict:
    """Print ``results`` ({label: value}) under a header naming the versions; optionally write JSON."""
    from ilqg_envs import __version__

    threads = "library default" if not blas else str(blas)
    print(f"ilqg-envs {__version__} {title}, median of {repeats} runs, Python {platform.python_version()}, "
          f"numpy {np.__version__}, BLAS threads: {threads}")
    width = max(map(len, results))
    for k, v in results.items():
        print(f"  {k:<{width}}  {v:12.3f}")
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(results, fh, indent=2)
    return results
