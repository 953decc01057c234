"""One call for the whole method: problem -> model -> flow / steady solve -> controls.

``solve(problem)`` is what ``msketch solve`` runs; the stages stay usable on
their own (:func:`compile_problem`, :func:`solve_flow`, :func:`solve_steady`,
:func:`controls_for`, :func:`correct_controls`).  The stages see the problem's
geometry only through the :class:`model.base.Model` base class, what moves the robot
through a :class:`systems.ControlSystem` and what the flow minimises through a
:class:`lagrangian.Lagrangian`; how their statuses combine is
:func:`status.combine`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from motionsketch_cli import interrupts
from motionsketch_cli.checks import frame_section, verify, verify_mass
from motionsketch_cli.controllability import controllability
from motionsketch_cli.controls.follow import (
    controls_for,
    controls_of,
    extract_controls,
    follow_controls,
    knot_spline,
    rounding_floor,
)
from motionsketch_cli.controls.knots import dense_times
from motionsketch_cli.controls.landing import (
    FREE_RCOND,
    GRAMIAN_RCOND,
    Correction,
    correct_controls,
)
from motionsketch_cli.controls.landing_nodes import land_on_nodes
from motionsketch_cli.controls.table import control_excess, limit_excess
from motionsketch_cli.controls.table import energy as energy_of
from motionsketch_cli.controls.timing import TimingError, timed
from motionsketch_cli.discretise import chebyshev
from motionsketch_cli.errors import ControllabilityError, shorten
from motionsketch_cli.lagrangian import Lagrangian, lagrangian_for
from motionsketch_cli.load import model_of
from motionsketch_cli.model.base import Model
from motionsketch_cli.native.chebyshev import build_jacobian_in_background
from motionsketch_cli.solution import Solution
from motionsketch_cli.solvers.adaptive import Spectral, solve_on_nodes
from motionsketch_cli.solvers.descended import solve_descended
from motionsketch_cli.solvers.flow import FlowResult, solve_flow, stationary
from motionsketch_cli.solvers.steady import (
    SteadyResult,
    solve_steady,
    solve_steady_coarse_first,
)
from motionsketch_cli.spec.limits import landing_memory
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.spec.settings import Settings, resolve_settings
from motionsketch_cli.splines import CubicSpline
from motionsketch_cli.status import Status
from motionsketch_cli.systems import ControlSystem, control_system
from motionsketch_cli.threads import with_limited_blas

#: The most points an automatic landing on a finer grid takes (:func:`_landed`; the double
#: pendulum's file asks for 3200 and lands to 5.7e-9; PHLAME's two-link swing-up descended at
#: k = 1e4 lands within 4.7e-12 on 3200 by the landing's RK4 steps, but its followed path ends
#: 2.7e-6 from the goal; on 12800, 5.6e-9; its five-link one does not land on 200 points, and
#: its followed path ends 5.8e-3, 9.5e-6 and 2.4e-7 from the goal on 3200, 12800 and 51200).
AUTO_LANDING_POINTS = 51200
#: ... and after a landing that did not converge it goes on to the next grid only where the
#: miss fell at least this many times below the one's before it: the grid's RK4 steps are
#: what limits it (their error falls 256-fold with four times the points), not the problem
#: (torque limits no plan can keep).
GRID_GAIN = 4.0
#: What four times the points divide a landed miss by at least, where the landing converged:
#: 4^4, RK4's order (measured: 600-1600 on PHLAME's chains); the next grid is the first whose
#: miss so predicted is within the tolerance, the ones between skipped (each landing starts
#: from the plan: PHLAME's two-link swing-up misses by 1.8e-3 on 800 points and lands on 12800,
#: 3200 skipped).
ORDER_GAIN = 256.0
#: The replay's substeps a knot interval, finer in turn, where the landed path's miss is
#: within the replay's error estimate of the tolerance at :data:`controls.follow.LEVELS`
#: (PHLAME's four-link swing-up on 12800 points: 1.01e-6 with an estimated error of 9e-7 --
#: the benchmark's replay by aba in 16 substeps says 1e-7), and then still at the first.
FINE_LEVELS = ((4, 8, 16), (16, 32, 64))
#: A landing within the controls' limits is tried at most this many times (:func:`_land`):
#: the spline through knots held on a limit overshoots it where a saturated arc ends (the
#: single swing-up landed from its free optimum within 2.5 N m: 2.5e-3 N m beyond).
OVERSHOOT_TRIES = 3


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
    model: Model | None = None,
    settings: Settings | None = None,
    compiled: Model | None = None,
    force: bool = False,
    progress: Callable[[float], None] | None = None,
    on_snapshot: Callable[[float, np.ndarray], None] | None = None,
    max_memory: int | None = None,
    tolerance: float | None = None,
) -> Solution:
    """Plan a motion for ``problem``: GHF from the sketch (eq. 9), then controls (eq. 13).

    Keyword arguments override the problem's ``solver`` settings and ``metric.k``
    (checked against the same ranges, :data:`spec.limits.RANGES`), or ``settings``
    gives them resolved already (:func:`spec.settings.resolve_settings`).  ``max_memory``
    (bytes; default :func:`spec.limits.max_memory`) bounds the solve's estimated
    memory (:func:`spec.limits.solve_memory`), checked before anything is allocated.
    ``model`` is the problem's model where it was built already (:func:`load.compile_problem`,
    :func:`io.cache.load_problem_cached`; ``compiled``: its name before issue 29, kept for one
    release), else it is built here with the settings' native switches.
    A flow that stops early still gives a :class:`Solution` (see ``status``).
    ``on_snapshot(s, v)`` receives the flow's curves as they are produced (e.g.
    :meth:`io.store.ResultWriter.append`); the Solution then keeps only the first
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
    if settings is None:
        settings = resolve_settings(problem, problem.n, points=points, s_max=s_max,
                                    snapshots=snapshots, method=method, correct=correct, k=k,
                                    max_memory=max_memory, discretisation=discretisation,
                                    nodes=nodes, tolerance=tolerance)
    model = model if model is not None else compiled
    if model is None:  # built once while the problem lives (the Python API's repeated solves)
        model = model_of(problem, settings.native)
    # the C compiler beside the checks, the imports and the set-up
    model.prepare_native()
    if settings.native.enabled and settings.steady.discretisation == "chebyshev" \
            and settings.method != "flow":
        build_jacobian_in_background(settings.native.folder)
    verify(model, problem, settings.points)  # on the grid actually used
    if not settings.steady.fallback:
        return _solved(problem, settings, model, force, progress, on_snapshot)
    return _with_fallback(problem, settings, model, force, progress, on_snapshot)


