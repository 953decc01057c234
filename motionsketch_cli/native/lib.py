"""Native code that knows no model: the C sources shipped with the package, their build into
shared libraries in a folder it is handed, and what ctypes calls need (arenas of memory,
BLAS and LAPACK's routines as scipy exports them).

The C sources are real files (``native/c/*.c``, package data; compiled with ``-Wall
-Werror`` by the tests); a library is the concatenation of some of them with a generated
table (:func:`source`).  A library lives in the folder it is handed (the compile cache's
``native/``), named by the SHA-256 of its C text, the compiler and its flags, with the
SHA-256 of the library's bytes beside it: a library that fails that check (a torn or altered
file) is rebuilt, never loaded.  No compiler, a failing or slow build
(:data:`BUILD_TIMEOUT`): the caller's numpy path serves.  The C text holds nothing of a
problem file but numbers and the functions of the expression language, printed by sympy: no
user text reaches the compiler.
"""

from __future__ import annotations

import atexit
import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.files import read_regular

#: Compiler flags (no -ffast-math: IEEE arithmetic, as numpy's).  -O1, not -O2: half the
#: compile (the rail's projector library 0.49 -> 0.24 s, a first solve's wait for it), and the
#: same numbers to the bit and the same speed within the machine's noise on the shipped
#: problems measured (the rail, the vertical arm, the Panda's line, the parallel park; steady
#: and flow).
FLAGS = ("-O1", "-shared", "-fPIC", "-std=c99")
#: Seconds a build may take before the numpy path is used instead.
BUILD_TIMEOUT = 120.0
#: The largest library (and digest file) read back from the folder to check its digest: what
#: is there may be anything (a pipe, a link to /dev/zero), and is then rebuilt.
LIBRARY_BYTES, DIGEST_BYTES = 256 * 2**20, 4096
#: The folder of the C sources.
SOURCES = Path(__file__).resolve().parent / "c"
INT = ctypes.c_int
PTR = ctypes.c_void_p


@functools.cache
def source(*names: str) -> str:
    """The C sources ``names`` (files of :data:`SOURCES`), concatenated in that order."""
    return "".join((SOURCES / name).read_text(encoding="utf-8") for name in names)


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


@functools.cache
def _version(cc: str) -> str:
    try:
        done = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return cc
    return (done.stdout.splitlines() or [cc])[0].strip()


def compiler_version(enabled: bool = True) -> str | None:
    """The first line of the C compiler's ``--version``, or None where native code is off
    (``enabled`` False) or no compiler is found (what decides the native terms' last
    bits)."""
    cc = _compiler() if enabled else None
    return None if cc is None else _version(cc)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def library(code: str, folder: Path | None) -> ctypes.CDLL | None:
    """The shared library of the C text ``code``, built or taken from ``folder`` (the compile
    cache's ``native/``, handed by the caller); with ``folder`` None built in a temporary
    folder and removed once loaded (the loaded library outlives its file).  None where no
    compiler is found or the build fails (then the numpy path is used).  Once a process per
    code and folder; a build :func:`build_in_background` started is waited for."""
    if folder is None:
        return _transient(code)
    with _building(code, folder):
        return _built(code, folder)


def build_in_background(code: str, folder: Path | None) -> None:
    """Start :func:`library` of ``code`` in ``folder`` on a thread of its own (the C
    compiler runs beside the interpreter: a first solve's 0.1-0.3 s builds overlap its
    imports and its set-up, on a second core), once a process per code and folder; the
    :func:`library` call that needs it waits for it.  Nothing without a folder (a transient
    build is removed once loaded: it would be built again)."""
    if folder is None:
        return
    with _locks_lock:
        if (code, folder) in _started:
            return
        _started.add((code, folder))
        if not _running:
            atexit.register(_finish_builds)
        build = threading.Thread(target=library, args=(code, folder), name="msketch-cc",
                                 daemon=True)
        _running.append(build)
    build.start()


_locks_lock = threading.Lock()
_locks: dict[tuple[str, Path], threading.Lock] = {}
_started: set[tuple[str, Path]] = set()
_running: list[threading.Thread] = []
#: Seconds the interpreter's exit waits, in all, for the builds still running (a command that
#: stopped before it needed them: their libraries land in the folder, no compiler is left
#: running with its temporary folder behind).
EXIT_WAIT = 10.0


def _finish_builds() -> None:
    """At the interpreter's exit: the background builds still running waited for, at most
    :data:`EXIT_WAIT` in all."""
    deadline = time.monotonic() + EXIT_WAIT
    for build in list(_running):
        build.join(max(0.0, deadline - time.monotonic()))


def _building(code: str, folder: Path) -> threading.Lock:
    """The lock one build of ``code`` in ``folder`` holds (a second caller waits for it,
    then finds it in :func:`_built`'s cache)."""
    with _locks_lock:
        return _locks.setdefault((code, folder), threading.Lock())


