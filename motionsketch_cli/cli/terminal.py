"""What every command shares with the terminal: the two consoles, the one-line failure and
interruption, strict JSON, and warnings as notes (rich and typer only, no numpy).

The consoles are rich's, made at the first line printed: ``msketch --help`` prints with
click's plain formatter and imports neither rich's console nor anything of the solver
(issue 34: the help in under 0.2 s, where rich's console alone is 0.04 s).
"""

from __future__ import annotations

import functools
import json
import math
import numbers
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from motionsketch_cli import interrupts
from motionsketch_cli.errors import ProblemError, one_line

if TYPE_CHECKING:
    from rich.console import Console


class LazyConsole:
    """A rich :class:`~rich.console.Console` (no highlighting, soft wrap, no emoji: text
    such as ``A:b:N`` stays text) made at its first use."""

    def __init__(self, *, stderr: bool = False) -> None:
        self._stderr = stderr
        self._console: Console | None = None

    @property
    def console(self) -> Console:
        """The console itself (a progress bar draws on it)."""
        if self._console is None:
            from rich.console import Console  # (a library's, at the first line printed)

            self._console = Console(stderr=self._stderr, highlight=False, soft_wrap=True,
                                    emoji=False)
        return self._console

    def print(self, *objects: Any, **options: Any) -> None:
        self.console.print(*objects, **options)


out = LazyConsole()
err = LazyConsole(stderr=True)


def numeric() -> None:
    """numpy's floating-point warnings off for the rest of the process, before a command
    computes: non-finite values are checked and reported explicitly."""
    import numpy as np  # (a library's: the command that computes has imported it already)

    np.seterr(all="ignore")


def fail(exc: ProblemError) -> typer.Exit:
    """Exit 2 with the error's one line -- unless an interruption came first: a library that
    swallowed a Ctrl-C can leave its work wrong (sympy, interrupted while it simplified a
    sketch, handed back an infinite value), and the error is that interruption's."""
    interrupts.check()
    err.print(str(exc), markup=False)
    return typer.Exit(2)


def interrupted(exc: KeyboardInterrupt | None) -> int:
    """Say that the command was interrupted; its exit code (130 / 143)."""
    err.print(f"msketch: interrupted ({interrupts.name(exc)}); nothing was written",
              markup=False)
    return interrupts.exit_code()


def guarded(command: Callable[..., None]) -> Callable[..., None]:
    """A command that ends with one line and exit 130 / 143 when interrupted (Ctrl-C, SIGTERM)
    outside the stages that keep their work (the flow, the steady solve)."""

    @functools.wraps(command)
    def guarded_command(*args: Any, **kwargs: Any) -> None:
        try:
            command(*args, **kwargs)
        except KeyboardInterrupt as exc:
            raise typer.Exit(interrupted(exc)) from None

    return guarded_command


def allowed(paths: list[Path] | None) -> tuple[str, ...]:
    """The ``--allow-outside`` paths, absolute (a sweep's workers run elsewhere)."""
    return tuple(os.fspath(path.absolute()) for path in paths or ())


def interactive() -> bool:
    """Whether progress is drawn: stderr is a terminal, and not in CI."""
    return sys.stderr.isatty() and not os.environ.get("CI")


def strict_json(value: Any) -> str:
    """``value`` as strict JSON (RFC 8259): a number that is not finite (a result's NaN or
    inf) as null, anything else JSON does not know as its text."""
    def plain(v: Any) -> Any:
        if v is None or isinstance(v, (str, bool)):
            return v
        if isinstance(v, numbers.Integral):
            return int(v)
        if isinstance(v, numbers.Real):
            return float(v) if math.isfinite(v) else None
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items()}
        if hasattr(v, "tolist"):  # a numpy array or scalar
            return plain(v.tolist())
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return str(v)

    return json.dumps(plain(value), indent=2, allow_nan=False)


def note(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings (a discarded cache entry) as one line on stderr, no source line."""
    err.print(one_line(f"msketch: note: {message}"), markup=False)
