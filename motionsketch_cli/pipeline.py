"""One call for the whole method: problem -> model -> flow / steady solve -> controls.

``solve(problem)`` is what ``msketch solve`` runs; the stages stay usable on
their own (:func:`compile_problem`, :func:`solve_flow`, :func:`solve_steady`,
:func:`controls_for`, :func:`correct_controls`).  The stages see the problem's
geometry only through the :class:`model.Model` protocol, what moves the robot
through a :class:`systems.ControlSystem` and what the flow minimises through a
:class:`lagrangian.Lagrangian`; how their statuses combine is
:func:`status.combine`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from motionsketch_cli.backends.symbolic.generated import CompiledProblem, compile_problem, verify
from motionsketch_cli.controllability import controllability
from motionsketch_cli.controls.follow import (
    Controls,
    controls_for,
    controls_of,
    extract_controls,
    follow_controls,
)
from motionsketch_cli.controls.follow import energy as energy_of
from motionsketch_cli.controls.landing import (
    FREE_RCOND,
    GRAMIAN_RCOND,
    Correction,
    correct_controls,
    land_on_nodes,
)
from motionsketch_cli.discretise import chebyshev
from motionsketch_cli.errors import ControllabilityError
from motionsketch_cli.lagrangian import Lagrangian, lagrangian_for
from motionsketch_cli.solvers.flow import FlowResult, solve_flow, stationary
from motionsketch_cli.solvers.steady import (
    Spectral,
    SteadyResult,
    solve_on_nodes,
    solve_steady,
    solve_steady_coarse_first,
)
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.spec.settings import Settings, resolve_settings
from motionsketch_cli.status import Status, combine
from motionsketch_cli.systems import ControlSystem, control_system
from motionsketch_cli.threads import with_limited_blas


@dataclass(frozen=True)
class Solution:
    """Everything one solve produced.

    Attributes
    ----------
    problem : Problem
    compiled : CompiledProblem
        The model (the problem's geometry as generated code).
    settings : Settings
        What the solve was asked for, resolved (k, the grid, the method, options).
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
    system : ControlSystem
        What the controls drive (fields, or the projector).
    terms : str
        How the geodesic terms were evaluated: ``native`` (compiled C, :mod:`native`) or
        ``numpy``.
    """

    problem: Problem
    compiled: CompiledProblem
    settings: Settings
    flow: FlowResult
    controls: Controls
    system: ControlSystem
    steady: SteadyResult | None = None
    correction: Correction | None = None
    corrected: Controls | None = None
    spectral: Spectral | None = None
    terms: str = "numpy"

    @property
    def method(self) -> str:
        return self.settings.method

    @property
    def path(self) -> np.ndarray:
        """The plan on the grid t: the Newton solution where it converged (a Chebyshev
        solve's polynomial evaluated there), else the flow's last curve."""
        if self.steady is not None and self.steady.converged:
            if self.spectral is not None:
                return self.spectral.on(self.flow.t)[0]
            return self.steady.v
        return self.flow.path

    @property
    def status(self) -> Status:
        """The solve's status from its stages' (the table of :mod:`status`)."""
        return combine(self.method, self.flow.status,
                       None if self.steady is None else self.steady.status,
                       # under-resolved where the adaptive nodes reached their cap; nodes
                       # given by the user are their choice (the message gives the tail)
                       self.spectral is None or self.spectral.resolved
                       or not self.spectral.adaptive,
                       collides=self.clearance < 0)

    @property
    def clearance(self) -> float:
        """The least clearance to the obstacles of the delivered path: the followed one of
        the landed controls, else of the GHF controls (+inf without obstacles, or before the
        controls are integrated)."""
        delivered = self.corrected or self.controls
        return float(delivered.errors.min_clearance) if delivered is not None else np.inf

    @property
    def message(self) -> str:
        text = self._stages_message
        if self.clearance < 0:
            which = "landed" if self.corrected is not None else "GHF"
            text += (f"; the {which} controls drive the path {-self.clearance:.3g} into an "
                     "obstacle (min_clearance < 0)")
        return text

    @property
    def _stages_message(self) -> str:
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

    @property
    def stats(self) -> dict[str, Any]:
        """Every stage's counts and times, under the names the result file stores."""
        out: dict[str, Any] = dict(self.flow.stats)
        for stage in (self.steady, self.correction, self.spectral):
            if stage is not None:
                out.update(stage.stats)
        if self.steady is not None and self.spectral is None:
            out["discretisation"] = "differences"
        out["geodesic_terms"] = self.terms
        return out


@with_limited_blas
def solve(
    problem: Problem,
    *,
    points: int | None = None,
    s_max: float | None = None,
    snapshots: int | None = None,
    method: str | None = None,
    correct: bool | None = None,
    k: float | None = None,
    discretisation: str | None = None,
    nodes: int | None = None,
    compiled: CompiledProblem | None = None,
    settings: Settings | None = None,
    force: bool = False,
    progress: Callable[[float], None] | None = None,
    on_snapshot: Callable[[float, np.ndarray], None] | None = None,
    max_memory: int | None = None,
) -> Solution:
    """Plan a motion for ``problem``: GHF from the sketch (eq. 9), then controls (eq. 13).

    Keyword arguments override the problem's ``solver`` settings and ``metric.k``
    (checked against the same ranges, :data:`limits.RANGES`), or ``settings``
    gives them resolved already (:func:`settings.resolve_settings`).  ``max_memory``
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
        compiled = compile_problem(problem, check=False)
    if settings is None:
        settings = resolve_settings(problem, compiled.n, points=points, s_max=s_max,
                                    snapshots=snapshots, method=method, correct=correct, k=k,
                                    max_memory=max_memory, discretisation=discretisation,
                                    nodes=nodes)
    verify(compiled, problem, settings.points)  # on the grid actually used
    t = settings.t
    sketch = compiled.sketch(t)
    # the ends exactly (the sketch passes through them only to 1e-9, or to rounding)
    sketch[0], sketch[-1] = problem.start, problem.goal
    system = control_system(compiled)
    lagrangian = lagrangian_for(compiled)
    chow = controllability(compiled, system, sketch, t)
    if not chow.controllable and not force:
        where = "vector_fields" if compiled.fields_given else "constraints"
        raise ControllabilityError(f"{chow.summary()}; pass --force to solve anyway",
                                   source=problem.source, field=where,
                                   line=problem.line_of(where))
    if settings.method == "steady" and settings.steady.discretisation == "chebyshev":
        flow, steady, spectral = _plan_on_nodes(compiled, lagrangian, problem, settings,
                                                on_snapshot)
        if progress is not None:
            progress(float(flow.s[-1]))
    else:
        flow, steady = _plan(compiled, lagrangian, sketch, settings, progress, on_snapshot)
        spectral = None
    solution = Solution(problem=problem, compiled=compiled, settings=settings, flow=flow,
                        controls=None, system=system, steady=steady, spectral=spectral,
                        terms="numpy" if getattr(lagrangian, "native", None) is None
                        else "native")
    exact = spectral.on if spectral is not None and steady.converged else None
    controls = controls_for(system, compiled, solution.path, t, k=settings.k,
                            obstacles=problem.obstacles, exact=exact)
    if not settings.correct or not np.isfinite(controls.followed).all():
        return replace(solution, controls=controls)
    correction, control, u = _land(system, compiled, spectral if exact else None, t,
                                   controls.u, solution.path, settings.landing,
                                   settings.landing_points)
    plan = solution.path
    # the error table of the landed controls comes from the tight integration, not the grid's
    followed, message, error = follow_controls(system, compiled, t, control, plan[0])
    corrected = controls_of(system, compiled, plan, t, u, followed, message,
                            k=settings.k, obstacles=problem.obstacles, integration_error=error)
    return replace(solution, controls=controls, correction=correction, corrected=corrected)


def _plan_on_nodes(model: CompiledProblem, lagrangian: Lagrangian, problem: Problem,
                   settings: Settings, on_snapshot: Callable[[float, np.ndarray], None] | None
                   ) -> tuple[FlowResult, SteadyResult, Spectral]:
    """The steady solve on Chebyshev nodes (:func:`steady.solve_on_nodes`), with its warm-up
    reported on the grid t as the flow's history."""
    def sketch(t: np.ndarray) -> np.ndarray:
        v = model.sketch(t)
        v[0], v[-1] = problem.start, problem.goal
        return v

    k = settings.k
    steady, spectral = solve_on_nodes(
        model, sketch, k=k, k_start=min(k, settings.steady.warm_k),
        warm_s=settings.steady.warm_s, lagrangian=lagrangian, nodes=settings.steady.nodes,
        warm_ds_max=settings.steady.warm_ds_max, warm_ds0=settings.steady.warm_ds0,
        natural=settings.steady.natural)
    # the warm-up ran on the first nodes: its curves are polynomials too
    first = chebyshev.interpolation(spectral.tried[0], settings.t)
    on_t = replace(steady, warm_v=np.einsum("ij,sjk->sik", first, steady.warm_v))
    flow = _warm_up_flow(on_t, model, settings, on_snapshot, plan=spectral.on(settings.t)[0])
    return flow, steady, spectral


def _land(system: ControlSystem, model: CompiledProblem, spectral: Spectral | None,
          t: np.ndarray, u: np.ndarray, plan: np.ndarray, objective: str, points: int = 0
          ) -> tuple[Correction, Any, np.ndarray]:
    """The landed controls: (correction, the control applied -- a function of t on nodes,
    else its values on t --, its values on t).

    An ``energy`` landing (:func:`landing.correct_controls`) is tried beside the least
    change and kept where it lands with less energy: its fixed-point steps can wander off
    on an unstable system, and then the least change is what the user gets.

    With ``points`` above the grid's (``solver.landing_points``, a plan on differences),
    the landing runs on that many points, from the plan's cubic spline and the controls
    extracted there: its steps are what limits an unstable system's landed error (a system
    with drift lands with extrapolated steps, O(h^5): the double pendulum's exact miss is
    5.6e-5 on 600 points, 4.2e-7 on 1600, 5.7e-9 on 3200); the control applied is the
    spline of the landed values."""
    # a system with drift has no holonomic constraints: its Gramian is regular, but an
    # unstable system's is ill-conditioned (:data:`landing.FREE_RCOND`)
    drift = bool(getattr(model, "has_drift", False))
    rcond = FREE_RCOND if drift else GRAMIAN_RCOND

    from scipy.interpolate import CubicSpline

    fine = spectral is None and points > len(t)
    if fine:
        t_land = np.linspace(0.0, 1.0, points)
        plan_land = CubicSpline(t, plan, axis=0)(t_land)
        plan_land[0], plan_land[-1] = plan[0], plan[-1]
        u_land = extract_controls(system, plan_land, t_land)
    else:
        t_land, plan_land, u_land = t, plan, u

    def once(how: str) -> tuple[Correction, Any, np.ndarray]:
        if spectral is not None:
            correction, control = _land_on_nodes(system, spectral, how, rcond)
            return correction, control, control(t)
        correction = correct_controls(system, t_land, u_land, start=plan[0], goal=plan[-1],
                                      v=plan_land, objective=how, rcond=rcond,
                                      extrapolate=drift)
        if fine:
            control = CubicSpline(t_land, correction.u, axis=0)
            return correction, control, control(t)
        return correction, correction.u, correction.u

    change = once("change")
    if objective != "energy":
        return change
    energy = once("energy")
    kept = energy if energy[0].converged and (
        not change[0].converged or energy_of(energy[2], t, simpson_rule=True)
        < energy_of(change[2], t, simpson_rule=True)) else change
    # the time of both landings: both were run to choose
    both = change[0].wall_time_s + energy[0].wall_time_s
    return replace(kept[0], wall_time_s=both), kept[1], kept[2]


def _land_on_nodes(system: ControlSystem, spectral: Spectral, objective: str = "change",
                   rcond: float = GRAMIAN_RCOND
                   ) -> tuple[Correction, Callable[[np.ndarray | float], np.ndarray]]:
    """The controls of a Chebyshev plan landed on its nodes (:func:`landing.land_on_nodes`),
    and the landed controls as the polynomial through them (a function of t).  Its wall
    time includes the controls' extraction at the nodes (eq. 13)."""
    begin = time.perf_counter()
    M, v = spectral.M, spectral.v
    correction = land_on_nodes(system, M, system.controls(v, spectral.velocity.values),
                               start=v[0], goal=v[-1], v=v, objective=objective,
                               rcond=rcond)
    correction = replace(correction, wall_time_s=time.perf_counter() - begin)
    return correction, chebyshev.Polynomial(correction.u)


def _plan(model: CompiledProblem, lagrangian: Lagrangian, sketch: np.ndarray,
          settings: Settings, progress: Callable[[float], None] | None,
          on_snapshot: Callable[[float, np.ndarray], None] | None
          ) -> tuple[FlowResult, SteadyResult | None]:
    """The flow and/or the steady solve that ``settings.method`` asks for."""
    k = settings.k
    if settings.method == "steady":
        # a system with drift: solve coarse, prolong, re-solve (:func:`solve_steady_coarse_first`)
        steady = (solve_steady_coarse_first if model.has_drift else solve_steady)(
            model, sketch, k=k, k_start=min(k, settings.steady.warm_k),
            warm_s=settings.steady.warm_s, lagrangian=lagrangian,
            warm_ds_max=settings.steady.warm_ds_max, warm_ds0=settings.steady.warm_ds0,
            natural=settings.steady.natural)
        flow = _warm_up_flow(steady, model, settings, on_snapshot)
        if progress is not None:
            progress(float(flow.s[-1]))
        return flow, steady
    flow = solve_flow(model, sketch, k=k, options=settings.flow, lagrangian=lagrangian,
                      progress=progress, on_snapshot=on_snapshot)
    steady = None
    if settings.method == "auto" and flow.status is Status.FINISHED:
        steady = solve_steady(model, flow.path, k=k, lagrangian=lagrangian)
    return flow, steady


def _warm_up_flow(steady: SteadyResult, model: CompiledProblem, settings: Settings,
                  on_snapshot: Callable[[float, np.ndarray], None] | None,
                  plan: np.ndarray | None = None) -> FlowResult:
    """The warm-up's backward-Euler steps as the GHF history of a ``steady`` solve (its
    curves on the grid t; ``plan`` the solution there, default ``steady.v``)."""
    if on_snapshot is not None:
        for s, v in zip(steady.warm_s, steady.warm_v, strict=True):
            on_snapshot(float(s), v)
    kept = slice(None) if on_snapshot is None else [0, -1]
    t = settings.t
    status = Status.FINISHED if steady.warm_ok else Status.STALLED
    message = (f"warm-up: {steady.warm_steps} backward-Euler steps of the flow at "
               f"k = {steady.warm_k:g} to s = {steady.warm_s[-1]:.3g}")
    # as for the flow: a sketch that neither the warm-up nor Newton moves, and that is not
    # admissible, sits on a stationary point (Newton "converges" there at once)
    why = stationary(model, steady.warm_v[0], steady.v if plan is None else plan, t)
    if why:
        status, message = Status.STATIONARY, why
    return FlowResult(
        t=t, s=steady.warm_s[kept], v=steady.warm_v[kept], status=status, message=message,
        k=settings.k, s_max=settings.steady.warm_s, nfev=steady.warm_steps,
        njev=steady.warm_steps, nlu=steady.warm_steps, steps=len(steady.warm_s) - 1,
        wall_time_s=steady.warm_wall_time_s)