@functools.lru_cache(maxsize=64)
def _built(code: str, folder: Path) -> ctypes.CDLL | None:
    return _build_in(code, folder)


@functools.lru_cache(maxsize=64)
def _transient(code: str) -> ctypes.CDLL | None:
    with tempfile.TemporaryDirectory() as folder:
        return _build_in(code, Path(folder))


def _build_in(code: str, folder: Path) -> ctypes.CDLL | None:
    """The library of ``code`` in ``folder``: loaded where it is there with its digest,
    else built there."""
    cc = _compiler()
    if cc is None:
        return None
    name = _sha("\0".join((code, cc, *FLAGS)).encode())[:32]
    lib, check = folder / f"{name}.so", folder / f"{name}.sha256"
    try:
        if _intact(lib, check):
            return ctypes.CDLL(str(lib))
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        # (a folder removed here, not by TemporaryDirectory's finalizer: at the interpreter's
        # exit that runs before the wait for a background build, and took its folder away)
        tmp = Path(tempfile.mkdtemp(dir=folder))
        try:
            c_file, built = tmp / "terms.c", tmp / "terms.so"
            c_file.write_text(code)
            subprocess.run([cc, *FLAGS, "-o", str(built), str(c_file), "-lm"],
                           check=True, capture_output=True, timeout=BUILD_TIMEOUT)
            (tmp / "sha256").write_text(_sha(built.read_bytes()) + "\n")
            # atomic: a reader sees the old files or the whole new ones (and a library that
            # does not match its recorded digest is rebuilt, never loaded)
            os.replace(built, lib)
            os.replace(tmp / "sha256", check)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return ctypes.CDLL(str(lib))
    except (OSError, subprocess.SubprocessError):
        return None


def _intact(lib: Path, check: Path) -> bool:
    """Whether ``lib`` is there with the digest recorded in ``check``: both regular files
    (not links: what this module writes is never one), read capped and without waiting."""
    try:
        recorded = read_regular(check, DIGEST_BYTES, follow=False).decode("ascii").strip()
        return recorded == _sha(read_regular(lib, LIBRARY_BYTES, follow=False))
    except (OSError, UnicodeDecodeError):
        return False


class Arena:
    """One block of memory per point count holding a native call's inputs, outputs and
    scratch, its address taken once: numpy's ``.ctypes`` costs 3 us a use, more than the
    call itself on 16 nodes.  The inputs are copied in and the outputs out in one piece
    (the caller owns what it gets), under a lock (a model may serve several threads)."""

    def __init__(self, size: Callable[[int], int]) -> None:
        self._size, self._blocks = size, {}
        self.lock = threading.Lock()

    def block(self, M: int) -> tuple[np.ndarray, int]:
        """The block for M points and its address (the last 8 point counts are kept)."""
        block, at, _ = self._entry(M)
        return block, at

    def addresses(self, M: int, layout: Callable[[int, int], tuple]
                  ) -> tuple[np.ndarray, tuple]:
        """The block for M points and ``layout(M, at)`` of its address ``at`` -- a call's
        arguments that point into it --, worked out once while the block lives (a Newton
        step's 14 offsets were 2.5 of its ~60 us); ``layout`` is the key (one per call)."""
        block, at, layouts = self._entry(M)
        found = layouts.get(layout)
        if found is None:
            found = layouts[layout] = layout(M, at)
        return block, found

    def _entry(self, M: int) -> tuple[np.ndarray, int, dict]:
        found = self._blocks.get(M)
        if found is None:
            if len(self._blocks) >= 8:
                self._blocks.pop(next(iter(self._blocks)))
            block = np.empty(self._size(M))
            found = self._blocks[M] = (block, block.ctypes.data, {})
        return found


@functools.cache
def lapack(name: str) -> int:
    """The address of LAPACK's ``name`` as scipy exports it (``scipy.linalg.cython_lapack``:
    the same routine its wrappers call), for C to call."""
    from scipy.linalg import cython_lapack

    return exported(cython_lapack.__pyx_capi__[name])


@functools.cache
def blas(name: str) -> int:
    """The address of BLAS's ``name`` as scipy exports it (``scipy.linalg.cython_blas``)."""
    from scipy.linalg import cython_blas

    return exported(cython_blas.__pyx_capi__[name])


def exported(capsule: Any) -> int:
    """The function pointer a Cython module exports in ``capsule``."""
    # prototypes of their own: the shared ctypes.pythonapi functions keep their argtypes
    api = ctypes.pythonapi
    get_name = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(("PyCapsule_GetName", api))
    get_pointer = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object, ctypes.c_char_p)(
        ("PyCapsule_GetPointer", api))
    return get_pointer(capsule, get_name(capsule))