def _with_fallback(problem: Problem, settings: Settings, model: Model, force: bool,
                   progress: Callable[[float], None] | None,
                   on_snapshot: Callable[[float, np.ndarray], None] | None) -> Solution:
    """:func:`_solved` by the settings' route of :data:`ROUTES` (the descent, or the warm-up
    route), and where it does not finish (nor was interrupted), again by the next routes in
    turn: after the descent a mechanical system's descent on its Hermite path
    (:mod:`solvers.hermite_action`), then the warm-up route; after the warm-up route the
    descent (where the model has one: a system with drift in the energy form), then the
    Hermite path.  The first that finishes is delivered, else the one whose path ends closest
    to the goal.  The curves of the flow are held until the route delivered is known, then
    handed to ``on_snapshot``: a steady solve's are its warm-up's, a few dozen.  PHLAME's two-
    and three-link swing-ups: the midpoint rule's minimum misses, the Hermite path's lands
    (efforts 53.6 and 70.0; the warm-up route's 62.6 and 86.4); its four-link one: no route
    finishes, the Hermite path's ends 1e-6 from the goal (the first descent's 110).  The
    planar quadrotor sent 4 m sideways in 2 s: the warm-up route's Newton fails (its path
    lands at an energy of 156.8), the descent finishes at 119.95."""
    first_route = ROUTES[0] if settings.steady.descent else ROUTES[-1]
    opening = first_route[0]

    def held(into: list[tuple[float, np.ndarray]]
             ) -> Callable[[float, np.ndarray], None] | None:
        """A route's sink of curves into ``into``; none without ``on_snapshot``: each route's
        Solution then keeps its whole history, as a solve without fallback does."""
        if on_snapshot is None:
            return None
        return lambda s, v: into.append((s, np.array(v)))

    first_curves: list[tuple[float, np.ndarray]] = []
    first = _solved(problem, settings, model, force, progress, held(first_curves))
    curves, delivered = first_curves, first
    whys = [f"{opening} ended {first.status} ({shorten(first.message, 160)})"]
    tried = [(f"{opening}'s", first, first_curves)]  # the routes that did not finish
    for route, rule, descent in _after(first_route, model):
        if delivered.status in (Status.FINISHED, Status.INTERRUPTED):
            break
        again = replace(settings, steady=replace(settings.steady, descent=descent,
                                                 fallback=False))
        second_curves: list[tuple[float, np.ndarray]] = []
        second = _solved(problem, again, model, force, progress, held(second_curves), rule)
        spent = sum(solution.wall_time_s for _, solution, _ in tried)  # the routes before
        if second.status is Status.FINISHED:
            curves, delivered = second_curves, replace(
                second, fallback=f"by {route}: {'; '.join(whys)}", fallback_time_s=spent)
        elif second.status is Status.INTERRUPTED:  # the user's stop: the first route's kept
            delivered = replace(first, fallback_time_s=spent - first.wall_time_s
                                + second.wall_time_s, interrupted=(
                                    f"interrupted while {route} ran as {opening}'s "
                                    f"fallback: {opening}'s plan delivered"))
        else:
            whys.append(f"{route} ended {second.status} ({shorten(second.message, 120)})")
            tried.append((f"{route}'s", second, second_curves))
            name, closest, curves = min(tried, key=lambda entry: _miss(entry[1]))
            delivered = replace(closest, fallback=(
                f"{'; '.join(whys[1:])}; {name} delivered, the closest to the goal "
                f"({_miss(closest):.3g})"),
                fallback_time_s=spent + second.wall_time_s - closest.wall_time_s)
    if on_snapshot is not None:
        for s, v in curves:
            on_snapshot(s, v)
    return delivered


