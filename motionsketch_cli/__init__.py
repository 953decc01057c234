"""motionsketch: robot motion planning by the geometric heat flow (MotionSketch).

The pipeline, one stage a function::

    problem  = load_problem("problems/two_link_vertical.yaml")
    compiled = compile_problem(problem)                 # sympy -> numpy
    flow     = solve_flow(compiled, problem.solver)     # the GHF, eq. (9)
    controls = controls_for(compiled, flow.path, flow.t)  # eq. (13) + errors

or all at once with :func:`solve`, then :func:`write_result` / :func:`read_result`.
"""

__version__ = "0.1.0"

from .compiled import CompiledProblem, compile_problem  # noqa: E402
from .controls import Controls, ErrorTable, controls_for, extract_controls  # noqa: E402
from .errors import (  # noqa: E402
    GeometryError,
    OutputError,
    ProblemError,
    ProblemFileError,
    ProblemValueError,
)
from .flow import FlowResult, solve_flow  # noqa: E402
from .pipeline import Solution, solve  # noqa: E402
from .problem import Problem, SolverSettings, load_problem, problem_from_text  # noqa: E402
from .store import StoredResult, read_result, write_result  # noqa: E402

__all__ = [
    "CompiledProblem", "Controls", "ErrorTable", "FlowResult", "GeometryError", "OutputError",
    "Problem", "ProblemError", "ProblemFileError", "ProblemValueError", "Solution",
    "SolverSettings", "StoredResult", "__version__", "compile_problem", "controls_for",
    "extract_controls", "load_problem", "problem_from_text", "read_result", "solve",
    "solve_flow", "write_result",
]
