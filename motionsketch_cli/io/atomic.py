"""Files written whole or not at all: :func:`write_atomically` (the standard library only).

A result (:mod:`store`) and a sweep's ``summary.csv`` (:mod:`sweep`) are written through a
temporary file beside the target and renamed, so that no reader ever sees half a file and
a failed write leaves an existing file untouched.  Kept apart from :mod:`store` so that a
process that writes only text (a sweep's own process, while its workers solve) does not
import h5py and the solver (0.5 s of imports on the cores the workers use).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from motionsketch_cli.errors import OutputError, display_path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomically(path: Path, data: bytes | memoryview) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    The file gets the mode the umask gives (as ``open`` would); on any error the
    temporary file is removed and a previous file at ``path`` is untouched.

    Raises
    ------
    OutputError
        ``PATH: cannot write the result: REASON`` (a full disk, a quota, ...).
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        try:
            os.fchmod(fd, 0o666 & ~_umask())
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write the result: {exc.strerror or exc}",
                              source=display_path(path)) from None
        raise
