"""The steady solve from a descent: :func:`solvers.descent.descend` from the sketch (on
:data:`solvers.descent.COARSE_POINTS` first), then Newton on R = 0 from its minimum
(:func:`solvers.steady.solve_steady`), or the minimum itself where Newton does not converge
from it or knows no limits the plan must keep; continued in the weight of the control limits'
penalty (:data:`LIMIT_STAGES`) until the plan's controls are within them."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

from motionsketch_cli.controls.table import control_excess, velocity
from motionsketch_cli.discretise.differences import Grid
from motionsketch_cli.discretise.residual import CovariantSystem
from motionsketch_cli.lagrangian import Lagrangian, Riemannian
from motionsketch_cli.model.base import Model
from motionsketch_cli.model.rank import check_along
from motionsketch_cli.solvers.descent import (
    BOUND_MARGIN,
    COARSE_POINTS,
    POLISH_ITER,
    DescentResult,
    descend,
    descend_coarse,
    descend_finer,
)
from motionsketch_cli.solvers.hermite_action import hermite_path
from motionsketch_cli.solvers.steady import SteadyResult, solve_steady
from motionsketch_cli.systems import control_system

#: The weights of the control limits' penalty the descent is continued in, relative to the
#: model's own (:meth:`model.base.Model.limits_weighted`), until the plan's controls are
#: within them: from the sketch a penalty of 1e4 leaves the descent unsettled in 600 steps
#: (the single swing-up limited to 2 N m), 1e2 settles but leaves 0.18 N m beyond, and from
#: there 1e3 then 1e4 bring it within (0.8 + 0.2 + 0.2 s).
LIMIT_STAGES = (1.0, 10.0, 100.0, 1000.0)
#: The nodes of a Hermite path's descent (:func:`_solve_hermite`): PHLAME's swing-ups of two
#: and three links settle on 41 in 0.4-0.5 s (their action's Hessian's condition grows as h^-4,
#: and the descent takes 2-8 times the steps on 200 points).
HERMITE_POINTS = 41


def solve_descended(model: Model, v0: np.ndarray, *, k: float, k_start: float | None = None,
                    lagrangian: Lagrangian | None = None, natural: bool = False,
                    bounds: tuple[np.ndarray, np.ndarray] | None = None,
                    horizon: float = 1.0, rule: str = "midpoint") -> SteadyResult:
    """:func:`_solve_descended`, and where the model holds its controls within limits
    (``enforced_control_limits``, a penalty in its action) and the plan's leave them, again
    from the plan with the penalty weighted more (:data:`LIMIT_STAGES`), until they are
    within; the first stage's descent is the history, the time every stage's."""
    first = result = _solve_descended(model, v0, k=k, k_start=k_start, lagrangian=lagrangian,
                                      natural=natural, bounds=bounds, horizon=horizon,
                                      rule=rule)
    if model.enforced_control_limits is None:
        return result
    spent, notes = result.wall_time_s, []
    for factor in LIMIT_STAGES[1:]:
        if (result.interrupted or not result.converged
                or _controls_within(model, result.v, horizon)):
            break
        result = _solve_descended(model.limits_weighted(factor), result.v, k=k, k_start=k,
                                  lagrangian=lagrangian, natural=natural, bounds=bounds,
                                  horizon=horizon, rule=rule)
        spent += result.wall_time_s + result.warm_wall_time_s  # the history is the first's
        notes.append(f"the torque limits' penalty {factor:g}x: {result.message}")
    if not notes:
        return result
    history = dict(warm_steps=first.warm_steps, warm_s=first.warm_s, warm_v=first.warm_v,
                   warm_k=first.warm_k, warm_wall_time_s=first.warm_wall_time_s,
                   warm_ok=first.warm_ok, descent=first.descent)
    return dataclasses.replace(result, wall_time_s=spent, **history,
                               message="; ".join([first.message, *notes]))


def _solve_descended(model: Model, v0: np.ndarray, *, k: float, k_start: float | None = None,
                     lagrangian: Lagrangian | None = None, natural: bool = False,
                     bounds: tuple[np.ndarray, np.ndarray] | None = None,
                     horizon: float = 1.0, rule: str = "midpoint") -> SteadyResult:
    """The steady solve from a descent: :func:`descend` from v0 (N, n) at k_w = min(k,
    ``k_start``), then Newton on R = 0 on the same N points from its curve, continued in k
    to ``k`` (:func:`solvers.steady.solve_steady` without its warm-up).

    Where Newton does not converge from the descent's minimum -- near an obstacle the two
    discretisations' solutions differ by h^2 times the barrier's curvature, and Newton's
    basin on R = 0 can be smaller than that -- the plan is the descent's minimum itself, the
    zero of grad E_h, itself a second-order discretisation of the steady GHF (the module
    docstring); at k > k_w the descent goes on at k from there.  It counts as converged where
    that descent did (``converged``, ``k_reached`` k), with the reason in the message.  So is
    a minimum that runs along one of the ``bounds`` (:func:`descend`; the interior points keep
    :data:`BOUND_MARGIN` inside them): Newton on R = 0 knows no bounds.

    On a grid of at least twice :data:`COARSE_POINTS` the descent runs on those first
    (:func:`descend_coarse`), and Newton starts from its minimum's cubic spline on the N
    points; it is kept where it converges within the bounds (its zero of R is the one the
    descent on the N points would lead to, one O(h^2) step away), else the descent goes on
    on the N points from the spline (:func:`descend_finer`) and Newton starts from there.
    A minimum on a bound goes the second way at once.

    The descent's history is the warm-up's (``warm_s``, ``warm_v``, ``warm_steps``: the kept
    steps, ``warm_wall_time_s``), and its message leads the result's."""
    k_w = k if k_start is None or k_start >= k else float(k_start)
    bounds = _inside(bounds)
    if rule == "hermite":
        return _solve_hermite(model, v0, k_w, bounds, horizon)

    def polish(v: np.ndarray) -> SteadyResult:
        return solve_steady(model, v, k=k, k_start=k_w, lagrangian=lagrangian,
                            natural=natural, max_iter=POLISH_ITER)

    coarse = descend_coarse(model, v0, k_w, bounds=bounds, horizon=horizon, rule=rule)
    tried = None
    if coarse is not None and coarse.converged and not (coarse.held or coarse.interrupted):
        tried = polish(coarse.v)  # Newton from the coarse minimum prolonged, if it may
        left = _left(model, tried.v, bounds, horizon) if tried.converged else None
        if tried.interrupted or (tried.converged and left is None):
            return dataclasses.replace(
                tried, message=f"{coarse.message}; on {len(v0)} points from its spline: "
                               f"{tried.message}", **_history(coarse, k_w))
    result = _descended_finer(model, coarse, v0, k, k_w, bounds, polish, lagrangian, horizon,
                              rule)
    if tried is None:
        return result
    why = left if tried.converged else tried.message
    return dataclasses.replace(
        result, wall_time_s=result.wall_time_s + tried.wall_time_s,
        message=f"{result.message}; first Newton from the {COARSE_POINTS}-point minimum's "
                f"spline, not kept: {why}")


