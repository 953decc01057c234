"""Files written whole or not at all: :func:`write_atomically` (the standard library only).

A result (:mod:`store`) and a sweep's ``summary.csv`` (:mod:`sweep`) are written through a
temporary file beside the target and renamed, so that no reader ever sees half a file and
a failed write leaves an existing file untouched.  Kept apart from :mod:`store` so that a
process that writes only text (a sweep's own process, while its workers solve) does not
import h5py and the solver (0.5 s of imports on the cores the workers use).
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path

from motionsketch_cli.errors import OutputError, display_path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether ``a`` and ``b`` name one file (links followed; a hard link too); a path that
    does not exist or cannot be resolved is no other file."""
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_target(path: Path, *, avoid: Iterable[tuple[str | os.PathLike, str]] = (),
                 hint: str = "give another name with `-o`", folder: bool = False) -> None:
    """Refuse, before any work, an output ``path`` that would destroy something: one of the
    inputs ``avoid`` (pairs of a path and what it is, e.g. ``(problem, "the problem file")``,
    compared with :func:`same_file`), a symbolic link (never followed: the file it points to
    may be anything, anywhere), a folder, or a pipe, a device or a socket.  Absent, or a
    regular file that is none of the inputs, it may be replaced.  With ``folder``, ``path``
    is a folder to write in: it must be one (or absent), and no link either.

    Raises
    ------
    OutputError
        Naming the path and what is wrong with it.
    """
    where = display_path(path)
    for other, what in avoid:
        if same_file(path, other):
            raise OutputError(f"is {what} `{display_path(other)}`; it is never overwritten: "
                              f"{hint}", source=where)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise OutputError(f"cannot write {'in this folder' if folder else 'at this path'}: "
                          f"{exc.strerror or exc}; {hint}", source=where) from None
    if stat.S_ISLNK(mode):
        raise OutputError(f"is a symbolic link; an output never follows one: {hint}",
                          source=where)
    if folder:
        if not stat.S_ISDIR(mode):
            raise OutputError(f"is not a folder; {hint}", source=where)
        return
    if stat.S_ISDIR(mode):
        raise OutputError(f"is a folder; {hint}", source=where)
    if not stat.S_ISREG(mode):
        raise OutputError(f"is not a regular file (a device, a pipe or a socket); it is never "
                          f"replaced: {hint}", source=where)


def output_beside(output: Path | None, result_file: Path, suffix: str) -> Path:
    """The file a command that reads ``result_file`` writes, ``-o`` its ``output``: default
    the result's name with ``suffix`` beside it, in a folder ``RESULT.SUFFIX``; checked
    before any work (:func:`check_target`: never the result itself, a link, a pipe)."""
    if output is None:
        output = result_file.with_suffix(suffix)
    elif output.is_dir() and not output.is_symlink():
        output = output / f"{result_file.stem}{suffix}"
    check_target(output, avoid=[(result_file, "the result file")],
                 hint="give another file with `-o`")
    return output


def write_atomically(path: Path, data: bytes | memoryview) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    The file gets the mode the umask gives (as ``open`` would); on any error the
    temporary file is removed and a previous file at ``path`` is untouched.  A symbolic
    link, a folder or a special file at ``path`` is refused (:func:`check_target`), again
    just before the rename: the rename would replace a link, never follow it, but what
    was planted there is not the program's to remove.

    Raises
    ------
    OutputError
        ``PATH: cannot write the result: REASON`` (a full disk, a quota, ...).
    """
    check_target(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:  # a folder that cannot hold a file (/proc/self, read-only, gone)
        raise OutputError(f"cannot write in the folder `{display_path(path.parent)}`: "
                          f"{exc.strerror or exc}", source=display_path(path)) from None
    try:
        try:
            os.fchmod(fd, 0o666 & ~_umask())
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        check_target(path)
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write the result: {exc.strerror or exc}",
                              source=display_path(path)) from None
        raise
