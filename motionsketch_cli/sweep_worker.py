"""Dask preload of a sweep's local worker processes: an interruption ends them quietly.

When the sweep is interrupted, its local cluster closes and Dask's nanny stops each worker
that is still solving with SIGINT, which would print a KeyboardInterrupt traceback per worker;
here the worker exits at once instead (the run it was solving writes its result atomically,
so nothing is left half-written, and ``--resume`` redoes it).  Its Dask loggers report only
what is critical: a local worker's stderr is the sweep's, a run's failure reaches the summary as
its row, and a worker still solving when the sweep closes its scheduler under it (an
interruption) would log the failed heartbeat with a traceback (seen once in CI).
"""

from __future__ import annotations

import logging
import os
import signal
from types import FrameType
from typing import Any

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
