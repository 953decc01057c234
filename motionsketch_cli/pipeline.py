"""One call for the whole method: problem -> compiled -> flow -> controls.

``solve(problem)`` is what ``msketch solve`` runs; the stages stay usable on
their own (:func:`compile_problem`, :func:`solve_flow`, :func:`controls_for`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from . import limits
from .compiled import CompiledProblem, compile_problem
from .controllability import controllability
from .controls import Controls, controls_for, controls_of, follow
from .errors import ControllabilityError, ProblemValueError
from .flow import FlowResult, solve_flow, stationary
from .landing import Correction, correct_controls
from .problem import METHODS, Problem, SolverSettings, check_option
from .steady import SteadyResult, solve_steady


@dataclass(frozen=True)
class Solution:
    """Everything one solve produced.

    Attributes
    ----------
    problem : Problem
    compiled : CompiledProblem
        With the k the flow used.
    flow : FlowResult
        The GHF history (for ``steady``, the warm-up flow); ``flow.status`` says
        whether it reached its s_max.
    controls : Controls
        Controls of the plan, the followed path and the error table.
    steady : SteadyResult or None
        The Newton solve of ``steady`` and ``auto``.
    correction : Correction or None
        Controls landed exactly on the goal (``solver.correct``).
    corrected : Controls or None
        The corrected controls, their followed path and error table.
    method : str
        ``flow``, ``steady`` or ``auto``.
    """

    problem: Problem
    compiled: CompiledProblem
    flow: FlowResult
    controls: Controls
    steady: SteadyResult | None = None
    method: str = "flow"
    correction: Correction | None = None
    corrected: Controls | None = None

    @property
    def path(self) -> np.ndarray:
        """The plan: the Newton solution where it converged, else the flow's last curve."""
        if self.steady is not None and self.steady.converged:
            return self.steady.v
        return self.flow.path

    @property
    def status(self) -> str:
        if self.steady is not None and self.steady.interrupted:
            return "interrupted"
        if self.method == "steady" and not self.steady.converged:
            return "newton_failed"
        return self.flow.status

    @property
    def message(self) -> str:
        if self.steady is None:
            return self.flow.message
        if self.method != "auto" and not self.steady.converged:
            return f"{self.steady.message}; the plan is the warm-up flow's last curve"
        return f"{self.flow.message}; {self.steady.message}"

    @property
    def wall_time_s(self) -> float:
        """The solve alone: the flow, the Newton iterations and the correction."""
        return (self.flow.wall_time_s + (self.steady.wall_time_s if self.steady else 0.0)
                + (self.correction.wall_time_s if self.correction else 0.0))


def solve(
    problem: Problem,
    *,
    points: int | None = None,
    s_max: float | None = None,
    snapshots: int | None = None,
    method: str | None = None,
    correct: bool | None = None,
    k: float | None = None,
    compiled: CompiledProblem | None = None,
    force: bool = False,
    progress: Callable[[float], None] | None = None,
    on_snapshot: Callable[[float, np.ndarray], None] | None = None,
    max_memory: int | None = None,
) -> Solution:
    """Plan a motion for ``problem``: GHF from the sketch (eq. 9), then controls (eq. 13).

    Keyword arguments override the problem's ``solver`` settings and ``metric.k``
    (checked against the same ranges, :data:`limits.RANGES`).  ``max_memory``
    (bytes; default :func:`limits.max_memory`) bounds the solve's estimated
    memory (:func:`limits.solve_memory`), checked before anything is allocated.
    A flow that stops early still gives a :class:`Solution` (see ``status``).
    ``on_snapshot(s, v)`` receives the flow's curves as they are produced (e.g.
    :meth:`store.ResultWriter.append`); the Solution then keeps only the first
    and the last.

    Raises
    ------
    ProblemValueError
        An override out of range, or a solve that would need more memory than
        ``max_memory``.
    ControllabilityError
        If the Lie brackets (eq. 2) do not reach full rank along the sketch,
        unless ``force``.
    """
    if compiled is None:
        compiled = compile_problem(problem)
    settings = resolve_settings(problem, compiled.n, points=points, s_max=s_max,
                                snapshots=snapshots, method=method, correct=correct, k=k,
                                max_memory=max_memory)
    compiled = compiled.with_k(k)
    t = np.linspace(0.0, 1.0, settings.points)
    chow = controllability(compiled, compiled.sketch(t), t)
    if not chow.controllable and not force:
        where = "vector_fields" if compiled.fields_given else "constraints"
        raise ControllabilityError(f"{chow.summary()}; pass --force to solve anyway",
                                   source=problem.source, field=where,
                                   line=problem.line_of(where))
    steady = None
    if settings.method == "steady":
        steady = solve_steady(compiled, compiled.sketch(t), k_start=min(compiled.k,
                              settings.warm_k), warm_s=settings.warm_s)
        flow = _warm_up_flow(steady, compiled, settings, on_snapshot)
        if progress is not None:
            progress(float(flow.s[-1]))
    else:
        flow = solve_flow(compiled, settings, progress=progress, on_snapshot=on_snapshot)
        if settings.method == "auto" and flow.status == "finished":
            steady = solve_steady(compiled, flow.path)
    solution = Solution(problem=problem, compiled=compiled, flow=flow, controls=None,
                        steady=steady, method=settings.method)
    controls = controls_for(compiled, solution.path, flow.t)
    if not settings.correct or not np.isfinite(controls.followed).all():
        return replace(solution, controls=controls)
    correction = correct_controls(compiled, flow.t, controls.u, v=solution.path)
    # the error table of the landed controls comes from the tight integration, not the grid's
    followed, message = follow(compiled, flow.t, correction.u)
    corrected = controls_of(compiled, solution.path, flow.t, correction.u, followed, message)
    return replace(solution, controls=controls, correction=correction, corrected=corrected)