#: The steady solve's routes, in the order :func:`_with_fallback` tries them: (its name in
#: the message, the descent's rule on the segments, whether it descends).
ROUTES = (("the descent", "midpoint", True),
          ("the descent on the Hermite path", "hermite", True),
          ("the warm-up route", "midpoint", False))
#: The routes after the descent (:func:`_with_fallback`).
FALLBACKS = ROUTES[1:]


def _after(first: tuple[str, str, bool], model: Model) -> list[tuple[str, str, bool]]:
    """The routes of :data:`ROUTES` tried after ``first`` for ``model``, in turn: those that
    follow it, then those before it; the Hermite path only for a mechanical system (its
    states (q, q_dot)), a descent with drift only in the energy form (its Lagrangian a sum of
    squares: :meth:`model.base.Model.action_residuals`)."""
    at = ROUTES.index(first)
    mechanical = model.has_drift and model.mass is not None
    descends = not model.has_drift or model.form == "energy"
    return [route for route in ROUTES[at + 1:] + ROUTES[:at]
            if (route[1] != "hermite" or mechanical) and (not route[2] or descends)]


def _miss(solution: Solution) -> float:
    """How far the delivered controls' path ends from the goal (inf where not finite)."""
    miss = float(solution.delivered.errors.final_state_error)
    return miss if math.isfinite(miss) else math.inf


def _gap(end: np.ndarray, goal: np.ndarray) -> float:
    """|end - goal| (inf where not finite)."""
    gap = float(np.linalg.norm(end - goal))
    return gap if math.isfinite(gap) else math.inf


