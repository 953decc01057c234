"""The flow's limit s -> infinity directly: pseudo-transient warm-up, Newton, continuation in k.

The steady GHF solves R(v) = G v_tt + b(v, v_t) = 0 with fixed ends
(:mod:`discretise.residual`, the covariant form of eq. 9 at s -> infinity).  Newton
straight from a sketch may converge to a useless stationary point (the
unicycle's straight line) or not at all, and at large k the flow's stiffness
makes it fail, so the solve runs in three phases:

1. **Warm-up** (pseudo-transient continuation, Kelley & Keyes 1998): backward-
   Euler steps of the flow G v_s = R at k_w = min(k, ``warm_k``), one linear
   solve each, the step ds growing 4x per step from ``warm_ds0`` and cut 4x when a
   step would move the curve by more than a quarter of its size, until the flow
   time passes ``warm_s``.  This follows the GHF far enough to leave the
   sketch's stationary points, as a short flow would, at the cost of a few
   Newton steps.
2. **Newton** at k_w with a backtracking line search on |R|_2.
3. **Continuation in k** from k_w to k: a stage k1 -> k2 starts from the tangent
   predictor v1 + k1 (1 - k1/k2) dv/dk, exact for curves of the form
   v_inf + c/k (the GHF's error falls like 1/k), with dv/dk = -R_v^-1 dR/dk
   from the last Newton matrix.  Stages are solved to a loose tolerance, the
   last to the tight one; a failed stage halves the step in log k (a stage whose
   first Newton step leaves the predictor by a quarter of the curve's size fails at
   once, :data:`FAR_PREDICTOR`), a stage that converges in three iterations or fewer
   doubles it (up to 10x).

Convergence is declared on the Newton step, |dv|_inf <= xtol (1 + |v|_inf):
the residual is a second difference and cannot fall below about eps |v| / h^2.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli import interrupts
from motionsketch_cli.discretise.base import Discretisation
from motionsketch_cli.discretise.differences import Grid
from motionsketch_cli.discretise.residual import CovariantSystem
from motionsketch_cli.lagrangian import Lagrangian, Riemannian
from motionsketch_cli.model.base import Model
from motionsketch_cli.model.rank import check_along
from motionsketch_cli.solvers.newton import STAGE_XTOL, XTOL, _step_of, newton
from motionsketch_cli.splines import CubicSpline
from motionsketch_cli.status import Status

if TYPE_CHECKING:
    from motionsketch_cli.factors import BandedLU

#: The largest step in k of the continuation (a factor) -- unless the predictor's error model
#: allows a longer one (:func:`_model_factor`).
MAX_FACTOR = 10.0
#: A continuation step in k may be longer than MAX_FACTOR where the predictor's error model
#: gives the next stage's first Newton step below this (relative to the curve's size).
JUMP_ERROR = 1e-4
#: Intermediate stages give up after this many iterations (the step in k is then halved):
#: from the tangent predictor Newton converges in 2-5.
STAGE_ITER = 8
#: A warm-up step may move the curve by at most this fraction of its size.
TRUST = 0.25
#: An intermediate stage started from the tangent predictor whose first Newton step moves the
#: curve by more than this fraction of its size is given up at once (the step in k is then
#: halved) instead of after STAGE_ITER iterations: the predictor is exact for v_inf + c/k, so
#: a step that long says the stage began far outside Newton's region.  Measured on the
#: shipped problems (nodes and differences), scripts/k_reach.py to k = 1e5 and the arm chains
#: (symbolic and URDF): only the car's stages exceed it, and each of them failed after its 8
#: iterations before (first steps 0.27-10 of the size); the car 97 -> 65 linearisations on
#: nodes, 85 -> 69 on differences, with the same numbers; the longest first step of a stage
#: that converged was 0.19 (the car on differences).
FAR_PREDICTOR = TRUST
#: First warm-up step and its growth per accepted step.
DS0, GROWTH = 1e-3, 4.0


@dataclass(frozen=True)
class SteadyResult:
    """Outcome of a steady solve.

    Attributes
    ----------
    v : ndarray, shape (N, n)
        The last iterate (the solution if ``converged``).
    converged : bool
    iterations : int
        Newton iterations (linear solves), over all continuation stages.
    k_reached : float
        The largest k at which Newton converged (the target k on success).
    stages : int
        Continuation stages tried.
    residual : float
        max |v_tt + Gamma(v)(v_t, v_t)| at the last iterate (the flow's speed).
    message : str
    wall_time_s : float
        Newton and continuation, the warm-up excluded.
    warm_steps : int
        Backward-Euler steps of the warm-up (rejected ones included).
    warm_s : ndarray, shape (S,)
        Flow times of the warm-up curves, from 0.
    warm_v : ndarray, shape (S, N, n)
        The warm-up curves: the GHF history at k_w, one curve per step.
    warm_k : float
    warm_wall_time_s : float
    descent : bool
        Whether the warm-up was :mod:`solvers.descent`'s (its kept steps, their flow times
        and curves are ``warm_steps``, ``warm_s`` and ``warm_v``).
    """

    v: np.ndarray
    converged: bool
    iterations: int
    k_reached: float
    stages: int
    residual: float
    message: str
    wall_time_s: float
    warm_steps: int = 0
    warm_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    warm_v: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    warm_k: float = float("nan")
    warm_wall_time_s: float = 0.0
    interrupted: bool = False
    warm_ok: bool = True
    abandoned: bool = False
    #: Whether the warm-up was a descent on the discrete action (:mod:`solvers.descent`)
    #: instead of the backward-Euler steps at a fixed trust.
    descent: bool = False
    #: How many times the warm-up flow went on, for as long again, where Newton did not
    #: converge (:func:`solve_steady_flowing_on`): it flowed to ``warm_s`` 2^flowed_on.
    flowed_on: int = 0
    #: The nodes (M, n) of the Hermite path whose samples ``v`` is, where the plan is one
    #: (:func:`solvers.descended.solve_descended` with the rule ``hermite``): its rate is
    #: exact between them (:func:`solvers.hermite_action.hermite_path`).
    nodes: np.ndarray | None = None

    @property
    def status(self) -> Status:
        """``finished``, ``newton_failed`` or ``interrupted``."""
        if self.interrupted:
            return Status.INTERRUPTED
        return Status.FINISHED if self.converged else Status.NEWTON_FAILED

    @property
    def stats(self) -> dict[str, int | float | bool | str]:
        """Counts and wall times, under the names the result file stores them by."""
        return {"newton_iterations": self.iterations, "newton_converged": self.converged,
                "newton_k_reached": self.k_reached, "newton_message": self.message,
                "newton_wall_time_s": self.wall_time_s, "newton_stages": self.stages,
                "newton_residual": self.residual, "warm_k": self.warm_k,
                "warm_steps": self.warm_steps, "descent": self.descent,
                "flowed_on": self.flowed_on}


def pseudo_transient(
    system: CovariantSystem, y: np.ndarray, k: float, *, s_end: float, ds0: float = DS0,
    max_steps: int = 60, ds_max: float | None = None,
    progress: Callable[[float], None] | None = None,
) -> tuple[np.ndarray, list[float], list[np.ndarray], int, bool]:
    """Backward-Euler steps of G v_s = R(v, k) from y until the flow time passes ``s_end``,
    each at most ``ds_max`` long (a system with drift needs a genuine flow, not a leap);
    ``progress(s)`` after every accepted step.

    Returns (y, flow times, curves, steps tried, ok); ``ok`` is False if the steps
    shrank to nothing or ``max_steps`` ran out.
    """
    scale = 1 + float(np.abs(y).max())
    s, ds = 0.0, ds0
    times, curves = [0.0], [system.curve(y)]
    blocks = None  # the Jacobian's blocks at y: a rejected step refactorises them only
    for tried in range(1, max_steps + 1):
        if s >= s_end:
            return y, times, curves, tried - 1, True
        try:
            if blocks is None:
                R, blocks, lu = system.linearise_blocks(y, k, shift=1.0 / ds)
            else:
                lu = system.factorise(blocks, shift=1.0 / ds)
            dy, step = _step_of(lu, R, lu.newton_step is not None)
        except np.linalg.LinAlgError:
            step = np.inf
        if not math.isfinite(step) or step > TRUST * scale:
            ds /= GROWTH
            if ds < 1e-12:
                return y, times, curves, tried, False
            continue
        y, s, blocks = y + dy, s + ds, None
        times.append(s)
        curves.append(system.curve(y))
        if progress is not None:
            progress(s)
        ds = ds * GROWTH if ds_max is None else min(ds * GROWTH, ds_max)
    return y, times, curves, max_steps, s >= s_end


def _model_factor(first_step: float, k0: float, k1: float, k: float, size: float) -> float:
    """How far the continuation may step from k1: the predictor of :func:`_tangent` is exact
    for y = y_inf + c/k, so its error is that of the next term, d/k^2 -- D (1/k1 - 1/k2)^2
    for a step from k1 to k2.  The stage just solved, predicted from k0, measures D: its first
    Newton step ``first_step`` is that error.  Returns the factor k2/k1 whose predicted error
    is JUMP_ERROR (1 + ``size``), k/k1 where even the jump to the target k stays below it,
    and 1 where nothing is known (then the usual rule holds).
    """
    if not (np.isfinite(first_step) and k1 > k0 > 0):
        return 1.0
    D = first_step / (1 / k0 - 1 / k1) ** 2
    if D == 0.0:
        return k / k1
    room = np.sqrt(JUMP_ERROR * (1 + size) / D)  # how far in 1/k
    return k / k1 if 1 / k1 - room <= 1 / k else 1 / ((1 / k1 - room) * k1)


def _tangent(system: CovariantSystem, lu: BandedLU, y: np.ndarray, k1: float, k_next: float
             ) -> np.ndarray:
    """The predictor y + k1 (1 - k1/k2) dy/dk from the curve ``y`` at k1, exact for
    y = y_inf + c/k."""
    try:
        dydk = lu.solve(-system.k_derivative(y, k1, at_rest=True))  # y: Newton's last curve
    except np.linalg.LinAlgError:
        return y
    return y + k1 * (1 - k1 / k_next) * dydk if np.isfinite(dydk).all() else y


def solve_steady(
    model: Model,
    v0: np.ndarray,
    *,
    k: float,
    k_start: float | None = None,
    warm_s: float = 0.0,
    lagrangian: Lagrangian | None = None,
    grid: Discretisation | None = None,
    max_stages: int = 40,
    max_iter: int = 30,
    abandon: Callable[[np.ndarray], bool] | None = None,
    warm_ds_max: float | None = None,
    natural: bool = False,
    warm_ds0: float = DS0,
    settle: Callable[[np.ndarray], bool] | None = None,
    abandon_warm: Callable[[np.ndarray], bool] | None = None,
    diagnose: bool = True,
    progress: Callable[[float], None] | None = None,
) -> SteadyResult:
    """Solve R(v) = 0 at penalty ``k`` from the curve ``v0`` (shape (N, n), ends fixed).

    Parameters
    ----------
    k : float
        Target penalty.
    k_start : float, optional
        Start the continuation in k here (the warm-up's k_w); defaults to k.
    warm_s : float
        Flow time of the pseudo-transient warm-up at k_start (0: none, Newton
        straight from v0).
    lagrangian : Lagrangian, optional
        Whose Euler-Lagrange equation R = 0 is solved; default the energy of the
        model's metric (:class:`lagrangian.Riemannian`).
    grid : Discretisation, optional
        The discretisation ``v0`` lives on; default N evenly spaced points (second-order
        differences).
    warm_ds0 : float
        The warm-up's first step in flow time (then 4x per step).
    abandon : callable, optional
        Asked after every converged stage short of k with its curve: True stops the
        continuation there (``abandoned``; the curve at ``k_reached`` is kept) -- the
        Chebyshev solve's test that its nodes are already too few.
    settle : callable, optional
        Asked once in the last stage with its curve, as soon as Newton's step is below
        STAGE_XTOL: True ends the solve there, converged to that tolerance (:func:`newton`)
        -- the Chebyshev solve's test that the curve is under-resolved and will be refined.
    abandon_warm : callable, optional
        Asked once with the warm-up's last curve: True stops before any Newton stage
        (``abandoned`` with ``k_reached`` 0; the warm-up's curve is kept).
    diagnose : bool
        Whether to evaluate ``residual`` (the flow's speed at the result, a diagnostic;
        NaN without).
    progress : callable, optional
        Called with the warm-up's flow time after each of its steps (a terminal's bar).

    ``wall_time_s`` is the whole call's time but the warm-up's (``warm_wall_time_s``) and
    the diagnostic's.
    """
    begin = time.perf_counter()
    k = float(k)
    v0 = np.asarray(v0, dtype=float)
    N = v0.shape[0]
    grid = Grid(N, v0[0], v0[-1]) if grid is None else grid
    system = CovariantSystem(grid, lagrangian or Riemannian(model))
    y = v0[1:-1].ravel().copy()
    current = warm_k = k if k_start is None or k_start >= k else float(k_start)
    warm_steps, warm_times, warm_curves = 0, [0.0], [system.curve(y)]
    message = ""
    reached, factor, total, stages = None, MAX_FACTOR, 0, 0
    lu = None
    interrupted = None
    warm_wall = 0.0
    warm_ok = True
    abandoned = False
    try:
        if warm_s > 0:
            y, warm_times, warm_curves, warm_steps, ok = pseudo_transient(
                system, y, current, s_end=warm_s, ds0=warm_ds0, ds_max=warm_ds_max,
                max_steps=60 if warm_ds_max is None else 60 + int(4 * warm_s / warm_ds_max),
                progress=progress)
            if not ok:
                warm_ok = False
                message = (f"the warm-up flow at k = {current:g} stalled at s = "
                           f"{warm_times[-1]:.3g} of {warm_s:g}; ")
        warm_wall = time.perf_counter() - begin
        # no stage where the warm-up's curve already says the nodes are too few
        abandoned = bool(warm_steps and abandon_warm is not None and abandon_warm(system.curve(y)))
        while stages < max_stages and not abandoned:
            stages += 1
            start = y if lu is None else _tangent(system, lu, y, reached, current)
            last = current >= k
            predicted = lu is not None and not last  # an intermediate stage from the predictor
            result = newton(system, start, current,
                            max_iter=STAGE_ITER if predicted else max_iter,
                            xtol=XTOL if last else STAGE_XTOL,
                            reuse=grid.reuse_factors, natural=natural,
                            max_first=FAR_PREDICTOR if predicted else np.inf,
                            settle=(None if settle is None or not last else
                                    lambda y: settle(system.curve(y))))
            total += result.iterations
            if result.converged:
                predicted_from = reached  # the stage's start was predicted from there (None: not)
                y, reached, lu = result.y, current, result.lu
                if last:
                    break
                if abandon is not None and abandon(system.curve(y)):
                    abandoned = True
                    break
                if result.iterations <= 3:  # easy: lengthen the step in log k again
                    factor = min(MAX_FACTOR, factor**2)
                step = factor
                if predicted_from is not None and result.iterations == 1:
                    # the predictor's error model may allow more (a one-step stage only:
                    # its first step is the error, not a damped step)
                    step = max(step, _model_factor(result.first_step, predicted_from,
                                                   current, k, float(np.abs(y).max())))
                current = k if current * step >= k * (1 - 1e-12) else current * step
            else:
                if reached is None or factor < 1.01:
                    break
                factor = np.sqrt(factor)
                current = min(k, reached * factor)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: keep the last accepted curve
        interrupted = interrupts.name(exc)
        warm_wall = warm_wall or time.perf_counter() - begin
    converged = reached is not None and reached >= k
    v = system.curve(y)
    why = check_along(model, v, grid.t) if converged else None
    if interrupted:
        converged = False
        message += (f"interrupted ({interrupted}) after {total} Newton iterations"
                    + (f", at k = {reached:g}" if reached else ""))
    elif why:  # a zero of R, but where F is singular its controls are meaningless
        converged = False
        message += f"Newton converged at k = {k:g}, but on a curve where {why}"
    elif converged:
        message += f"Newton converged at k = {k:g} ({total} iterations, {stages} stages)"
    elif abandoned and reached is None:
        message += f"abandoned after the warm-up at k = {current:g}: the grid is too coarse"
    elif reached is None:
        message += f"Newton did not converge at k = {current:g} from the initial curve"
    elif abandoned:
        message += f"continuation in k abandoned at k = {reached:g}: the grid is too coarse"
    else:
        message += (f"continuation in k stalled at k = {reached:g} (target {k:g}); "
                    "try more points or a smaller k")
    wall = time.perf_counter() - begin - warm_wall  # all but the warm-up (its own entry)
    # a diagnostic, not timed (as the error tables), nor needed by a Chebyshev try that may
    # be refined (solve_on_nodes' diagnose=False: it asks the plan it keeps)
    residual = system.flow_speed(y, reached or current) if diagnose else math.nan
    return SteadyResult(
        v=v, converged=converged, iterations=total,
        k_reached=float(reached) if reached is not None else 0.0, stages=stages,
        residual=residual, message=message,
        wall_time_s=wall, warm_wall_time_s=warm_wall,
        warm_steps=warm_steps, warm_s=np.array(warm_times), warm_v=np.stack(warm_curves),
        warm_k=warm_k, interrupted=interrupted is not None, warm_ok=warm_ok,
        abandoned=abandoned,
    )


#: Where Newton does not converge after the warm-up, the flow goes on from the warm-up's last
#: curve for as long again as it has flowed, this many times at most (s = 10 -> 20 -> 40 for a
#: system with drift: a failing Kinova then spends 4x its warm-up's time, not 8x).
FLOW_ON = 2
#: Newton from an affine R's zero (:func:`_affine_zero`) takes at most this many iterations:
#: its steps are rounding.
AT_ONCE = 3


def solve_steady_flowing_on(model: Model, v0: np.ndarray, *, k: float, **options
                            ) -> SteadyResult:
    """:func:`solve_steady`, and where Newton did not converge from the warm-up's curve (not
    interrupted, the warm-up not stalled), the warm-up flow on from that curve for as long
    again as it has flowed, Newton tried from there, up to :data:`FLOW_ON` times: the flow
    approaches its limit, and Newton converges once the curve is in its region (PHLAME's
    three-link swing-up: Newton fails from the flow at s = 10 and 20, converges from 40).
    The history reported is the whole flow, its flow times continued.

    Before any of it, where R is affine (a linear system with a constant metric:
    :func:`_affine_zero`, two linearisations), Newton from the zero its first step lands on:
    the warm-up, which follows the flow to the same zero, is not run (the double integrator:
    54 backward-Euler steps, 20 of its 36 ms; the same plan to 7.7e-13)."""
    zero = _affine_zero(model, v0, k, options.get("lagrangian"), options.get("grid"))
    if zero is not None:
        at_once = solve_steady(model, zero, k=k, **{**options, "warm_s": 0.0, "k_start": k,
                                                     "max_iter": AT_ONCE, "progress": None})
        if at_once.converged and not at_once.interrupted:
            return dataclasses.replace(at_once, warm_v=np.asarray(v0, dtype=float)[None],
                                       message=f"Newton straight from the sketch: "
                                       f"{at_once.message}")
    result = solve_steady(model, v0, k=k, **options)
    warm_s = float(options.get("warm_s", 0.0))
    s_total, histories, tries = warm_s, [(0.0, result)], 0
    progress = options.get("progress")
    while (not result.converged and not result.interrupted and result.warm_ok
           and warm_s > 0 and tries < FLOW_ON):
        tries += 1
        offset = float(histories[-1][0] + histories[-1][1].warm_s[-1])
        longer = solve_steady(model, result.warm_v[-1], k=k, **{
            **options, "warm_s": s_total,
            "progress": None if progress is None else lambda s, at=offset: progress(at + s)})
        histories.append((offset, longer))
        s_total *= 2
        result = longer
    if tries == 0:
        return result
    s = np.concatenate([histories[0][1].warm_s] + [offset + r.warm_s[1:]
                                                 for offset, r in histories[1:]])
    v = np.concatenate([histories[0][1].warm_v] + [r.warm_v[1:] for _, r in histories[1:]])
    runs = [r for _, r in histories]
    message = (f"Newton did not converge from the warm-up flow at s = {warm_s:g}; the flow "
               f"went on to s = {float(s[-1]):.3g}, Newton tried {tries + 1} times: "
               f"{result.message}")
    return dataclasses.replace(
        result, message=message, warm_s=s, warm_v=v,
        warm_steps=sum(r.warm_steps for r in runs),
        warm_wall_time_s=sum(r.warm_wall_time_s for r in runs),
        wall_time_s=sum(r.wall_time_s for r in runs),
        iterations=sum(r.iterations for r in runs), stages=sum(r.stages for r in runs),
        flowed_on=tries)


#: Where R is affine, Newton's second step from the sketch (after the first, which lands on its
#: zero) is within this of the curve's size (rounding times its condition: 7e-12 on the double
#: integrator).
AFFINE = 1e-8


def _affine_zero(model: Model, v0: np.ndarray, k: float, lagrangian: Lagrangian | None,
                 grid: Discretisation | None) -> np.ndarray | None:
    """Where R is affine, its zero: the curve Newton's first step from ``v0`` lands on, where
    the second step from there is within AFFINE of the curve's size (rounding); else None (a
    nonlinear R, also one whose zero lies near ``v0``: the flow decides there).  Two
    linearisations."""
    v0 = np.asarray(v0, dtype=float)
    grid = Grid(len(v0), v0[0], v0[-1]) if grid is None else grid
    system = CovariantSystem(grid, lagrangian or Riemannian(model))

    def step(y: np.ndarray) -> tuple[np.ndarray, float]:
        R, lu = system.linearise(y, k)
        return _step_of(lu, R, lu.newton_step is not None)

    try:
        first, _ = step(v0[1:-1].ravel())
        zero = v0[1:-1].ravel() + first
        _, second = step(zero)
    except np.linalg.LinAlgError:
        return None
    curve = system.curve(zero)
    return curve if second <= AFFINE * (1.0 + float(np.abs(curve).max())) else None


#: A system with drift is solved on at most this many points first, then prolonged (issue 12:
#: Newton straight from a sketch fails on the double pendulum's 400 and 800 points).
COARSE_POINTS = 200


def solve_steady_coarse_first(model: Model, v0: np.ndarray, *, k: float,
                              coarse: int = COARSE_POINTS, **options) -> SteadyResult:
    """:func:`solve_steady` on ``coarse`` evenly spaced points first (the warm-up and the
    continuation in k there), then Newton at k on the N points of ``v0`` from the coarse
    plan's cubic spline: solve coarse, prolong, re-solve (where Newton does not converge
    from the prolonged plan, the warm-up flow runs again from it on the N points: the double
    pendulum's 200-point plan is too far from its 400-point one).  The warm-up history
    reported is the coarse one's, on the N points.  With N <= ``coarse`` it is
    :func:`solve_steady` itself."""
    v0 = np.asarray(v0, dtype=float)
    N = v0.shape[0]
    if N <= coarse:
        return solve_steady_flowing_on(model, v0, k=k, **options)
    t, tc = np.linspace(0.0, 1.0, N), np.linspace(0.0, 1.0, coarse)
    first = solve_steady_flowing_on(model, CubicSpline(t, v0, axis=0)(tc), k=k, **options)
    warm_v = CubicSpline(tc, first.warm_v, axis=1)(t)
    v1 = CubicSpline(tc, first.v, axis=0)(t)  # the coarse plan (or last curve), prolonged
    v1[0], v1[-1] = v0[0], v0[-1]
    if not first.converged or first.interrupted:
        return dataclasses.replace(first, v=v1, warm_v=warm_v, converged=False,
                                   message=first.message + f" (on {coarse} points first)")
    fine = solve_steady(model, v1, k=k, lagrangian=options.get("lagrangian"),
                        natural=options.get("natural", False))
    iterations, stages, wall = (first.iterations + fine.iterations, first.stages + fine.stages,
                                first.wall_time_s + fine.wall_time_s)
    if not fine.converged and not fine.interrupted:  # too far for Newton: flow there first
        fine = solve_steady(model, v1, k=k, **{**options, "k_start": k, "progress": None})
        iterations, stages = iterations + fine.iterations, stages + fine.stages
        wall += fine.wall_time_s + fine.warm_wall_time_s
    message = (f"{first.message} on {coarse} points; on {N} points from there: "
               f"{fine.message}")
    return dataclasses.replace(
        fine, message=message, iterations=iterations, stages=stages, wall_time_s=wall,
        warm_steps=first.warm_steps, warm_s=first.warm_s, warm_v=warm_v, warm_k=first.warm_k,
        warm_wall_time_s=first.warm_wall_time_s, warm_ok=first.warm_ok)


