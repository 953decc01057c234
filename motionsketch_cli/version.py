"""The package's version, from its installed metadata (pyproject.toml's), and the hash of
its source files (what the caches' entries are keyed by besides)."""

from __future__ import annotations

import functools
import hashlib
from importlib import metadata
from pathlib import Path

try:
    __version__ = metadata.version("motionsketch")
except metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0.0.0+unknown"


def package_sources() -> list[Path]:
    """The package's source files, Python and C, in a fixed order."""
    package = Path(__file__).resolve().parent
    return sorted(p for p in package.rglob("*") if p.suffix in (".py", ".c", ".h"))


@functools.cache
def code_hash() -> str:
    """SHA-256 of the package's sources (:func:`package_sources`): the code that compiles and
    reads the caches' entries."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent
    for path in package_sources():
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()
