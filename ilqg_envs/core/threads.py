"""One BLAS thread for the core's solvers, whose dense operations are all small.

The matrices the core works on are a few dozen rows at most (stage matrices, Phi_t, the PSD cones of
the identifier's conic problems), so BLAS threads buy nothing; on a machine whose cores are busy
with other processes, OpenBLAS's threads wait for a core at every call and a call costs many times
its work (measured: a 150 x 150 ``numpy.linalg.solve`` took ~0.2 ms on one thread and ~260 ms
with two threads at load 5 on 2 cores; ``identify`` on the constrained intersection took 2.9 s
against 1.8 s).  :func:`single_blas_thread` limits every loaded BLAS library to one thread for the
duration of a ``with`` block and restores the previous setting afterwards; results do not depend
on it (checked bitwise on that identification).  The limit is process-wide while the block runs,
so other Python threads calling BLAS at the same time run single-threaded too.
"""

from __future__ import annotations

import functools
import sys

__all__ = ["single_blas_thread", "with_single_blas_thread"]

_CONTROLLER = None
_MODULES_SCANNED = -1  # len(sys.modules) when the controller was built


def single_blas_thread(refresh: bool = False):
    """Context manager: BLAS limited to one thread inside (threadpoolctl).

    The controller scans the loaded libraries (1-10 ms), so it is built once and reused; it only
    knows the libraries loaded when it was built, so callers that may have loaded new ones (the
    conic solvers' BLAS, loaded with cvxpy) pass ``refresh=True`` to rebuild it, which happens
    when modules were imported since the last scan (a BLAS library comes with an extension
    module; one loaded otherwise would only keep its own thread setting).
    """
    global _CONTROLLER, _MODULES_SCANNED
    from threadpoolctl import ThreadpoolController

    if _CONTROLLER is None or (refresh and len(sys.modules) != _MODULES_SCANNED):
        _CONTROLLER = ThreadpoolController()
        _MODULES_SCANNED = len(sys.modules)
    return _CONTROLLER.limit(limits=1, user_api="blas")


def with_single_blas_thread(fn):
    """Decorator: run ``fn`` inside :func:`single_blas_thread` (signature and docstring kept)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with single_blas_thread():
            return fn(*args, **kwargs)

    return wrapper
