"""The package's version, from its installed metadata (pyproject.toml's)."""

from __future__ import annotations

from importlib import metadata

try:
    __version__ = metadata.version("motionsketch")
except metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0.0.0+unknown"
