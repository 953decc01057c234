"""The backend seam: how a family of models reads its sections of a problem file and builds
a :class:`model.base.Model` from them.

A backend is one folder under ``backends/`` and one line in the registry
(``backends/__init__.py``); it imports spec, model and native code, never another backend,
and no stage (the solvers, the controls) knows which one built the model they are handed.
Its contract test is ``tests/contract/test_backend.py``: every registered backend parses its
shipped problems, builds a model that passes the Model contract, and (where it caches) keys
the same problem to the same code.  Model: qpsolvers' registry of optional solvers.
"""

from __future__ import annotations

import importlib.util
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from motionsketch_cli.model.base import Model
    from motionsketch_cli.spec.problem import Problem
    from motionsketch_cli.spec.settings import NativeOptions
    from motionsketch_cli.spec.yaml import Fields


class Backend(ABC):
    """One family of models (see the module docstring).

    Implementers give :attr:`name`, :attr:`sections` (the top-level keys of a problem file
    that only this backend reads: the registry picks it by them), :meth:`parse` and
    :meth:`build`; a backend whose models are worth caching also :meth:`code_key`,
    :meth:`save` and :meth:`restore`; :attr:`requires` names optional dependencies.
    """

    #: The backend's name (``Problem.backend``).
    name: ClassVar[str]
    #: The top-level keys of a problem file only this backend reads.
    sections: ClassVar[tuple[str, ...]]
    #: Modules it needs that a plain install may lack, and the pip extra installing them.
    requires: ClassVar[tuple[str, ...]] = ()
    extra: ClassVar[str | None] = None

    def owns(self, data: dict) -> bool:
        """Whether a problem file's ``data`` is this backend's (it has one of its sections)."""
        return any(key in data for key in self.sections)

    def missing(self) -> list[str]:
        """The required modules that cannot be imported here (reported, never raised)."""
        return [name for name in self.requires if importlib.util.find_spec(name) is None]

    @property
    def install(self) -> str:
        """How to install what it needs (a line for an error message)."""
        return f"pip install 'motionsketch[{self.extra}]'" if self.extra else "pip install ."

    @abstractmethod
    def parse(self, fields: Fields, text: str, source: str) -> Problem:
        """The problem of a file's ``fields`` (this backend's spec as ``Problem.system``);
        raises :class:`errors.ProblemValueError` naming the field and its line."""

    @abstractmethod
    def build(self, problem: Problem, *, native: NativeOptions | None = None,
              lie_depth: int | None = None) -> Model:
        """The model of a problem this backend parsed; ``native`` says whether and where its
        C code may be built, ``lie_depth`` how deep the brackets of the controllability
        check go (None: the backend's default)."""

    def code_key(self, problem: Problem, lie_depth: int | None = None) -> list | None:
        """Plain data naming everything the model's code depends on, or None where the
        backend's models are not cached (the compile cache hashes it)."""
        return None

    def save(self, model: Model) -> dict[str, Any]:
        """The cache entry's body of a model (plain data; :meth:`restore` reads it)."""
        raise NotImplementedError(f"the {self.name} backend does not cache its models")

    def restore(self, body: dict[str, Any], native: NativeOptions | None = None) -> Model:
        """The model of a cache entry's ``body``; raises on anything wrong with it."""
        raise NotImplementedError(f"the {self.name} backend does not cache its models")

    def describe(self, problem: Problem, model: Model) -> list[str]:
        """What ``msketch check`` prints of the problem's geometry (its frame, its metric),
        line by line."""
        return []
