"""Libraries imported at their first use: a lazy import of another library, for speed.

A solve whose problem comes from the compile cache, a robot problem and ``msketch --help``
need no sympy, yet the modules that parse and compile expressions are imported on every
path (the package's own modules are imported at the top, never inside functions).  Those
modules hold sympy as ``sp = library("sympy")``: the name is there at import, sympy itself
is imported when an attribute is first asked for (``sp.Symbol``), and ``"sympy" in
sys.modules`` stays False until then.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any


class Library:
    """A module imported at the first attribute access (see the module docstring)."""

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def _load(self) -> ModuleType:
        if self._module is None:
            self._module = importlib.import_module(self._name)
        return self._module

    def __getattr__(self, attribute: str) -> Any:
        return getattr(self._load(), attribute)

    def __repr__(self) -> str:
        state = "imported" if self._module is not None else "not imported yet"
        return f"<library {self._name!r}, {state}>"


def library(name: str) -> Library:
    """The library ``name`` (``sympy``, ``mpmath``, ``sympy.printing.c``), imported at its
    first use."""
    return Library(name)
