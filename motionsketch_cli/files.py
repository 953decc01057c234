"""Files named by the user or found in the cache, read without trusting them (the standard
library only): :func:`read_regular` reads only a regular file, opened without waiting (a
named pipe, ``/dev/stdin`` never block) and capped in size before its bytes are read (no
``/dev/zero`` read to the memory limit); :func:`inside` says whether a path, its symbolic
links followed, lies in one of some folders (a problem file's URDF beside it).

Its errors are :class:`OSError` (a missing file, a folder, a special file, one too large),
so that a caller that already turns a file it cannot read into its own one-line error
handles these the same way.
"""

from __future__ import annotations

import errno
import json
import os
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any


class NotRegularFile(OSError):
    """The path is a named pipe, a device or a socket: never read."""


class FileTooLarge(OSError):
    """The file is larger than the limit it is read with."""


def read_regular(path: str | os.PathLike, limit: int, *, follow: bool = True) -> bytes:
    """The bytes of the regular file at ``path``, at most ``limit`` of them.

    Opened with ``O_NONBLOCK`` (opening a named pipe does not wait for a writer), then
    checked by ``fstat`` on the open file (no race with a rename); ``follow`` False refuses
    a symbolic link (``O_NOFOLLOW``: what the program wrote itself, the cache's files).

    Raises
    ------
    FileNotFoundError, IsADirectoryError, NotRegularFile, FileTooLarge, OSError
        ``strerror`` says what, in words fit for a one-line error.
    """
    fd = _open_regular(path, limit, follow)
    try:
        chunks, size = [], 0
        while size <= limit:  # the file may grow while it is read: never past the limit
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    finally:
        os.close(fd)
    if size > limit:
        raise _too_large(path, limit)
    return b"".join(chunks)


def regular_stat(path: str | os.PathLike, limit: int) -> os.stat_result:
    """The ``fstat`` of the file :func:`read_regular` would read (its checks and errors),
    without reading it: what a cache keyed by the file's identity and times looks up."""
    fd = _open_regular(path, limit, True)
    try:
        return os.fstat(fd)
    finally:
        os.close(fd)


def _open_regular(path: str | os.PathLike, limit: int, follow: bool) -> int:
    """A descriptor of the regular file at ``path`` of at most ``limit`` bytes (the checks
    of :func:`read_regular`)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    fd = os.open(path, flags)
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise IsADirectoryError(errno.EISDIR, "is a folder", os.fspath(path))
        if not stat.S_ISREG(info.st_mode):
            raise NotRegularFile(errno.EINVAL, "not a regular file (a pipe, a device or a "
                                 "socket is never read)", os.fspath(path))
        if info.st_size > limit:
            raise _too_large(path, limit)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _too_large(path: str | os.PathLike, limit: int) -> FileTooLarge:
    size = f"{limit // 1024} KiB" if limit < 1 << 20 else f"{limit / 2**20:g} MiB"
    return FileTooLarge(errno.EFBIG, f"larger than {size}", os.fspath(path))


def inside(path: str | os.PathLike, folders: Iterable[str | os.PathLike]) -> bool:
    """Whether ``path``, with every symbolic link followed, is one of ``folders`` (a file
    named exactly) or lies under one of them (also with their links followed)."""
    real = Path(os.path.realpath(path))
    for folder in folders:
        base = Path(os.path.realpath(folder))
        if real == base or base in real.parents:
            return True
    return False


def cached_json(folder: Path | None, name: str, limit: int) -> Any:
    """The JSON a cache ``folder`` keeps as its file ``name`` (read by :func:`read_regular`,
    a link refused, at most ``limit`` bytes), or None: no folder, no such file, not JSON."""
    if folder is None:
        return None
    try:
        return json.loads(read_regular(folder / name, limit, follow=False))
    except (OSError, ValueError):
        return None


def keep_json(folder: Path | None, name: str, value: Any) -> None:
    """``value`` as JSON in the cache ``folder``'s file ``name``, written whole (a temporary
    file beside it, renamed; a new folder only the user can read, as the compile cache's);
    nothing where the folder cannot take it (a read-only cache)."""
    if folder is None:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        with tempfile.NamedTemporaryFile("w", dir=folder, delete=False, suffix=".tmp") as f:
            json.dump(value, f)
        os.replace(f.name, folder / name)
    except OSError:
        pass
