"""The backends: implementations of :class:`motionsketch_cli.model.base.Model`, one folder
each, behind this registry.

A problem file belongs to the backend that owns one of its top-level sections (a robot's
``robot:``), else to the default, the symbolic backend (:func:`backend_for`).  Adding a
backend is its folder (a :class:`base.Backend` subclass and its models) and one line in
:data:`BACKENDS`; an optional dependency it lacks is reported as its own error, naming the
extra to install (:meth:`base.Backend.missing`).
"""

from __future__ import annotations

from motionsketch_cli.backends.base import Backend
from motionsketch_cli.backends.pinocchio.backend import PinocchioBackend
from motionsketch_cli.backends.symbolic.backend import SymbolicBackend

#: The registry: name -> backend.  The first is the default.
BACKENDS: dict[str, Backend] = {
    "symbolic": SymbolicBackend(),
    "pinocchio": PinocchioBackend(),
}
DEFAULT = "symbolic"


def backend_for(data: dict) -> Backend:
    """The backend of a problem file's ``data``: the one owning one of its sections, else
    the default."""
    for name, backend in BACKENDS.items():
        if name != DEFAULT and backend.owns(data):
            return backend
    return BACKENDS[DEFAULT]


def backend(name: str) -> Backend:
    """The registered backend ``name`` (``Problem.backend``)."""
    return BACKENDS[name]
