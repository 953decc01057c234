"""The package's version, from its installed metadata (pyproject.toml's), and the hash of
its source files (what the caches' entries are keyed by besides).

``__version__`` is read when first asked for (PEP 562): importing ``importlib.metadata``
takes 0.05 s, which a command that never writes a result should not pay.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path
from typing import Any


def __getattr__(name: str) -> Any:
    if name != "__version__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from importlib import metadata

    try:
        version = metadata.version("motionsketch")
    except metadata.PackageNotFoundError:  # a source tree that was never installed
        version = "0.0.0+unknown"
    globals()["__version__"] = version
    return version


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
