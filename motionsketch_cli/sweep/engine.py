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

import logging
import os
import re
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from motionsketch_cli import interrupts
from motionsketch_cli.errors import ProblemValueError, shorten
from motionsketch_cli.sweep import worker as sweep_worker
from motionsketch_cli.sweep.plan import Run
from motionsketch_cli.sweep.run import _row, complete, execute, row_of_result
from motionsketch_cli.sweep.summary import write_summary

#: How often the sweep looks for finished runs (seconds).
POLL_S = 0.05
#: The Dask configuration of a sweep's local workers (:func:`_distributed`): no statistical
#: profiler (it samples the solving thread's stack every 10 ms), and the event loop's tick and
#: monitors at 1-2 s instead of 20-500 ms (each wakes the loop and takes the GIL from the
#: solve).  Measured on the 24-run unicycle sweep, 2 workers: the runs were a median 1.4x
#: slower than in one process with Dask's defaults, 1.25x without the profiler, and the sweep
#: 10 % faster again with the slower ticks.  Workers started by the user take the same from
#: the environment (docs/guide/sweeps.md: DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False, ...).
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.tick.interval": "1s",
                 "distributed.worker.memory.monitor-interval": "1s",
                 "distributed.admin.system-monitor.interval": "2s"}
#: How long a scheduler has to send its handshake, and the largest one believed
#: (:func:`probe_scheduler`; Dask's is a few hundred bytes).
HANDSHAKE_S = 10.0
HANDSHAKE_BYTES = 1 << 16
#: What a sweep's local workers do not get of Dask's pre-spawn environment (where the user sets
#: it, it holds): the C allocator's trim threshold of 64 kB, meant for workers holding large
#: data, makes a solve's many temporary arrays grow and shrink the heap -- the same solve took
#: 4-10 % longer (unicycle k = 300, N = 200, four alternating pairs of processes, minimum of
#: six solves each: 0.480-0.491 s without, 0.506-0.537 s with it; a whole sweep's summed solve
#: times moved within this VM's noise).
UNSET_ENVIRON = ("MALLOC_TRIM_THRESHOLD_",)


# --------------------------------------------------------------------------- one run


# --------------------------------------------------------------------------- the summary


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
    """A Dask scheduler address ``tcp://HOST:PORT`` (or ``tls://``), checked before planning:
    its form, its port (1 to 65535: a larger one was refused only after 12-19 s of trying)
    and, for ``tls://``, Dask's TLS configuration (without it Dask raised a TypeError)."""
    match = re.fullmatch(r"(tcp|tls|ws|wss)://([^\s/:]+):(\d{1,5})", address)
    if not match:
        raise ProblemValueError(f"`{shorten(address)}` is not a scheduler address such as "
                                "tcp://HOST:8786", field="--scheduler")
    if not 1 <= int(match.group(3)) <= 65535:
        raise ProblemValueError(f"port {match.group(3)} of `{shorten(address)}` is not a TCP "
                                "port (1 to 65535)", field="--scheduler")
    if match.group(1) == "tls" and not _tls_configured():
        raise ProblemValueError(
            f"`{shorten(address)}` needs Dask's TLS configuration: set "
            "distributed.comm.tls.ca-file, .client.cert and .client.key (e.g. "
            "DASK_DISTRIBUTED__COMM__TLS__CA_FILE=...), or use tcp://", field="--scheduler")


def _tls_configured() -> bool:
    """Whether Dask's configuration names the CA and the client's certificate of tls://."""
    import dask

    get = dask.config.get
    return bool(get("distributed.comm.tls.ca-file", None)
                and get("distributed.comm.tls.client.cert", None))


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """Whether a Dask scheduler answers at the ``tcp://`` ``address``: Dask's ``Client``
    bounds its connect by its timeout but waits for the scheduler's first message without
    end (a server that accepts and stays silent hung the sweep), and believes that message's
    length (random bytes made it allocate 3 EiB).  A scheduler writes its handshake as it
    accepts a connection: its frame (an 8-byte length, then the bytes) is read here with a
    deadline and a cap, before Dask is handed the address."""
    if not address.startswith("tcp://"):
        return  # tls: the TLS handshake comes first, within Client's timeout
    host, _, port = address[len("tcp://"):].rpartition(":")

    def refuse(why: str) -> ProblemValueError:
        return ProblemValueError(f"no Dask scheduler at {address}: {why}", field="--scheduler")

    timeout = HANDSHAKE_S if timeout is None else timeout
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host, int(port)), timeout=timeout) as conn:
            head = b""
            while len(head) < 8:
                conn.settimeout(max(deadline - time.monotonic(), 1e-3))
                chunk = conn.recv(8 - len(head))
                if not chunk:
                    raise refuse("it closed the connection without a word")
                head += chunk
            size = int.from_bytes(head, "little")
            if not 0 < size <= HANDSHAKE_BYTES:
                raise refuse(f"its first message would be {size} bytes (a scheduler's "
                             f"handshake is under {HANDSHAKE_BYTES} bytes)")
    except TimeoutError:
        raise refuse(f"it accepted the connection but said nothing in {timeout:g} s") from None
    except OSError as exc:
        raise refuse(shorten(exc)) from None


def _remove_stale_temporaries(runs: list[Run]) -> None:
    """The temporary files a killed worker may have left beside its run's result (a result
    is written under ``.NAME.h5.XXXX.tmp`` and renamed): no reader ever opens them."""
    for run in runs:
        if run.path.parent.is_dir():
            for stale in run.path.parent.glob(f".{run.path.name}.*.tmp"):
                stale.unlink(missing_ok=True)


def _dask() -> tuple[Any, Any, Any]:
    """dask, its Client and LocalCluster; Dask's own configuration (``$DASK_CONFIG``, its
    YAML files, ``DASK_*`` variables) is read at this import, and an error in it is the
    user's: one line naming it (exit 2), not an internal error."""
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except (ValueError, TypeError, KeyError, OSError) as exc:
        raise ProblemValueError(f"Dask's configuration cannot be read ({shorten(exc, 160)}); "
                                "check $DASK_CONFIG and the DASK_* variables",
                                field="--workers") from None
    return dask, Client, LocalCluster


def _distributed(runs: list[Run], todo: list[int], record: Callable[[int, dict], None], *,
                 workers: int | None, scheduler: str | None) -> None:
    """The runs ``todo`` on Dask: a LocalCluster of ``workers`` single-threaded processes,
    or the scheduler at ``scheduler``; results are recorded as they complete."""
    dask, Client, LocalCluster = _dask()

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
            probe_scheduler(scheduler)
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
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
