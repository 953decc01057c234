"""motionsketch: robot motion planning by the geometric heat flow (MotionSketch).

The pipeline, one stage a function::

    problem  = load_problem("problems/two_link_vertical.yaml")   # YAML -> Problem
    solution = solve(problem)                # model, GHF (eq. 9), controls (eq. 13), landing
    write_result("results/two_link_vertical.h5", solution)        # HDF5
    result   = read_result("results/two_link_vertical.h5")

or stage by stage: :func:`compile_problem` (the problem's :class:`Model`),
:func:`solve_flow`, :func:`controls_for`.  The seams a new family plugs into are exported
too: :class:`Model`, :class:`ControlSystem`, :class:`Lagrangian`.

The names below are imported on first use (PEP 562), so that ``msketch`` starts,
and installs its signal handlers, before numpy, scipy and h5py are loaded.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Public name -> the module that defines it.
_EXPORTS = {
    "load_problem": "load", "problem_from_text": "load", "compile_problem": "load",
    "solve": "pipeline", "Solution": "solution",
    "Problem": "spec.problem", "SolverSettings": "spec.solver",
    "Settings": "spec.settings", "resolve_settings": "spec.settings",
    "Status": "status",
    "Model": "model.base", "ControlSystem": "systems", "Lagrangian": "lagrangian",
    "CompiledProblem": "backends.symbolic.generated",
    "GeneratedModel": "backends.symbolic.generated",
    "Controls": "controls.follow", "controls_for": "controls.follow",
    "extract_controls": "controls.follow", "ErrorTable": "controls.table",
    "FlowResult": "solvers.flow", "solve_flow": "solvers.flow",
    "GeometryError": "errors", "OutputError": "errors", "ProblemError": "errors",
    "ProblemFileError": "errors", "ProblemValueError": "errors",
    "StoredResult": "io.store", "read_result": "io.store", "write_result": "io.store",
    "__version__": "version",
}  # fmt: skip

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