def _solved(problem: Problem, settings: Settings, model: Model, force: bool,
            progress: Callable[[float], None] | None,
            on_snapshot: Callable[[float, np.ndarray], None] | None,
            rule: str = "midpoint") -> Solution:
    """:func:`solve` with its settings resolved and its model built; a descent with drift
    takes its action by the ``rule`` (:mod:`solvers.residual_action`)."""
    t = settings.t
    sketch = problem.sketch(t)
    # the ends exactly (the sketch passes through them only to 1e-9, or to rounding)
    sketch[0], sketch[-1] = problem.start, problem.goal
    system = control_system(model, problem.horizon)
    lagrangian = lagrangian_for(model, problem.horizon)
    chow = controllability(model, system, sketch, t)
    if not chow.controllable and not force:
        where = frame_section(model, problem)  # a field the file has (a robot's `robot`)
        raise ControllabilityError(f"{chow.summary()}; pass --force to solve anyway",
                                   source=problem.source, field=where,
                                   line=problem.line_of(where))
    if settings.method == "steady" and settings.steady.discretisation == "chebyshev" \
            and not settings.steady.descent:
        flow, steady, spectral = _plan_on_nodes(model, lagrangian, problem, settings,
                                                on_snapshot)
        if progress is not None:
            progress(float(flow.s[-1]))
    else:
        flow, steady = _plan(model, lagrangian, problem, sketch, settings, progress,
                             on_snapshot, rule)
        spectral = None
    solution = Solution(problem=problem, model=model, settings=settings, flow=flow,
                        controls=None, system=system, steady=steady, spectral=spectral,
                        terms="numpy" if lagrangian.native is None else "native")
    plan = solution.path  # (a Chebyshev plan's polynomial evaluated on t: once)
    verify_mass(model, problem, plan, t, "plan")  # checked on the sketch already
    exact = spectral.on if spectral is not None and steady.converged else None
    try:
        controls = controls_for(system, model, plan, t, k=settings.k,
                                obstacles=problem.obstacles, horizon=problem.horizon,
                                exact=exact)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: the plan and its controls are kept
        why = f"interrupted ({interrupts.name(exc)}) while the controls were followed"
        unfollowed = np.full(plan.shape, np.nan)
        controls = controls_of(system, model, plan, t, extract_controls(system, plan, t),
                               unfollowed, f"not followed: {why}", k=settings.k,
                               obstacles=problem.obstacles, horizon=problem.horizon)
        return replace(solution, controls=controls, interrupted=why)
    # a plan whose solve was interrupted (Ctrl-C, SIGTERM) is delivered with its GHF controls,
    # not landed: the landing of an unconverged plan can take as long again (PHLAME's Kinova,
    # interrupted at 30 s, answered at 32 s), and the user asked to stop
    cut = flow.status is Status.INTERRUPTED or (steady is not None and steady.interrupted)
    if not settings.correct or not np.isfinite(controls.followed).all() or cut:
        return _timed(replace(solution, controls=controls))
    try:
        # the error table of the landed controls comes from the tight integration, not the
        # grid's
        settled = steady.converged if steady is not None else flow.status is Status.FINISHED
        correction, control, u, (followed, message, error) = _landed(
            system, model, spectral if exact else None, t, controls.u, plan, settings,
            settled)
        corrected = controls_of(system, model, plan, t, u, followed, message,
                                k=settings.k, obstacles=problem.obstacles,
                                integration_error=error, horizon=problem.horizon,
                                control=control, plan=controls.errors)
    except KeyboardInterrupt as exc:  # the plan and the GHF controls are kept, not landed
        return replace(solution, controls=controls, interrupted=(
            f"interrupted ({interrupts.name(exc)}) while the controls were landed: the GHF "
            "controls are delivered, not landed"))
    return _timed(replace(solution, controls=controls, correction=correction,
                          corrected=corrected))


