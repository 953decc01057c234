"""One run of a sweep: solve it, write its result atomically, and return its summary row
(in a Dask worker or in the sweep's own process)."""

from __future__ import annotations

import math
import os
import socket
import stat
import time
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.errors import ProblemError, one_line
from motionsketch_cli.io.cache import model_cached
from motionsketch_cli.io.store import read_result, write_result
from motionsketch_cli.io.summary import result_summary
from motionsketch_cli.lazy import library
from motionsketch_cli.load import problem_from_text
from motionsketch_cli.pipeline import solve
from motionsketch_cli.sweep.plan import Run

h5py = library("h5py")

#: Attributes a sweep's result file carries (beside the usual layout).
ATTR_OVERRIDES, ATTR_SHA = "sweep_overrides", "sweep_problem_sha256"
#: Test hook: a path; the first run that finds it missing creates it and kills its own
#: worker process (a worker dying mid-run, retried elsewhere by Dask).
CRASH_ENV = "MSKETCH_SWEEP_CRASH_ONCE"


def execute(run: Run) -> dict[str, Any]:
    """Solve one run, write its result atomically and return its summary row (a solve that
    does not converge is a row with its status; bad input or a failure is a row with
    status ``error`` and the message).  Runs in a Dask worker or in-process."""
    crash = os.environ.get(CRASH_ENV)
    if crash and not os.path.exists(crash):  # test hook: this worker dies mid-run
        Path(crash).write_text("crashed once")
        os._exit(1)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    begin = time.perf_counter()
    try:
        problem = problem_from_text(run.text, f"{run.source} [{run.label}]",
                                    allow=run.allow)
        # the code of a sweep's runs of one file is the same: the cache serves it (from
        # this process's memory after the first run)
        model = model_cached(problem)
        # as ``cli.run`` sets for the command's own thread: non-finite values are checked
        # and reported, not warned about (a worker's thread starts with numpy's defaults,
        # and a RuntimeWarning of scipy's BDF steps reached the sweep's stderr)
        with np.errstate(all="ignore"):
            solution = solve(problem, model=model)
        run.path.parent.mkdir(parents=True, exist_ok=True)
        write_result(run.path, solution, attrs={ATTR_OVERRIDES: run.overrides_json,
                                                ATTR_SHA: run.sha256})
    except (ProblemError, OSError) as exc:  # bad input, or a folder it cannot write
        return _row(run, {"status": "error", "message": one_line(str(exc)), "worker": worker,
                          "wall_time_s": time.perf_counter() - begin})
    row = row_of_result(run.path)
    row["worker"] = worker
    return _row(run, row)


def _row(run: Run, values: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = dict(run.overrides)
    row.update({"file": f"{run.name}/{run.path.name}", "problem": run.name})
    row.update(values)
    return row


def row_of_result(path: Path) -> dict[str, Any]:
    """The summary columns of a result file (:data:`sweep.summary.COLUMNS`), from
    :func:`io.summary.result_summary`; what it lacks is NaN."""
    summary = result_summary(read_result(path))
    return {key: math.nan if summary[key] is None else summary[key] for key in (
        "status", "method", "final_state_error", "final_state_error_corrected",
        "max_mean_abs", "energy", "energy_corrected", "wall_time_s", "compile_time_s",
        "message")}


def complete(run: Run) -> bool:
    """Whether ``run``'s result file is there and complete: it reads back, has a status,
    and carries the same overrides and problem text (``--resume`` skips it)."""
    try:  # a regular file itself, not a link followed elsewhere (nor a pipe h5py waits on)
        if not stat.S_ISREG(os.lstat(run.path).st_mode):
            return False
    except OSError:
        return False
    try:
        with h5py.File(run.path, "r") as f:
            same = (f.attrs.get(ATTR_OVERRIDES) == run.overrides_json
                    and f.attrs.get(ATTR_SHA) == run.sha256 and "status" in f.attrs)
        if same:
            row_of_result(run.path)  # and it is a whole result
        return bool(same)
    except Exception:  # noqa: BLE001 -- anything unreadable is incomplete: redo it
        return False
