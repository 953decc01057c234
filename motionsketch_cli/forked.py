"""Calls in a child process forked for them (:func:`call`), so that a library whose random
numbers are seeded once a process (OMPL's: :mod:`backends.pinocchio.planner`) draws at every
call what a fresh process's first call draws, instead of continuing the sequence of the
process's earlier calls.

The process of the ``msketch`` command itself (:func:`__main__.main`: one command, one
problem) calls in place (:func:`run_once`): there the call is the process's first, the
numbers the same, without a fork's 15-20 ms (a 200 MB process's page tables).  Everywhere
else -- a script's or a test's :func:`cli.app.run`, the Python API, a sweep's workers, a
benchmark's long-lived process -- each call runs in a child forked for it, on Linux (macOS's
system libraries, its BLAS among them, are not safe to use in a forked child, and Windows
has no fork: there in place, the sequence continued).  The child sends its result (or
its exception) back pickled through a pipe and leaves without any cleanup (``os._exit``).
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")

#: Whether this system's children may be forked from a process with numpy's libraries loaded.
FORKS = sys.platform.startswith("linux") and hasattr(os, "fork")

class ChildError(RuntimeError):
    """The forked child ended without an answer (killed by a signal, out of memory)."""


#: The process that runs one command, where calls run in place (its pid: a child forked
#: from it is another process).
_once: list[int] = []


def run_once() -> None:
    """Mark this process as one that runs a single command: :func:`call` calls in place."""
    _once[:] = [os.getpid()]


def in_place() -> bool:
    """Whether :func:`call` calls in place here (a process of one command, or not Linux)."""
    return (bool(_once) and _once[0] == os.getpid()) or not FORKS


def call(function: Callable[..., T], *args: Any) -> T:
    """``function(*args)``, in a child forked for it unless :func:`in_place`: its value, or
    its exception raised here (one that cannot be pickled as a RuntimeError of its text;
    :class:`ChildError` where the child ended without an answer).  An interruption while the
    child runs ends the child too."""
    if in_place():
        return function(*args)
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: no return from here
        code = 1
        try:
            os.close(read)
            try:
                payload = pickle.dumps((True, function(*args)))
            except BaseException as exc:  # noqa: BLE001 (sent to the parent, raised there)
                try:  # and read back: an exception may pickle and not unpickle
                    payload = pickle.dumps((False, exc))
                    pickle.loads(payload)  # noqa: S301
                except Exception:  # noqa: BLE001
                    payload = pickle.dumps((False, RuntimeError(f"{type(exc).__name__}: "
                                                                f"{exc}")))
            view = memoryview(payload)
            while view:
                view = view[os.write(write, view):]
            code = 0
        finally:
            os._exit(code)
    os.close(write)
    chunks: list[bytes] = []
    try:
        with os.fdopen(read, "rb") as pipe:
            while chunk := pipe.read(1 << 16):
                chunks.append(chunk)
    except BaseException:
        os.kill(pid, signal.SIGKILL)
        raise
    finally:
        _, status = os.waitpid(pid, 0)
    if not chunks:
        why = (f"was ended by signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status)
               else f"ended with code {os.waitstatus_to_exitcode(status)}")
        raise ChildError(f"{why} without an answer")
    done, value = pickle.loads(b"".join(chunks))  # noqa: S301 (our own child's bytes)
    if done:
        return value
    raise value