def _timed(solution: Solution) -> Solution:
    """``solution`` with its delivered path timed under the problem's ``timing`` limits
    (:mod:`controls.timing`), where it asks for it and its path delivered."""
    timing = solution.problem.timing
    if timing is None or solution.status is not Status.FINISHED:
        return solution
    try:
        trajectory = timed(solution.delivered.followed, timing,
                           "corrected" if solution.corrected is not None else "followed",
                           solution.flow.t)
    except TimingError as exc:
        return replace(solution, untimed=str(exc))
    return replace(solution, trajectory=trajectory)


def _plan_on_nodes(model: Model, lagrangian: Lagrangian, problem: Problem,
                   settings: Settings, on_snapshot: Callable[[float, np.ndarray], None] | None
                   ) -> tuple[FlowResult, SteadyResult, Spectral]:
    """The steady solve on Chebyshev nodes (:func:`solvers.adaptive.solve_on_nodes`), with its
    warm-up reported on the grid t as the flow's history."""
    def sketch(t: np.ndarray) -> np.ndarray:
        v = problem.sketch(t)
        v[0], v[-1] = problem.start, problem.goal
        return v

    k = settings.k
    steady, spectral = solve_on_nodes(
        model, sketch, k=k, k_start=min(k, settings.steady.warm_k),
        warm_s=settings.steady.warm_s, lagrangian=lagrangian, nodes=settings.steady.nodes,
        warm_ds_max=settings.steady.warm_ds_max, warm_ds0=settings.steady.warm_ds0,
        natural=settings.steady.natural, native=settings.native)
    # the warm-up ran on the first nodes: its curves are polynomials too
    first = chebyshev.interpolation(spectral.tried[0], settings.t)
    on_t = replace(steady, warm_v=np.einsum("ij,sjk->sik", first, steady.warm_v))
    flow = _warm_up_flow(on_t, model, problem, settings, on_snapshot,
                         plan=spectral.on(settings.t)[0])
    return flow, steady, spectral


def _land(system: ControlSystem, model: Model, spectral: Spectral | None,
          t: np.ndarray, u: np.ndarray, plan: np.ndarray, objective: str, points: int = 0,
          shooting: bool = False) -> tuple[Correction, Any, np.ndarray]:
    """The landed controls: (correction, the control applied -- a function of t on nodes,
    else its values on t --, its values on t).

    An ``energy`` landing (:func:`controls.landing.correct_controls`) is tried beside the least
    change and kept where it lands with less energy: its fixed-point steps can wander off
    on an unstable system, and then the least change is what the user gets; it is not tried
    where the least change landed by multiple shooting (the Gramian it steps by was too
    ill-conditioned for the least change's steps: they stall, and its fixed point too).

    With ``points`` above the grid's (``solver.landing_points``, a plan on differences),
    the landing runs on that many points, from the plan's cubic spline and the controls
    extracted there: its steps are what limits an unstable system's landed error (a system
    with drift lands with extrapolated steps, O(h^5): the double pendulum's exact miss is
    5.6e-5 on 600 points, 4.2e-7 on 1600, 5.7e-9 on 3200); the control applied is the
    spline of the landed values.  The landing keeps the controls within the limits the model
    enforces (``enforced_control_limits``: a robot's torque limits, :mod:`controls.bounded`),
    on its knots, and where the spline between them overshoots a limit, again with the
    limits drawn inside by twice the overshoot (:data:`OVERSHOOT_TRIES` in all); with drift,
    also the grid path's states within theirs (``enforced_limits``).  With ``shooting``
    the least-change steps are multiple shooting's at once (:func:`controls.landing.
    correct_controls`)."""
    # a system with drift has no holonomic constraints: its Gramian is regular, but an
    # unstable system's is ill-conditioned (:data:`controls.landing.FREE_RCOND`)
    drift = model.has_drift
    rcond = FREE_RCOND if drift else GRAMIAN_RCOND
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
        limits = model.enforced_control_limits
        # a system with drift's states are not the controls' integral: the landing holds them
        # (a driftless robot's joint limits are its barrier's, and its landing moves 1e-12)
        states = model.enforced_limits if drift else None
        for _ in range(OVERSHOOT_TRIES):
            correction = correct_controls(system, t_land, u_land, start=plan[0],
                                          goal=plan[-1], v=plan_land, objective=how,
                                          rcond=rcond, extrapolate=drift, limits=limits,
                                          state_limits=states, shooting=shooting)
            # the control as applied where it is the spline of the landed values
            spline = (CubicSpline(t_land, correction.u, axis=0)
                      if fine or limits is not None else None)
            over = 0.0 if limits is None else control_excess(model, spline(dense_times(t_land)))
            if not over > 0.0 or not correction.converged:
                break
            limits = (limits[0] + 2.0 * over, limits[1] - 2.0 * over)
        if fine:
            return correction, spline, spline(t)
        return correction, correction.u, correction.u

    change = once("change")
    if objective != "energy" or change[0].shooting:
        # an energy landing's steps are the Gramian's, whose condition made the least change
        # land by multiple shooting: they do not land there (PHLAME's chains: 12 s of 70)
        return change
    energy = once("energy")
    kept = energy if energy[0].converged and (
        not change[0].converged or energy_of(energy[2], t, simpson_rule=True)
        < energy_of(change[2], t, simpson_rule=True)) else change
    # the time of both landings: both were run to choose
    both = change[0].wall_time_s + energy[0].wall_time_s
    return replace(kept[0], wall_time_s=both), kept[1], kept[2]


