"""The exceptions of motionsketch: one root, :class:`ProblemError`, and a few kinds.

Every error a user can cause (a bad problem file, an unwritable output path, a
metric that is singular on the sketch) is raised as a subclass of
:class:`ProblemError`.  Its text is one line, ``FILE:LINE: FIELD: message``,
so an editor can jump to it; only ``cli/app.py`` catches these and turns them into
exit code 2.
"""

from __future__ import annotations


class ProblemError(Exception):
    """A user-facing error, located in a file and a field where that is known.

    Parameters
    ----------
    message : str
        What is wrong, what was expected and, where possible, a fix.
    source : str, optional
        The file the error is about (problem YAML, output HDF5).
    field : str, optional
        Dotted path of the offending field, e.g. ``constraints.holonomic[2]``.
    line : int, optional
        1-based line of that field in ``source``, where the YAML parser gives it.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | None = None,
        field: str | None = None,
        line: int | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.source = source
        self.field = field
        self.line = line

    def located(self, source: str) -> ProblemError:
        """Return this error with ``source`` filled in if it had none."""
        if self.source is None:
            self.source = source
        return self

    def __str__(self) -> str:
        where = ""
        if self.source:
            where = f"{self.source}:{self.line}: " if self.line else f"{self.source}: "
        field = f"`{self.field}`: " if self.field else ""
        return one_line(f"{where}{field}{self.message}")


class ProblemFileError(ProblemError):
    """The problem file cannot be read or is not valid YAML."""


class ProblemValueError(ProblemError):
    """A field of the problem file is missing, of the wrong kind, or inconsistent."""


class GeometryError(ProblemError):
    """The constraints do not give a usable metric (F = [F_c F_f] singular, F_f^T F_c != 0)."""


class ControllabilityError(ProblemError):
    """The Lie brackets do not reach full rank along the sketch (Chow's condition fails)."""


class OutputError(ProblemError):
    """An output or result file cannot be written or read."""


class CacheWarning(UserWarning):
    """A compile-cache entry was damaged or foreign and has been discarded (one line)."""


def shorten(value: object, width: int = 60) -> str:
    """``str(value)`` cut to ``width`` characters, for quoting user input in one-line errors."""
    text = " ".join(str(value).split())
    return text if len(text) <= width else text[: width - 3] + "..."


def display_path(path: object) -> str:
    """A path as printable text: bytes that are not UTF-8 (a file name from another system)
    are shown as backslash escapes instead of breaking the message or the result file."""
    import os

    text = os.fsdecode(path) if isinstance(path, (str, bytes, os.PathLike)) else str(path)
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def one_line(text: str) -> str:
    """``text`` with newlines and other unprintable characters escaped (``\\n``), so that an
    error quoting user input stays one line."""
    return printable(text)


def printable(text: object, *, keep: str = "") -> str:
    """Text taken from a file (a result's attributes, a summary.csv cell, a URDF's frame
    names), safe to show on a terminal: every character that is not printable -- ESC and
    the other C0 and C1 controls, newlines, bidirectional overrides -- shown as its escape
    (``\\x1b``, ``\\n``, ``\\u202e``), so that no file can move the cursor, clear the
    screen or paint a report of its own.  The characters of ``keep`` (a description's
    newlines) are left as they are.  The one helper every string from a file goes through
    before it reaches the screen; rich markup is escaped apart, where rich prints it."""
    return "".join(c if c.isprintable() or c in keep else repr(c)[1:-1] for c in str(text))
