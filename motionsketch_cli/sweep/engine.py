"""Parameter sweeps: the Cartesian product of overrides over problem files, run on Dask.

``msketch sweep FILE.yaml [FILE2 ...] --set metric.k=100,300 --set solver.points=100,250``
plans one run per combination (``a:b:n`` is a linear range of n values), validates every run
before the first is dispatched (a bad value is a one-line error naming the run, exit 2), and
runs them on ``dask.distributed``: a ``LocalCluster`` of single-threaded worker processes by
default, or any running scheduler (``--scheduler tcp://HOST:8786``).  Each run writes its own
result file atomically, ``DIR/NAME/k=300,points=100.h5``, with its overrides, the sweep's
problem text and its hash as attributes; the sweep keeps ``DIR/summary.csv`` (one row per
finished run, rewritten atomically after each) and prints it as a table.

Faults: a solve that does not converge is a row with its status; a worker process that dies
has its runs retried by Dask elsewhere; Ctrl-C or SIGTERM keeps every finished run and its
row (a run that finished in the last few milliseconds may have its file but no row yet:
``--resume`` recognises it); ``--resume`` skips the runs whose result file is complete (a
status, the same overrides and the same problem text) and redoes the rest.  Nothing is
ever half-written: results and the summary are renamed into place when complete.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from motionsketch_cli.errors import ProblemValueError, display_path, one_line, shorten
from motionsketch_cli.io.atomic import write_atomically

#: Attributes a sweep's result file carries (beside the usual layout).
ATTR_OVERRIDES, ATTR_SHA = "sweep_overrides", "sweep_problem_sha256"
#: The columns of ``summary.csv`` after the overrides.
COLUMNS = ("file", "problem", "status", "method", "final_state_error",
           "final_state_error_corrected", "max_mean_abs", "energy", "energy_corrected",
           "wall_time_s", "compile_time_s", "worker", "message")
#: Most runs one sweep may plan (a typo in a range must not plan a million solves).
MAX_RUNS = 100_000
#: Test hook: a path; the first run that finds it missing creates it and kills its own
#: worker process (a worker dying mid-run, retried elsewhere by Dask).
CRASH_ENV = "MSKETCH_SWEEP_CRASH_ONCE"
_SAFE = re.compile(r"[^A-Za-z0-9._+-]")
#: How often the sweep looks for finished runs (seconds).
POLL_S = 0.05
#: The Dask configuration of a sweep's local workers (:func:`_distributed`): no statistical
#: profiler (it samples the solving thread's stack every 10 ms), and the event loop's tick and
#: monitors at 1-2 s instead of 20-500 ms (each wakes the loop and takes the GIL from the
#: solve).  Measured on the 24-run unicycle sweep, 2 workers: the runs were a median 1.4x
#: slower than in one process with Dask's defaults, 1.25x without the profiler, and the sweep
#: 10 % faster again with the slower ticks.  Workers started by the user take the same from
#: the environment (README: DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False, ...).
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.tick.interval": "1s",
                 "distributed.worker.memory.monitor-interval": "1s",
                 "distributed.admin.system-monitor.interval": "2s"}
#: What a sweep's local workers do not get of Dask's pre-spawn environment (where the user sets
#: it, it holds): the C allocator's trim threshold of 64 kB, meant for workers holding large
#: data, makes a solve's many temporary arrays grow and shrink the heap -- the same solve took
#: 4-10 % longer (unicycle k = 300, N = 200, four alternating pairs of processes, minimum of
#: six solves each: 0.480-0.491 s without, 0.506-0.537 s with it; a whole sweep's summed solve
#: times moved within this VM's noise).
UNSET_ENVIRON = ("MALLOC_TRIM_THRESHOLD_",)
#: Longest result file name (most file systems allow 255 bytes).
NAME_BYTES = 200
#: The runs' YAML is written by libyaml where PyYAML has it (ten times faster than the pure
#: Python emitter; the same safe subset: plain mappings, lists and scalars).
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


@dataclass(frozen=True)
class Run:
    """One solve of a sweep: the problem text with its overrides applied."""

    source: str  # the problem file
    text: str  # its text with the overrides (YAML)
    sha256: str  # of the original file's text
    overrides: tuple[tuple[str, Any], ...]
    name: str
    label: str
    path: Path
    cost: float = 1.0  # a guess of its work (its grid points): the larger ones start first

    @property
    def overrides_json(self) -> str:
        return json.dumps(dict(self.overrides), sort_keys=False)


def parse_values(spec: str) -> tuple[str, list[Any]]:
    """``--set KEY=V1,V2,...`` or ``--set KEY=A:B:N`` -> (KEY, values)."""
    if "=" not in spec:
        raise ProblemValueError(f"`{shorten(spec)}` is not KEY=VALUES (e.g. metric.k=100,300 "
                                "or solver.points=100:400:4)", field="--set")
    key, raw = (part.strip() for part in spec.split("=", 1))
    if not key or not all(part.isidentifier() for part in key.split(".")):
        raise ProblemValueError(f"`{shorten(key)}` is not a dotted key of the problem file "
                                "(e.g. metric.k)", field="--set")
    range_match = re.fullmatch(r"([^:,]+):([^:,]+):([^:,]+)", raw.strip())
    if range_match:
        try:
            a, b, n = float(range_match[1]), float(range_match[2]), int(range_match[3])
        except ValueError:
            raise ProblemValueError(f"`{shorten(raw)}` is not a range A:B:N of numbers",
                                    field=f"--set {key}") from None
        if not (1 <= n <= MAX_RUNS and math.isfinite(a) and math.isfinite(b)):
            raise ProblemValueError(f"a range A:B:N needs finite ends and 1 <= N <= {MAX_RUNS}",
                                    field=f"--set {key}")
        values = [float(v) for v in np.linspace(a, b, n)]
        if all(v.is_integer() for v in values):  # solver.points=100:400:4 gives whole numbers
            values = [int(v) for v in values]
        return key, values
    values = [_scalar(item, key) for item in raw.split(",")]
    return key, values


def _scalar(item: str, key: str) -> Any:
    """One value of ``--set``: an integer, a number, true/false, or text (a word such as
    ``steady``, an expression such as ``0.5*sin(pi*t)``) -- read strictly, not as YAML 1.1
    (where ``1:30`` is the base-60 number 90)."""
    text = item.strip()
    for kind in (int, float):
        try:
            value = kind(text)
        except ValueError:
            continue
        if kind is float and not math.isfinite(value):
            break
        return value
    if text in ("true", "false"):
        return text == "true"
    if text and text[0] not in "[{" and text.lower().lstrip("+-") not in ("nan", "inf",
                                                                         "infinity"):
        return text  # a word or an expression (`0.5*sin(pi*t)`): the problem's checks judge it
    raise ProblemValueError(f"`{shorten(item)}` is not a value (a number, true/false, a word or "
                            "an expression; a range is A:B:N)", field=f"--set {key}")


def _labels(keys: list[str]) -> list[str]:
    """Short names of the keys for file names: the last part where that is unambiguous."""
    last = [k.split(".")[-1] for k in keys]
    return [lk if last.count(lk) == 1 else k for lk, k in zip(last, keys, strict=True)]


def _value_text(value: Any) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return _SAFE.sub("_", text)


def _apply(data: dict, key: str, value: Any) -> None:
    node = data
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ProblemValueError(f"`{part}` is not a mapping in this file, so `{key}` "
                                    "cannot be set", field=f"--set {key}")
        node = child
    node[parts[-1]] = value


def plan(files: Iterable[str | Path], sets: list[tuple[str, list[Any]]],
         out_dir: Path) -> list[Run]:
    """Every run of the sweep, validated (see the module docstring).

    Raises
    ------
    ProblemError
        A file that does not load, or a run whose overrides make it invalid (the message
        names the run).
    """
    from motionsketch_cli.spec.problem import (
        _read_yaml,
        problem_from_data,
        problem_from_text,
        read_problem_text,
    )

    keys = [key for key, _ in sets]
    if len(set(keys)) != len(keys):
        raise ProblemValueError("a key is set twice", field="--set")
    count = math.prod(len(values) for _, values in sets) if sets else 1
    files = [Path(f) for f in files]
    if count * len(files) > MAX_RUNS:
        raise ProblemValueError(f"{count * len(files)} runs; at most {MAX_RUNS} per sweep",
                                field="--set")
    labels = _labels(keys)
    runs: list[Run] = []
    for file in files:
        original = read_problem_text(file)
        source = display_path(file)
        base = problem_from_text(original, source)  # the file itself must be valid
        lines = base.lines
        sha = hashlib.sha256(original.encode()).hexdigest()
        original_data, _ = _read_yaml(original, source)  # read once, copied per run
        for combo in itertools.product(*(values for _, values in sets)):
            data = copy.deepcopy(original_data)
            overrides = tuple(zip(keys, combo, strict=True))
            for key, value in overrides:
                _apply(data, key, value)
            label = ",".join(f"{lab}={_value_text(v)}" for lab, v in zip(labels, combo,
                                                                         strict=True)) or "run"
            text = yaml.dump(data, Dumper=_DUMPER, sort_keys=False)
            try:  # the data the worker will read back from the text (safe YAML round trip)
                problem = problem_from_data(data, lines, text, f"{source} [{label}]")
            except ProblemValueError as exc:
                raise ProblemValueError(f"run {label}: {exc.message}", source=source,
                                        field=exc.field, line=lines.get(exc.field or "")
                                        ) from None
            name = problem.name if problem.name else base.name
            runs.append(Run(source=source, text=text, sha256=sha, overrides=overrides,
                            name=name, label=label, path=out_dir / name / f"{label}.h5",
                            cost=float(problem.solver.points)))
    long = [run for run in runs if len(run.path.name.encode()) > NAME_BYTES]
    if long:
        raise ProblemValueError(f"the result file name of run {shorten(long[0].label)} would "
                                f"be longer than {NAME_BYTES} bytes; sweep fewer keys at once",
                                field="--set")
    paths = [run.path for run in runs]
    if len(set(paths)) != len(paths):
        raise ProblemValueError("two runs would write the same result file (two files with "
                                "the same problem name?); sweep them apart", field="--set")
    return runs


# --------------------------------------------------------------------------- one run


def execute(run: Run) -> dict[str, Any]:
    """Solve one run, write its result atomically and return its summary row (a solve that
    does not converge is a row with its status; bad input or a failure is a row with
    status ``error`` and the message).  Runs in a Dask worker or in-process."""
    crash = os.environ.get(CRASH_ENV)
    if crash and not os.path.exists(crash):  # test hook: this worker dies mid-run
        Path(crash).write_text("crashed once")
        os._exit(1)
    from motionsketch_cli.errors import ProblemError
    from motionsketch_cli.io.store import write_result
    from motionsketch_cli.pipeline import solve
    from motionsketch_cli.spec.problem import problem_from_text

    worker = f"{socket.gethostname()}:{os.getpid()}"
    begin = time.perf_counter()
    try:
        from motionsketch_cli.io.cache import compile_cached

        problem = problem_from_text(run.text, f"{run.source} [{run.label}]")
        compiled = _compiled(problem, compile_cached) if problem.robot is None else None
        # as ``cli.run`` sets for the command's own thread: non-finite values are checked
        # and reported, not warned about (a worker's thread starts with numpy's defaults,
        # and a RuntimeWarning of scipy's BDF steps reached the sweep's stderr)
        with np.errstate(all="ignore"):
            solution = solve(problem, compiled=compiled)
        run.path.parent.mkdir(parents=True, exist_ok=True)
        write_result(run.path, solution, attrs={ATTR_OVERRIDES: run.overrides_json,
                                                ATTR_SHA: run.sha256})
    except (ProblemError, OSError) as exc:  # bad input, or a folder it cannot write
        return _row(run, {"status": "error", "message": one_line(str(exc)), "worker": worker,
                          "wall_time_s": time.perf_counter() - begin})
    row = row_of_result(run.path)
    row["worker"] = worker
    return _row(run, row)


#: The models this process compiled (or loaded from the compile cache), by symbolic key: a
#: sweep's runs of one file differ in numbers (k, points, start), not in their code.
_MODELS: dict[str, Any] = {}


def _compiled(problem: Any, compile_cached: Callable[[Any], Any]) -> Any:
    """``compile_cached(problem)``, once per process and symbolic content; the model then
    takes the run's own numbers (name, start, goal, obstacles, horizon)."""
    import dataclasses

    from motionsketch_cli.io.cache import symbolic_key

    key = symbolic_key(problem)
    model = _MODELS.get(key)
    if model is None:
        model = _MODELS[key] = compile_cached(problem)
        return model
    return dataclasses.replace(model, name=problem.name, state_names=problem.state_names,
                               start=problem.start, goal=problem.goal,
                               obstacles=problem.obstacles, horizon=problem.horizon,
                               cached=True, compile_time_s=0.0)


