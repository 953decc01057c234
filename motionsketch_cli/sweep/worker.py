"""A sweep's local worker processes: the server they are forked from, and their Dask preload.

:func:`start_server` starts the process the workers are forked from, which imports Dask and
the solver while the sweep plans its runs.  The preload (``dask_setup``) makes an
interruption end a worker quietly.

When the sweep is interrupted, its local cluster closes and Dask's nanny stops each worker
that is still solving with SIGINT, which would print a KeyboardInterrupt traceback per worker;
here the worker exits at once instead (the run it was solving writes its result atomically,
so nothing is left half-written, and ``--resume`` redoes it).  Its Dask loggers report only
what is critical: a local worker's stderr is the sweep's, a run's failure reaches the summary as
its row, and a worker still solving when the sweep closes its scheduler under it (an
interruption) would log the failed heartbeat with a traceback (seen once in CI).
"""

from __future__ import annotations

import importlib.util
import logging
import os
import signal
from types import FrameType
from typing import Any

#: The modules a sweep's local worker processes start with (:func:`start_server`): Dask, what
#: :func:`run.execute` imports for a symbolic problem, and the libraries the solver imports at
#: their first use (a robot's Pinocchio loads in its first run).
WORKER_PRELOAD = ("distributed", "sympy", "scipy.integrate", "scipy.interpolate",
                  "scipy.sparse", "h5py", "motionsketch_cli.sweep.worker",
                  "motionsketch_cli.sweep.run", "motionsketch_cli.load",
                  "motionsketch_cli.spec.expressions", "motionsketch_cli.pipeline",
                  "motionsketch_cli.io.cache", "motionsketch_cli.io.store",
                  "motionsketch_cli.io.summary")
#: Their environment before numpy loads: what Dask's nanny sets before it spawns a worker
#: (``distributed.nanny.pre-spawn-environ``: one BLAS thread per single-threaded worker, the
#: same hash seed in every worker), which a worker forked from the server inherits instead --
#: but not Dask's ``MALLOC_TRIM_THRESHOLD_=65536`` (see :data:`sweep.engine.UNSET_ENVIRON`).
WORKER_ENVIRON = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                  "MSKETCH_NATIVE_THREADS": "1", "PYTHONHASHSEED": "6640"}

#: The Dask loggers a local worker keeps to CRITICAL.
QUIET_LOGGERS = ("distributed", "distributed.worker", "distributed.core", "distributed.comm",
                 "distributed.nanny", "distributed.utils_comm")


def _quiet_exit(signum: int, frame: FrameType | None) -> None:
    os._exit(128 + signum)


def dask_setup(worker: Any) -> None:
    """Called by Dask in each worker process at start-up (the preload protocol)."""
    signal.signal(signal.SIGINT, _quiet_exit)
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL)


#: The environment and working folder the worker server was started with (a worker forked from
#: it has them, not the sweep's own: :func:`start_server`).
_SERVER: tuple[dict[str, str], str] | None = None


def dask_available() -> bool:
    """Whether Dask's distributed scheduler can be imported (the ``sweep`` extra)."""
    return importlib.util.find_spec("distributed") is not None


def start_server() -> bool:
    """Start the process the local workers will be forked from, importing
    :data:`WORKER_PRELOAD` while this one plans the runs; returns whether the workers can be
    forked from it: the ``forkserver`` start method of :mod:`multiprocessing` exists (not on
    Windows) and this process's environment and working folder are still those the server
    started with (else they are spawned, as Dask does by default, and see the current ones).

    A worker spawned afresh imports Dask (0.3 s) before it registers and the solver (sympy,
    scipy, h5py: 0.7 s) in its first run, one worker beside the other, after the runs are
    planned and the cluster is asked for; forked from this server it has both at once, and the
    server did the imports on the second core while the first validated the runs.  Measured on
    the 24-run unicycle sweep, 2 workers: the first run starts 1.1 s after the command instead
    of 2.0 s, and the cluster closes in 0.03 s instead of 0.45 (its forked workers end without
    tearing down their own interpreters' imports).  Nothing runs in it but imports, so a bad
    run is still refused before any cluster starts; it ends with this process (where this one
    ended first, a bad input's exit 2, once its imports are done: about a second later).
    """
    import multiprocessing
    import multiprocessing.forkserver

    global _SERVER
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return False
    now = (dict(os.environ), os.getcwd())
    if _SERVER is None:
        multiprocessing.get_context("forkserver").set_forkserver_preload(list(WORKER_PRELOAD))
        _SERVER = now
    saved = {key: os.environ.get(key) for key in WORKER_ENVIRON}
    os.environ.update(WORKER_ENVIRON)  # the server's own, read by its numpy at import
    try:
        multiprocessing.forkserver.ensure_running()  # (again if it died)
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key)
            else:
                os.environ[key] = value
    return _SERVER == now


def start_early(argv: list[str]) -> None:
    """:func:`start_server` before the command line is parsed (its typer, rich and numpy take
    0.15 s), where ``argv`` reads as a sweep on a local cluster: ``sweep`` without
    ``--serial``, ``--scheduler`` or ``--help``.  A guess from the words, not a parse: where it
    is wrong a server is started that no worker uses (it ends after the command, see
    :func:`start_server`), or the command starts it itself."""
    if (argv[:1] == ["sweep"] and not any(a.split("=")[0] in ("--serial", "--scheduler",
                                                             "--help") for a in argv)
            and importlib.util.find_spec("distributed") is not None):
        start_server()
