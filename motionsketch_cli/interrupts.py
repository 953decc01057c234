"""Ctrl-C and SIGTERM as one thing: an interruption that stops a solve and keeps its work.

:func:`install` makes SIGTERM raise :class:`Terminated`, a subclass of
``KeyboardInterrupt``, so that every stage that keeps its work on Ctrl-C (the
flow, the steady solve) keeps it on SIGTERM too, and records which signal
came, so that the command exits with 128 + its number (130, 143) as shells do.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

#: The signal of the last interruption (SIGINT by default: a KeyboardInterrupt raised by
#: Python's own handler, e.g. before :func:`install` ran).
_last: int = signal.SIGINT


class Terminated(KeyboardInterrupt):
    """SIGTERM was received (treated like Ctrl-C)."""


#: Whether an interruption came since :func:`install` (see :func:`check`).
_received: bool = False


def _on_signal(signum: int, frame: FrameType | None) -> None:
    global _last, _received
    _last, _received = signum, True
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def check() -> None:
    """Raise again an interruption that a library swallowed.

    Called where a command starts its work, after its imports and its problem's loading,
    before any stage that keeps its work on Ctrl-C: an interruption received by then and
    not propagated was caught and dropped by the code it landed in (seen at start-up, on
    a loaded machine, as a Ctrl-C that was lost and a solve that ran to its end)."""
    if _received:
        raise Terminated() if _last == signal.SIGTERM else KeyboardInterrupt()


def received() -> bool:
    """Whether an interruption came since :func:`install`."""
    return _received


def install() -> None:
    """SIGINT and SIGTERM raise (a subclass of) KeyboardInterrupt and are recorded.

    A KeyboardInterrupt raised where Python cannot propagate it (a weakref callback of
    importlib's module locks, a ``__del__``) is "unraisable": Python would print it with a
    traceback and drop it.  It is recorded already, so the hook installed here keeps quiet
    about it, and :func:`check` raises it again where the command starts its work."""
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    default = sys.unraisablehook

    def quiet_about_interruptions(unraisable: Any) -> None:
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            default(unraisable)

    sys.unraisablehook = quiet_about_interruptions


def cause(exc: BaseException) -> KeyboardInterrupt | None:
    """The interruption behind ``exc``, if an import or a library wrapped one in another
    exception (scipy's start-up turns a Ctrl-C into ``ImportError: initialization failed``)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def forget() -> None:
    """Clear CPython's record of a KeyboardInterrupt that left an ``exec`` of source text.

    When a Ctrl-C lands while ``exec(str)`` runs (dataclasses create their methods so,
    at import time), CPython remembers it and, under ``python -m``, ends the process by
    SIGINT at exit although the interruption was handled.  Every ``exec`` of text resets
    that record on entry, so an empty one clears it.
    """
    exec("")  # noqa: S102 -- a constant empty string: see the docstring


def name(exc: BaseException | None = None) -> str:
    """SIGTERM or SIGINT: the signal behind ``exc`` (or the last one recorded)."""
    if exc is not None:
        return "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
    return signal.Signals(_last).name


def exit_code() -> int:
    """128 + the number of the last interrupting signal: 130 for Ctrl-C, 143 for SIGTERM."""
    return 128 + int(_last)


class DeadlineExceeded(BaseException):
    """A :func:`deadline` passed (a BaseException, so that no ``except Exception`` in a library
    swallows it)."""


@contextlib.contextmanager
def deadline(seconds: float | None) -> Iterator[None]:
    """Raise :class:`DeadlineExceeded` in the block after ``seconds`` of wall time.

    Bounds work whose cost a problem file decides and that cannot be estimated
    beforehand (the symbolic compile).  A no-op off the main thread, where
    signals cannot be delivered, or for ``None``.
    """
    if not seconds or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum: int, frame: FrameType | None) -> None:
        raise DeadlineExceeded(seconds)

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