def _landed(system: ControlSystem, model: Model, spectral: Spectral | None, t: np.ndarray,
            u: np.ndarray, plan: np.ndarray, settings: Settings, settled: bool = True
            ) -> tuple[Correction, Any, np.ndarray, tuple[np.ndarray, str, float | None]]:
    """:func:`_land` and the landed controls followed (:func:`follow_controls`); where their
    path misses the goal by more than ``solver.tolerance``, a system with drift, a plan on
    differences and no ``solver.landing_points`` in the file, the landing again on four times
    the points, up to :data:`AUTO_LANDING_POINTS` (an unstable system's RK4 steps limit its
    landed error: PHLAME's double pendulum misses by 4.9e-5 on 200 points and lands to 4.3e-8
    on 800), the one that misses least kept, its message saying on how many points.  Also
    where the landing itself did not converge on the plan's grid -- a chaotic chain's RK4
    steps on 200 points are too far from its motion for the landing's Newton (PHLAME's
    five-link swing-up) -- if the plan ``settled`` (its solve converged: a finer grid mends
    the grid's error, not the plan's), and after the first finer grid only while the miss
    falls by :data:`GRID_GAIN` a grid: where a landing that does not converge misses as much
    as the one before it, a finer grid does not mend it.  A
    landing on Chebyshev nodes keeps no limits: where its controls or its path leave the
    limits the model enforces, the landing on the grid from the plan's values, which keeps
    them (:func:`_land`), is taken instead."""
    points, given = settings.landing_points, settings.landing_points > 0
    capped = ""  # why no finer grid was tried, where the memory's limit stopped it
    best: tuple | None = None
    spent = 0.0  # every landing's time: the retries were run to choose
    shooting = False  # by multiple shooting at once, once a coarser landing needed it
    while True:
        landed = _land(system, model, spectral, t, u, plan, settings.landing, points,
                       shooting)
        shooting = shooting or landed[0].shooting
        spent += landed[0].wall_time_s
        follow, miss = _checked(system, model, t, landed[1], plan, settings.tolerance)
        gained = best is None or miss * GRID_GAIN <= best[0]
        if best is None or miss < best[0]:
            best = (miss, points, *landed, follow)
        grid = max(points, len(t))
        if (miss <= settings.tolerance or given or spectral is not None
                or not model.has_drift or 4 * grid > AUTO_LANDING_POINTS
                or not (landed[0].converged or settled and (gained or points == 0))):
            break
        need = landing_memory(model.n, 4 * grid)
        if need > settings.max_memory:
            capped = (f"; on {4 * grid} points the landing would need about "
                      f"{need / 2**30:.3g} GiB, more than the limit of "
                      f"{settings.max_memory / 2**30:.3g} GiB (--max-memory)")
            break
        points = _finer(grid, miss if landed[0].converged else math.inf, model.n, settings)
    _, points, correction, control, values, follow = best
    if spectral is not None and _beyond_enforced(model, t, control, follow[0], settings):
        gridded = _landed(system, model, None, t, u, plan, settings, settled)
        return (replace(gridded[0], wall_time_s=spent + gridded[0].wall_time_s,
                        message=f"{gridded[0].message} (on the grid: on the Chebyshev nodes "
                                "the landed controls left the limits)"), *gridded[1:])
    correction = replace(correction, wall_time_s=spent)
    if points > len(t) and not given:
        correction = replace(correction, message=f"{correction.message} (on {points} points: "
                             f"on the plan's {len(t)} the landed path missed the goal by more "
                             f"than the tolerance)")
    if capped:
        correction = replace(correction, message=correction.message + capped)
    return correction, control, values, follow


