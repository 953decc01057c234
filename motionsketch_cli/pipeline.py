"""One call for the whole method: problem -> compiled -> flow -> controls.

``solve(problem)`` is what ``msketch solve`` runs; the stages stay usable on
their own (:func:`compile_problem`, :func:`solve_flow`, :func:`controls_for`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .compiled import CompiledProblem, compile_problem
from .controllability import controllability
from .controls import Controls, controls_for
from .errors import ControllabilityError
from .flow import FlowResult, solve_flow
from .problem import Problem


@dataclass(frozen=True)
class Solution:
    """Everything one solve produced.

    Attributes
    ----------
    problem : Problem
    compiled : CompiledProblem
        With the k the flow used.
    flow : FlowResult
        The GHF history; ``flow.status`` says whether it reached s_max.
    controls : Controls
        Controls of the last curve, the followed path and the error table.
    """

    problem: Problem
    compiled: CompiledProblem
    flow: FlowResult
    controls: Controls

    @property
    def status(self) -> str:
        return self.flow.status

    @property
    def message(self) -> str:
        return self.flow.message


def solve(
    problem: Problem,
    *,
    points: int | None = None,
    s_max: float | None = None,
    snapshots: int | None = None,
    k: float | None = None,
    compiled: CompiledProblem | None = None,
    force: bool = False,
    progress: Callable[[float], None] | None = None,
) -> Solution:
    """Plan a motion for ``problem``: GHF from the sketch (eq. 9), then controls (eq. 13).

    Keyword arguments override the problem's ``solver`` settings and ``metric.k``.
    A flow that stops early still gives a :class:`Solution` (see ``status``).

    Raises
    ------
    ControllabilityError
        If the Lie brackets (eq. 2) do not reach full rank along the sketch,
        unless ``force``.
    """
    settings = problem.solver.replace(points=points, s_max=s_max, snapshots=snapshots)
    if compiled is None:
        compiled = compile_problem(problem)
    compiled = compiled.with_k(k)
    t = np.linspace(0.0, 1.0, settings.points)
    chow = controllability(compiled, compiled.sketch(t), t)
    if not chow.controllable and not force:
        where = "vector_fields" if problem.vector_fields else "constraints"
        raise ControllabilityError(f"{chow.summary()}; pass --force to solve anyway",
                                   source=problem.source, field=where,
                                   line=problem.line_of(where))
    flow = solve_flow(compiled, settings, progress=progress)
    controls = controls_for(compiled, flow.path, flow.t)
    return Solution(problem=problem, compiled=compiled, flow=flow, controls=controls)
