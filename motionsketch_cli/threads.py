"""BLAS threads during a solve: one, by default.

A solve's dense matrices are small -- the Chebyshev Newton matrix has at most NODES_CAP = 64
nodes times n states of unknowns (a few hundred), the landing's the same, the differences'
banded ones are narrow -- and at those sizes OpenBLAS's second thread costs more than it
brings: it has to be woken for each call and contends with the interpreter for the same two
cores.  Measured on this project's machine (2 cores, OpenBLAS 0.3.30/0.3.31), panda_obstacle's
322-unknown LU took 0.92 ms on one thread and 4.8 ms on average on two inside a solve (a
median of 1.2 ms: the rest are stalls), and the whole solve went 46 -> 33 ms; the
unicycle's landing, whose three-column triangular solve OpenBLAS splits, stalled up to 5.5
ms.  So :func:`pipeline.solve` (:mod:`pipeline`) runs with BLAS limited to ``MSKETCH_BLAS_THREADS``
threads (default 1; 0 leaves BLAS as it is), through threadpoolctl, for numpy's and scipy's
OpenBLAS alike.

The limit is process-wide (BLAS has no per-thread setting), and set on the main thread
only: OpenBLAS does not raise its thread count again from another thread (set back to 2
there it stays at 1), so a solve on another thread leaves BLAS as it is rather than lower
it for good (a sweep's worker processes have one BLAS thread from their environment:
:data:`sweep.worker.WORKER_ENVIRON`).  Nested uses share one limit.
"""

from __future__ import annotations

import functools
import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

#: Environment variable: BLAS threads during a solve (0: leave BLAS as it is).
THREADS_ENV = "MSKETCH_BLAS_THREADS"
#: Environment variable: threads a robot's native barrier splits its points among (default:
#: the cores, at most 2; a sweep's workers and a benchmark's parallel cases set 1).
NATIVE_THREADS_ENV = "MSKETCH_NATIVE_THREADS"
#: The most threads a native call is split among by default.
NATIVE_THREADS_MAX = 2

_F = TypeVar("_F", bound=Callable[..., Any])
_held: list[Any] = []  # the active limit (threadpoolctl's) while a solve runs
_depth = [0]


def blas_threads() -> int:
    """The BLAS threads a solve runs with (``MSKETCH_BLAS_THREADS``, default 1; 0: as is)."""
    text = os.environ.get(THREADS_ENV, "1").strip()
    try:
        return max(0, int(text))
    except ValueError:
        return 1


def native_threads() -> int:
    """The threads a native barrier's call is split among (``MSKETCH_NATIVE_THREADS``;
    default the process's cores, at most :data:`NATIVE_THREADS_MAX`): the C code's points
    are independent, and ctypes lets go of the interpreter while it runs."""
    text = os.environ.get(NATIVE_THREADS_ENV, "").strip()
    try:
        return max(1, int(text))
    except ValueError:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
        return max(1, min(NATIVE_THREADS_MAX, cores))


@functools.cache
def _controller() -> Any:
    """threadpoolctl's view of the loaded BLAS libraries (4 ms to build: once a process),
    numpy's and scipy's loaded first."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@contextmanager
def limited_blas() -> Iterator[None]:
    """BLAS limited to :func:`blas_threads` threads inside, on the main thread (elsewhere
    as it is); nested uses share one limit, the outermost restores (15 us in and out)."""
    threads = blas_threads()
    if threads == 0 or threading.current_thread() is not threading.main_thread():
        yield
        return
    if _depth[0] == 0:
        _held.append(_controller().limit(limits=threads, user_api="blas"))
    _depth[0] += 1
    try:
        yield
    finally:
        _depth[0] -= 1
        if _depth[0] == 0:
            _held.pop().restore_original_limits()


def with_limited_blas(function: _F) -> _F:
    """``function`` run inside :func:`limited_blas`."""
    @functools.wraps(function)
    def limited(*args: Any, **kwargs: Any) -> Any:
        with limited_blas():
            return function(*args, **kwargs)

    return limited  # type: ignore[return-value]
