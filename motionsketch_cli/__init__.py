"""motionsketch: robot motion planning by the geometric heat flow (MotionSketch).

The pipeline, one stage a function::

    problem  = load_problem("problems/two_link_vertical.yaml")
    compiled = compile_problem(problem)                 # sympy -> numpy
    flow     = solve_flow(compiled, problem.solver)     # the GHF, eq. (9)
    controls = controls_for(compiled, flow.path, flow.t)  # eq. (13) + errors

or all at once with :func:`solve`, then :func:`write_result` / :func:`read_result`.

The names below are imported on first use (PEP 562), so that ``msketch`` starts,
and installs its signal handlers, before numpy, scipy and h5py are loaded.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_EXPORTS = {
    "CompiledProblem": "backends.symbolic.generated", "compile_problem": "backends.symbolic.generated",
    "Controls": "controls.follow", "ErrorTable": "controls.follow", "controls_for": "controls.follow",
    "extract_controls": "controls.follow",
    "GeometryError": "errors", "OutputError": "errors", "ProblemError": "errors",
    "ProblemFileError": "errors", "ProblemValueError": "errors",
    "FlowResult": "solvers.flow", "solve_flow": "solvers.flow",
    "Solution": "pipeline", "solve": "pipeline",
    "Problem": "spec.problem", "SolverSettings": "spec.problem", "load_problem": "spec.problem",
    "problem_from_text": "spec.problem",
    "StoredResult": "io.store", "read_result": "io.store", "write_result": "io.store",
}  # fmt: skip

__all__ = sorted([*_EXPORTS, "__version__"])


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
