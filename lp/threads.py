"""BLAS and OpenMP threads for lp's own small dense algebra.

OpenBLAS's default of one thread per core makes the small matrices of an adjustment or a
calibration (tens to a few hundred unknowns) slower and erratic on a shared machine. lp runs such
algebra inside :func:`blas_threads`, a context manager scoped to lp's call: the caller's own thread
settings are restored on exit, and no environment variable is changed.
"""
from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

__all__ = ["blas_threads"]


@contextlib.contextmanager
def blas_threads(n: int | None = 1) -> Iterator[None]:
    """Limit the BLAS and OpenMP thread pools to ``n`` threads inside the ``with`` block.

    ``n=None`` leaves them as they are (a no-op, for callers that measured a gain from threads).
    Without threadpoolctl installed this is a no-op as well. Nesting is allowed: the inner limit
    applies inside, the outer one again after it. Raises nothing of its own.
    """
    if n is None:
        yield
        return
    controller = _controller()
    if controller is None:  # pragma: no cover - threadpoolctl is a dependency of lp
        yield
        return
    with controller.limit(limits=int(n)):
        yield


_CONTROLLER = [None, -1]


def _controller():
    """threadpoolctl's view of the loaded thread pools, rebuilt only when modules were imported since
    (finding the pools takes 1-20 ms, limiting known ones 0.02 ms); None without threadpoolctl."""
    n_modules = len(sys.modules)
    if _CONTROLLER[1] != n_modules:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # pragma: no cover
            return None
        _CONTROLLER[:] = [ThreadpoolController(), len(sys.modules)]
    return _CONTROLLER[0]