def _row(run: Run, values: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = dict(run.overrides)
    row.update({"file": f"{run.name}/{run.path.name}", "problem": run.name})
    row.update(values)
    return row


def row_of_result(path: Path) -> dict[str, Any]:
    """The summary columns of a result file (:data:`COLUMNS`), from
    :func:`report.result_summary`; what it lacks is NaN."""
    from motionsketch_cli.cli.report import result_summary
    from motionsketch_cli.io.store import read_result

    summary = result_summary(read_result(path))
    return {key: math.nan if summary[key] is None else summary[key] for key in (
        "status", "method", "final_state_error", "final_state_error_corrected",
        "max_mean_abs", "energy", "energy_corrected", "wall_time_s", "compile_time_s",
        "message")}


def complete(run: Run) -> bool:
    """Whether ``run``'s result file is there and complete: it reads back, has a status,
    and carries the same overrides and problem text (``--resume`` skips it)."""
    import h5py

    if not run.path.is_file():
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


# --------------------------------------------------------------------------- the summary


def write_summary(path: Path, rows: list[dict[str, Any]], keys: list[str]) -> None:
    """``summary.csv``: the overrides' columns, then :data:`COLUMNS`, rows in run order;
    written to a temporary file and renamed (never half-written)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=[*keys, *COLUMNS], extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({key: _csv(row.get(key)) for key in [*keys, *COLUMNS]})
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, buffer.getvalue().encode())


def _csv(value: Any) -> Any:
    if isinstance(value, float):
        return repr(value)  # round-trips exactly
    return "" if value is None else value


#: The text columns of ``summary.csv`` (every other one holds numbers, or the overrides' words).
TEXT_COLUMNS = ("file", "problem", "status", "method", "worker", "message")


def read_summary(path: Path) -> tuple[list[dict[str, Any]], list[str]]:
    """The rows of a ``summary.csv`` (numbers as floats) and its override keys, the columns
    before ``file``.

    Raises
    ------
    ValueError
        If it has no ``file`` column (not a sweep's summary).
    """
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        header = list(reader.fieldnames or [])
    if "file" not in header:
        raise ValueError("no `file` column")
    out = []
    for row in rows:
        parsed: dict[str, Any] = {}
        for key, value in row.items():
            try:
                parsed[key] = value if key in TEXT_COLUMNS else float(value)
            except ValueError:
                parsed[key] = value
        out.append(parsed)
    return out, header[: header.index("file")]


#: The printed table's columns after the overrides: (key, header).
_TABLE = (("status", "status"), ("final_state_error", "final err"),
          ("final_state_error_corrected", "landed"), ("max_mean_abs", "mean_abs"),
          ("energy_corrected", "energy"), ("wall_time_s", "solve s"), ("worker", "worker"))


def table(rows: list[dict[str, Any]], keys: list[str]) -> str:
    """The rows as fixed-width text: the overrides, then :data:`_TABLE`."""
    def cell(key: str, value: Any) -> str:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "-"
        if isinstance(value, float):
            return f"{value:.4g}" if key in keys or key in ("energy_corrected",
                                                              "wall_time_s") else f"{value:.2e}"
        return str(value)

    columns = [("problem", "problem")] + [(k, k) for k in keys] + list(_TABLE)
    lines = [[header for _, header in columns]]
    lines += [[cell(key, row.get(key)) for key, _ in columns] for row in rows]
    widths = [max(len(line[i]) for line in lines) for i in range(len(columns))]
    return "\n".join("  ".join(text.ljust(w) for text, w in zip(line, widths, strict=True))
                     .rstrip() for line in lines)


# --------------------------------------------------------------------------- the engine


@dataclass
class Outcome:
    """What a sweep did: its rows (run order), how many ran and were skipped, whether it was
    interrupted."""

    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    interrupted: str | None = None


def run_sweep(runs: list[Run], out_dir: Path, keys: list[str], *, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, serial: bool = False,
              progress: Callable[[int, int], None] | None = None) -> Outcome:
    """Run ``runs`` (see the module docstring); ``serial`` runs them in this process, in
    order (the reference the distributed runs are compared with)."""
    from motionsketch_cli import interrupts

    done: dict[int, dict[str, Any]] = {}
    todo = []
    for i, run in enumerate(runs):
        if resume and complete(run):
            row = row_of_result(run.path)
            row["worker"] = "(resumed)"
            done[i] = _row(run, row)
        else:
            todo.append(i)
    skipped = len(done)
    summary = out_dir / "summary.csv"

    def record(i: int, row: dict[str, Any]) -> None:
        done[i] = row
        write_summary(summary, [done[j] for j in sorted(done)], keys)
        if progress is not None:
            progress(len(done), len(runs))

    _remove_stale_temporaries(runs)
    interrupted = None
    try:
        if serial:
            for i in todo:
                record(i, execute(runs[i]))
        elif todo:
            _distributed(runs, todo, record, workers=workers, scheduler=scheduler)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: every finished run stays
        interrupted = interrupts.name(exc)
    _remove_stale_temporaries(runs)  # of the workers ended mid-write (the cluster is closed)
    write_summary(summary, [done[j] for j in sorted(done)], keys)
    return Outcome(rows=[done[j] for j in sorted(done)], ran=len(done) - skipped,
                   skipped=skipped, interrupted=interrupted)


def check_scheduler(address: str) -> None:
    """A Dask scheduler address ``tcp://HOST:PORT`` (or ``tls://``), checked before planning."""
    if not re.fullmatch(r"(tcp|tls|ws|wss|inproc)://[^\s/:]+(:\d{1,5})", address):
        raise ProblemValueError(f"`{shorten(address)}` is not a scheduler address such as "
                                "tcp://HOST:8786", field="--scheduler")


def _remove_stale_temporaries(runs: list[Run]) -> None:
    """The temporary files a killed worker may have left beside its run's result (a result
    is written under ``.NAME.h5.XXXX.tmp`` and renamed): no reader ever opens them."""
    for run in runs:
        if run.path.parent.is_dir():
            for stale in run.path.parent.glob(f".{run.path.name}.*.tmp"):
                stale.unlink(missing_ok=True)


def _distributed(runs: list[Run], todo: list[int], record: Callable[[int, dict], None], *,
                 workers: int | None, scheduler: str | None) -> None:
    """The runs ``todo`` on Dask: a LocalCluster of ``workers`` single-threaded processes,
    or the scheduler at ``scheduler``; results are recorded as they complete."""
    import logging

    import dask
    from dask.distributed import Client, LocalCluster

    from motionsketch_cli.sweep import worker as sweep_worker

    loggers = [logging.getLogger(name) for name in ("distributed", "distributed.nanny",
                                                     "distributed.scheduler",
                                                     "distributed.worker", "distributed.core")]
    for logger in loggers:
        logger.setLevel(logging.ERROR)  # its worker restarts are expected
    local = scheduler is None
    config: dict[str, Any] = {}
    if local:  # its workers inherit WORKER_CONFIG, and their nannies fork them from the worker
        # server where it runs, for as long as the cluster does (a worker that died too)
        config.update(WORKER_CONFIG)
        config["distributed.nanny.pre-spawn-environ"] = {  # replaced whole (a key set to
            # None would be merged into Dask's defaults or replace them, by import order)
            key: value for key, value in dask.config.get("distributed.nanny.pre-spawn-environ",
                                                         {}).items()
            if key not in UNSET_ENVIRON}
        if sweep_worker.start_server():
            config["distributed.worker.multiprocessing-method"] = "forkserver"
    with dask.config.set(config):
        cluster = None
        if local:
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=":0",  # no fixed port
                                   silence_logs=logging.ERROR,
                                   preload=["motionsketch_cli.sweep.worker"])
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ProblemValueError(f"cannot reach the Dask scheduler at {scheduler} "
                                        f"({shorten(exc)})", field="--scheduler") from None
        futures: dict[Any, int] = {}
        try:
            # the larger runs first (longest processing time first): the last ones to finish
            # are then short, and the workers run out of work together
            futures = {client.submit(execute, runs[i], key=f"msketch-{runs[i].label}-{i}-"
                                     f"{runs[i].sha256[:8]}", pure=False, retries=1,
                                     priority=int(runs[i].cost)): i
                       for i in todo}
            # poll rather than wait in Dask's event loop: a Ctrl-C then lands in this loop's
            # sleep, not inside Dask's synchronisation (which prints a traceback on it)
            pending = dict(futures)
            while pending:
                finished = [future for future in pending if future.done()]
                for future in finished:
                    i = pending.pop(future)
                    try:
                        row = future.result()
                    except Exception as exc:  # noqa: BLE001 -- a run that failed twice
                        row = _row(runs[i], {"status": "error", "worker": "-", "message":
                                             f"{type(exc).__name__}: {shorten(exc)}"})
                    record(i, row)
                if not finished:
                    time.sleep(POLL_S)
        except BaseException:  # an interruption: the one-line message says it; what the
            # scheduler logs of the runs cancelled under it ("Couldn't gather keys") not
            for logger in loggers:
                logger.setLevel(logging.CRITICAL)
            raise
        finally:
            client.cancel(list(futures), force=True)
            client.close()
            if cluster is not None:
                cluster.close()