def _checked(system: ControlSystem, model: Model, t: np.ndarray, control: Any,
             plan: np.ndarray, tolerance: float) -> tuple[tuple, float]:
    """(:func:`follow_controls`'s (path, message, estimated error), the path's miss of the
    plan's end): replayed in :data:`controls.follow.LEVELS` substeps, and again in each of
    :data:`FINE_LEVELS` while the verdict is within the replay's own error of the
    ``tolerance`` (the miss beyond it by less than that error, or within it by less) and
    not within what rounding may do over the replay's steps
    (:func:`controls.follow.rounding_floor`), which no finer replay lowers; the estimated
    error is at least what rounding at the start alone does (no replay is surer)."""
    follow = follow_controls(system, model, t, control, plan[0])
    miss = _gap(follow[0][-1], plan[-1])
    if follow[2] is None:  # not a replay on knots (DOP853 at its tolerances)
        return follow, miss
    first, walked = rounding_floor(system, knot_spline(control, t), t, plan[0])
    for levels in FINE_LEVELS:
        if not walked < abs(miss - tolerance) < follow[2]:
            break  # sure, or as unsure as rounding may make any replay
        follow = follow_controls(system, model, t, control, plan[0], levels)
        miss = _gap(follow[0][-1], plan[-1])
    return (follow[0], f"{follow[1]}; rounding, amplified along the path, moves its end by "
            f"{first:.1e} at the start alone, over its steps by at most about {walked:.1e} "
            "(estimated from above)",
            max(follow[2], first)), miss


def _finer(grid: int, miss: float, n: int, settings: Settings) -> int:
    """The next landing's points after one on ``grid`` that converged and missed by ``miss``
    (inf: one that did not converge): four times the grid, or more where the miss divided by
    :data:`ORDER_GAIN` a fourfold is still beyond the tolerance, within
    :data:`AUTO_LANDING_POINTS` and the memory limit (:func:`spec.limits.landing_memory`)."""
    points, predicted = 4 * grid, miss / ORDER_GAIN
    while (math.isfinite(predicted) and predicted > settings.tolerance
           and 4 * points <= AUTO_LANDING_POINTS
           and landing_memory(n, 4 * points) <= settings.max_memory):
        points, predicted = 4 * points, predicted / ORDER_GAIN
    return points


def _beyond_enforced(model: Model, t: np.ndarray, control: Any, followed: np.ndarray,
                     settings: Settings) -> bool:
    """Whether the landed ``control`` (a function of t) or its ``followed`` path leave the
    limits the model enforces by more than ``solver.tolerance``."""
    over = 0.0
    if model.enforced_control_limits is not None:
        over = control_excess(model, control(dense_times(t))) or 0.0
    if model.enforced_limits is not None and model.has_drift:
        over = max(over, limit_excess(model, followed) or 0.0)
    return over > settings.tolerance