def _descended_finer(model: Model, coarse: DescentResult | None, v0: np.ndarray, k: float,
                     k_w: float, bounds: tuple[np.ndarray, np.ndarray] | None,
                     polish: Callable[[np.ndarray], SteadyResult],
                     lagrangian: Lagrangian | None, horizon: float,
                     rule: str) -> SteadyResult:
    """:func:`solve_descended` from the descent on all the points (:func:`descend_finer`):
    Newton from its minimum, or that minimum itself where Newton does not converge."""
    down = descend_finer(model, coarse, v0, k_w, bounds=bounds, horizon=horizon, rule=rule)
    warm = _history(down, k_w)
    if down.interrupted:
        return SteadyResult(v=down.v, converged=False, iterations=0, k_reached=0.0, stages=0,
                            residual=math.nan, message=down.message, wall_time_s=0.0,
                            interrupted=down.interrupted, **warm)
    if down.held and down.converged:  # along a limit: no polish
        polished = SteadyResult(v=down.v, converged=False, iterations=0, k_reached=0.0,
                                stages=0, residual=math.nan, wall_time_s=0.0,
                                message="not tried: the minimum runs along a joint's limit")
    else:
        polished = polish(down.v)
        if polished.converged and not _controls_within(model, polished.v, horizon):
            polished = dataclasses.replace(polished, converged=False, message=(
                f"{polished.message}, but its controls leave the torque limits"))
    if polished.converged or polished.interrupted or not down.converged:
        return dataclasses.replace(polished, message=f"{down.message}; {polished.message}",
                                   **warm)
    begin = time.perf_counter()
    last = (descend(model, down.v, k, bounds=bounds, horizon=horizon, rule=rule) if k > k_w
            else down)
    why = check_along(model, last.v, np.linspace(0.0, 1.0, len(last.v)))
    converged = last.converged and not last.interrupted and why is None
    then = (f"; at k = {k:g} from there: {last.message}" if last is not down else "")
    verdict = (("the plan is the descent's minimum within the joint limits "
                "(1 mrad inside)" if last.held else
                "the plan is the descent's minimum (a zero of the action's gradient)")
               if converged else
               f"the plan is the descent's last curve ({why or last.message})")
    why_not = ("" if down.held else
               f"; Newton on R = 0 did not converge from it ({polished.message})")
    message = f"{down.message}{why_not}{then}; {verdict}"
    system = CovariantSystem(Grid(len(last.v), last.v[0], last.v[-1]),
                             lagrangian or Riemannian(model))
    return dataclasses.replace(
        polished, v=last.v, converged=converged, k_reached=k if converged else 0.0,
        message=message, interrupted=last.interrupted,
        residual=system.flow_speed(last.v[1:-1].ravel(), k),
        wall_time_s=polished.wall_time_s + time.perf_counter() - begin, **warm)


