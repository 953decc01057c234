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
import sys
import types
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


class _StandIn(types.ModuleType):
    """A module imported at the first attribute asked of it (:func:`importing`)."""

    def __getattr__(self, attribute: str) -> Any:
        if sys.modules.get(self.__name__) is self:  # asked while the library is imported
            del sys.modules[self.__name__]
        return getattr(importlib.import_module(self.__name__), attribute)


def importing(name: str, *, deferring: tuple[str, ...]) -> ModuleType:
    """The library ``name``, imported without the modules ``deferring`` that it imports at
    its top but that the package never uses through it (toppra imports matplotlib.pyplot for
    its plots: 0.4 s with matplotlib itself): while ``name`` is imported, ``sys.modules``
    holds a stand-in for each (a package's stand-in holding its deferred submodules') that
    imports the real module at its first use, and is taken out after, so that any later
    import of them is the real module's.  Modules already imported are left as they are."""
    if name in sys.modules:
        return sys.modules[name]
    stand_ins = {m: _StandIn(m) for m in deferring if m not in sys.modules}
    attached = []  # (a real parent, the name): its attribute while ``name`` is imported
    for module, stand_in in stand_ins.items():
        parent, _, child = module.rpartition(".")
        if parent in stand_ins:
            setattr(stand_ins[parent], child, stand_in)
        elif parent in sys.modules and child not in vars(sys.modules[parent]):
            # (numpy 2 imports a submodule where its name is asked of numpy, by ``import
            # numpy.ma as ma``: without the attribute that would ask numpy again, forever)
            setattr(sys.modules[parent], child, stand_in)
            attached.append((sys.modules[parent], child, stand_in))
    sys.modules.update(stand_ins)
    try:
        return importlib.import_module(name)
    finally:
        for module, stand_in in stand_ins.items():
            if sys.modules.get(module) is stand_in:
                del sys.modules[module]
        for parent, child, stand_in in attached:
            if vars(parent).get(child) is stand_in:
                delattr(parent, child)


#: numpy's submodules that scipy's array-API layer asks for at its import, which scipy.linalg
#: (and every scipy package) makes -- it copies every public name of numpy, and numpy 2
#: imports a submodule when its name is asked for -- but that no solve uses: f2py (with the
#: charset detection it imports), the masked arrays and the test helpers, 0.08-0.13 s of the
#: first scipy import (numpy 2.4, scipy 1.17; numpy.random scipy uses at its import).
NUMPY_EXTRAS = ("numpy.f2py", "numpy.ma", "numpy.testing")


def import_scipy() -> ModuleType:
    """scipy.linalg, imported without :data:`NUMPY_EXTRAS` (:func:`importing`): scipy's copy
    of numpy's names holds stand-ins for them, and numpy's own stay as they were (imported at
    their first use, as before).  ``msketch solve`` calls it before its work."""
    return importing("scipy.linalg", deferring=NUMPY_EXTRAS)