def _land_on_nodes(system: ControlSystem, spectral: Spectral, objective: str = "change",
                   rcond: float = GRAMIAN_RCOND
                   ) -> tuple[Correction, Callable[[np.ndarray | float], np.ndarray]]:
    """The controls of a Chebyshev plan landed on its nodes
    (:func:`controls.landing_nodes.land_on_nodes`), and the landed controls as the polynomial
    through them (a function of t).  Its wall time includes the controls' extraction at the nodes
    (eq. 13)."""
    begin = time.perf_counter()
    M, v = spectral.M, spectral.v
    correction = land_on_nodes(system, M, system.controls(v, spectral.velocity.values),
                               start=v[0], goal=v[-1], v=v, objective=objective,
                               rcond=rcond)
    correction = replace(correction, wall_time_s=time.perf_counter() - begin)
    return correction, chebyshev.Polynomial(correction.u)


def _plan(model: Model, lagrangian: Lagrangian, problem: Problem, sketch: np.ndarray,
          settings: Settings, progress: Callable[[float], None] | None,
          on_snapshot: Callable[[float, np.ndarray], None] | None, rule: str = "midpoint"
          ) -> tuple[FlowResult, SteadyResult | None]:
    """The flow and/or the steady solve that ``settings.method`` asks for (a descent by the
    ``rule``)."""
    k = settings.k
    if settings.method == "steady" and settings.steady.descent:
        # without inadmissible directions (m = 0: a robot in joint space) G holds no k, and
        # a continuation in k would solve the same equation twice
        steady = solve_descended(model, sketch, k=k,
                                 k_start=k if model.m == 0 else min(k, settings.steady.warm_k),
                                 lagrangian=lagrangian, natural=settings.steady.natural,
                                 bounds=model.enforced_limits, horizon=problem.horizon,
                                 rule=rule)
        flow = _warm_up_flow(steady, model, problem, settings, on_snapshot)
        if progress is not None:
            progress(float(flow.s[-1]))
        return flow, steady
    if settings.method == "steady":
        # a system with drift: solve coarse, prolong, re-solve (:func:`solve_steady_coarse_first`)
        steady = (solve_steady_coarse_first if model.has_drift else solve_steady)(
            model, sketch, k=k, k_start=min(k, settings.steady.warm_k),
            warm_s=settings.steady.warm_s, lagrangian=lagrangian,
            warm_ds_max=settings.steady.warm_ds_max, warm_ds0=settings.steady.warm_ds0,
            natural=settings.steady.natural, progress=progress)
        flow = _warm_up_flow(steady, model, problem, settings, on_snapshot)
        if progress is not None:
            progress(float(flow.s[-1]))
        return flow, steady
    flow = solve_flow(model, sketch, k=k, options=settings.flow, lagrangian=lagrangian,
                      progress=progress, on_snapshot=on_snapshot, horizon=problem.horizon)
    steady = None
    if settings.method == "auto" and flow.status is Status.FINISHED:
        steady = solve_steady(model, flow.path, k=k, lagrangian=lagrangian)
    return flow, steady


def _warm_up_flow(steady: SteadyResult, model: Model, problem: Problem, settings: Settings,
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
    message = (f"{'descent' if steady.descent else 'warm-up'}: {steady.warm_steps} "
               f"{'implicit' if steady.descent else 'backward-Euler'} steps of the flow at "
               f"k = {steady.warm_k:g} to s = {steady.warm_s[-1]:.3g}")
    # as for the flow: a sketch that neither the warm-up nor Newton moves, and that is not
    # admissible, sits on a stationary point (Newton "converges" there at once)
    why = stationary(model, steady.warm_v[0], steady.v if plan is None else plan, t,
                     problem.horizon)
    if why:
        status, message = Status.STATIONARY, why
    return FlowResult(
        t=t, s=steady.warm_s[kept], v=steady.warm_v[kept], status=status, message=message,
        k=settings.k, s_max=(float(steady.warm_s[-1]) if steady.descent
                             else settings.steady.warm_s * 2**steady.flowed_on),
        nfev=steady.warm_steps,
        njev=steady.warm_steps, nlu=steady.warm_steps, steps=len(steady.warm_s) - 1,
        wall_time_s=steady.warm_wall_time_s)
