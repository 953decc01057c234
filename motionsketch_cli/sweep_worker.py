"""Dask preload of a sweep's local worker processes: an interruption ends them quietly.

When the sweep is interrupted, its local cluster closes and Dask's nanny stops each worker
that is still solving with SIGINT, which would print a KeyboardInterrupt traceback per worker;
here the worker exits at once instead (the run it was solving writes its result atomically,
so nothing is left half-written, and ``--resume`` redoes it).
"""

from __future__ import annotations

import os
import signal
from types import FrameType
from typing import Any


def _quiet_exit(signum: int, frame: FrameType | None) -> None:
    os._exit(128 + signum)


def dask_setup(worker: Any) -> None:
    """Called by Dask in each worker process at start-up (the preload protocol)."""
    signal.signal(signal.SIGINT, _quiet_exit)