def resolve_settings(
    problem: Problem, n: int, *, points: int | None = None, s_max: float | None = None,
    snapshots: int | None = None, method: str | None = None, correct: bool | None = None,
    k: float | None = None, max_memory: int | None = None,
) -> SolverSettings:
    """The problem's solver settings with the overrides applied, every override checked
    against the file's own rules, and the solve's estimated memory against ``max_memory``
    (bytes; default :func:`limits.max_memory`) -- before anything is allocated.

    Raises
    ------
    ProblemValueError
        Naming the option (``--points``) or the field (``solver.points``).
    """
    if method is not None and method not in METHODS:
        raise ProblemValueError(f"expected one of {', '.join(METHODS)}, got `{method}`",
                                field="--method")
    for key, value, integer in (("solver.points", points, True), ("solver.s_max", s_max, False),
                                ("solver.snapshots", snapshots, True), ("metric.k", k, False)):
        check_option(key, value, integer=integer)
    settings = problem.solver.replace(points=points, s_max=s_max, snapshots=snapshots,
                                      method=method, correct=correct)
    need = limits.solve_memory(n, settings.points, settings.snapshots)
    limit = limits.max_memory() if max_memory is None else max_memory
    if need <= limit:
        return settings
    overridden = points is not None
    field = "--points" if overridden else "solver.points"
    raise ProblemValueError(
        f"the solve would need about {need / 2**30:.3g} GiB (N = {settings.points} points, "
        f"n = {n} states, {settings.snapshots} snapshots), more than the limit of "
        f"{limit / 2**30:.3g} GiB; use fewer points or snapshots, or raise the limit with "
        f"--max-memory or ${limits.MEMORY_ENV} (GiB)",
        source=None if overridden else problem.source, field=field,
        line=None if overridden else problem.line_of(field))


def _warm_up_flow(steady: SteadyResult, compiled: CompiledProblem, settings: SolverSettings,
                  on_snapshot: Callable[[float, np.ndarray], None] | None) -> FlowResult:
    """The warm-up's backward-Euler steps as the GHF history of a ``steady`` solve."""
    if on_snapshot is not None:
        for s, v in zip(steady.warm_s, steady.warm_v, strict=True):
            on_snapshot(float(s), v)
    kept = slice(None) if on_snapshot is None else [0, -1]
    t = np.linspace(0.0, 1.0, settings.points)
    status = "finished" if steady.warm_s[-1] >= settings.warm_s else "stalled"
    message = (f"warm-up: {steady.warm_steps} backward-Euler steps of the flow at "
               f"k = {steady.warm_k:g} to s = {steady.warm_s[-1]:.3g}")
    # as for the flow: a sketch that neither the warm-up nor Newton moves, and that is not
    # admissible, sits on a stationary point (Newton "converges" there at once)
    why = stationary(compiled, steady.warm_v[0], steady.v, t)
    if why:
        status, message = "stationary", why
    return FlowResult(
        t=t, s=steady.warm_s[kept], v=steady.warm_v[kept], status=status, message=message,
        k=compiled.k, settings=settings.replace(s_max=settings.warm_s),
        nfev=steady.warm_steps, njev=steady.warm_steps, nlu=steady.warm_steps,
        steps=len(steady.warm_s) - 1, wall_time_s=steady.warm_wall_time_s)