def _solve_hermite(model: Model, v0: np.ndarray, k: float,
                   bounds: tuple[np.ndarray, np.ndarray] | None, horizon: float
                   ) -> SteadyResult:
    """The plan of a mechanical system on its Hermite path (:mod:`solvers.hermite_action`):
    :func:`descend` on :data:`HERMITE_POINTS` nodes (v0 (N, n)'s own Hermite path there), and
    the minimum's path on the N points, which is its own Hermite path there (its velocities
    its derivative).  No Newton on R = 0 follows: the path's action is the effort alone (k =
    infinity, the velocities the coordinates' derivative), whose minimum is not R's zero at k;
    the ``bounds`` come drawn inside already (:func:`_inside`)."""
    N = len(v0)
    t, nodes = np.linspace(0.0, 1.0, N), np.linspace(0.0, 1.0, min(HERMITE_POINTS, N))
    start = hermite_path(v0, nodes, horizon)
    start[0], start[-1] = v0[0], v0[-1]
    down = descend(model, start, k, bounds=bounds, horizon=horizon, rule="hermite")
    curves = hermite_path(down.curves, t, horizon)
    curves[0] = v0  # the sketch itself
    curves[:, 0], curves[:, -1] = v0[0], v0[-1]
    why = None if down.interrupted else check_along(model, curves[-1], t)
    converged = down.converged and not down.interrupted and why is None
    verdict = ("the plan is the minimum's Hermite path on the grid" if converged else
               f"the plan is the descent's last curve's Hermite path ({why or down.message})")
    message = (f"descent on the Hermite path of {len(nodes)} nodes: {down.message}; "
               f"{verdict}")
    # the descent's time is the history's (the warm-up's): no Newton follows
    return SteadyResult(v=curves[-1], converged=converged, iterations=0,
                        k_reached=k if converged else 0.0, stages=0, residual=math.nan,
                        message=message, wall_time_s=0.0, interrupted=down.interrupted,
                        nodes=down.v, **{**_history(down, k), "warm_v": curves})


def _inside(bounds: tuple[np.ndarray, np.ndarray] | None
            ) -> tuple[np.ndarray, np.ndarray] | None:
    """The ``bounds`` drawn :data:`BOUND_MARGIN` inside, where the range leaves room for it."""
    if bounds is None:
        return None
    lower, upper = (np.asarray(b, dtype=float) for b in bounds)
    room = upper - lower > 4 * BOUND_MARGIN
    return (np.where(room, lower + BOUND_MARGIN, lower),
            np.where(room, upper - BOUND_MARGIN, upper))


def _history(down: DescentResult, k_w: float) -> dict:
    """The descent ``down`` at k_w as a steady result's warm-up (:class:`SteadyResult`)."""
    return dict(warm_steps=down.kept, warm_s=down.s, warm_v=down.curves, warm_k=k_w,
                warm_wall_time_s=down.wall_time_s, warm_ok=down.converged, descent=True)


def _left(model: Model, v: np.ndarray, bounds: tuple[np.ndarray, np.ndarray] | None,
          horizon: float) -> str | None:
    """Which of the limits the curve v (N, n) leaves, in words; None within them all."""
    if not _within(v, bounds):
        return "it left the joint limits"
    if not _controls_within(model, v, horizon):
        return "its controls left the torque limits"
    return None


def _controls_within(model: Model, v: np.ndarray, horizon: float) -> bool:
    """Whether the controls of the curve v (N, n) (eq. 13, at its points) are within the
    limits the model enforces on them (``enforced_control_limits``: Newton on R = 0 knows
    none, the descent's action holds them)."""
    if model.enforced_control_limits is None:
        return True
    t = np.linspace(0.0, 1.0, len(v))
    u = control_system(model, horizon).controls(v, velocity(v, t))
    return not control_excess(model, u) > 0.0


def _within(v: np.ndarray, bounds: tuple[np.ndarray, np.ndarray] | None) -> bool:
    """Whether the interior points of v (N, n) are within the ``bounds``."""
    return bounds is None or bool(((v[1:-1] >= bounds[0]) & (v[1:-1] <= bounds[1])).all())
