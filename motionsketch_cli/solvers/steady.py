"""The flow's limit s -> infinity directly: pseudo-transient warm-up, Newton, continuation in k.

The steady GHF solves R(v) = G v_tt + b(v, v_t) = 0 with fixed ends
(:mod:`geodesic`, the covariant form of eq. 9 at s -> infinity).  Newton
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
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from motionsketch_cli import interrupts
from motionsketch_cli.backends.symbolic.generated import check_along
from motionsketch_cli.discretise import chebyshev
from motionsketch_cli.discretise.residual import BandedLU, ChebyshevGrid, CovariantSystem, Grid
from motionsketch_cli.lagrangian import Lagrangian, Riemannian
from motionsketch_cli.model.base import Model
from motionsketch_cli.status import Status

#: Newton stops when the step is below this (relative to the curve's size).
XTOL = 1e-11
#: Intermediate continuation stages stop at this step size: they only have to bring the next
#: predictor close (over the shipped problems 1e-3 gives the same final curves to 1e-11 as
#: 1e-6, in 95 iterations instead of 113).
STAGE_XTOL = 1e-3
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
#: Newton's matrix is that of a backward-Euler step of this length in flow time (1/ds): it
#: keeps the matrix regular where the solutions form a family (Brockett's rotations about the
#: x3 axis make the plain Jacobian singular) and changes nothing else (ds h^2 >> 1).
NEWTON_DS = 1e3
#: Newton keeps its factors (``reuse``) once its steps contract faster than this ...
CHORD_THETA = 0.1
#: ... or at once where its first step is below this (relative to the curve's size): a stage
#: started that close (a tangent predictor's) is in Newton's quadratic region, where the chord
#: contracts like the step itself.  Measured over the shipped problems on nodes: one
#: linearisation fewer on the Panda plane and line, the rail, panda_obstacle, the unicycle
#: with an obstacle and the arms in the projector form, for one residual more where the chord
#: needs a second step; no iteration count up but panda_obstacle's (21 -> 22); 1e-3 costs the
#: seed-form arms, Brockett and the unicycles 1-2 iterations.
CHORD_FIRST = 1e-4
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
                "warm_steps": self.warm_steps}


@dataclass
class _Newton:
    y: np.ndarray
    converged: bool
    iterations: int
    lu: BandedLU | None  # the last Newton matrix, factorised (for the tangent predictor)
    first_step: float = np.inf  # |dy|_inf of the first step: how far the start was


def newton(system: CovariantSystem, y: np.ndarray, *, max_iter: int = 30,
           xtol: float = XTOL, reuse: bool = False, natural: bool = False,
           max_first: float = np.inf,
           settle: Callable[[np.ndarray], bool] | None = None) -> _Newton:
    """Damped Newton on R(y) = 0 from y, with backtracking on |R|_2.

    Stops when the step is below ``xtol`` (1 + |y|_inf), or when the contraction
    rate theta of the last two steps predicts the remaining error
    theta / (1 - theta) |dy| to be (Hairer & Wanner, Solving ODEs II, IV.8), or --
    on a grid with a rounding floor (spectral differentiation amplifies rounding like
    M^4) -- when the steps stop shrinking below that floor.
    The full step is tried with the linearisation the next iteration needs, so
    an accepted full step costs one evaluation of the Jacobian and nothing else.

    With ``reuse`` (where factorising costs several residuals: the dense Chebyshev
    Jacobian), once the steps contract faster than CHORD_THETA -- or from the first step on
    where that step is below CHORD_FIRST (1 + |y|_inf) -- the factors are kept and the next
    steps are chord steps, each costing one residual; the matrix is refreshed as soon as a
    chord step contracts more slowly than CHORD_THETA, or fails to decrease |R|.

    With ``max_first`` Newton gives up at once where its first step exceeds that fraction of
    the curve's size (:data:`FAR_PREDICTOR`).

    With ``settle``, asked once with the first iterate whose step is below STAGE_XTOL
    (1 + |y|_inf): True stops there, converged to that looser tolerance (the Chebyshev
    solve's curve that will be refined anyway: its last digits would be thrown away).  The
    iterates are the same either way.

    With ``natural`` a step y + lam dy is accepted by Deuflhard's natural monotonicity
    test instead of on |R|_2: the simplified Newton correction from the same factors must
    shrink, |J^-1 R(y + lam dy)| <= (1 - lam/4) |dy| (Deuflhard, Newton Methods for
    Nonlinear Problems, 3.3).  It is affine invariant: the k-weighted rows of a system with
    drift, which make |R|_2 stall the line search, do not count more than the others.
    """
    size = 1 + float(np.abs(y).max())
    tol, close = xtol * size, CHORD_FIRST * size
    floor = getattr(system.grid, "rounding_floor", 0.0) * size
    shift = 1.0 / NEWTON_DS

    def linearise(y: np.ndarray) -> tuple[np.ndarray, BandedLU | None]:
        try:
            return system.linearise(y, shift=shift)
        except np.linalg.LinAlgError:  # singular or non-finite Jacobian
            return np.full(y.shape, np.nan), None

    R, lu = linearise(y)
    previous = first = np.inf
    fresh = True  # lu factorises the Jacobian at y (else: at an earlier iterate)
    for it in range(1, max_iter + 1):
        if lu is None:
            return _Newton(y, False, it, None, first)
        solved = fresh and lu.newton_step is not None
        dy, step = _step_of(lu, R, solved)
        if not math.isfinite(step):
            return _Newton(y, False, it, None, first)
        if it == 1:
            first = step
            if step > max_first * size:
                return _Newton(y, False, it, None, first)
        theta = step / previous  # 0 on the first step: no rate known yet
        if settle is not None and step <= STAGE_XTOL * size:
            if settle(y + dy):
                return _Newton(y + dy, True, it, lu, first)
            settle = None  # asked once
        if step <= tol or (0 < theta < 0.5 and theta / (1 - theta) * step <= tol):
            return _Newton(y + dy, True, it, lu, first)
        if theta >= 0.5 and step <= floor:  # at rounding level: no step will be smaller
            return _Newton(y + dy, True, it, lu, first)
        if not fresh and not 0 < theta < CHORD_THETA:  # the old factors no longer serve
            R, lu = linearise(y)
            fresh, previous = True, np.inf
            continue
        norm = lu.residual_norm if solved else _norm(R)
        if reuse and (0 < theta < CHORD_THETA or (it == 1 and step <= close)):
            # a chord step: the residual alone
            R_chord = system.residual(y + dy)
            if np.isfinite(R_chord).all() and _norm(R_chord) <= (1 - 1e-4) * norm:
                y, R, previous, fresh = y + dy, R_chord, step, False
                continue
        R_full, lu_full = linearise(y + dy)
        if lu_full is not None and _monotone(R_full, 1.0, lu, dy, norm, natural,
                                             _size_of(lu_full)):
            y, R, lu, previous, fresh = y + dy, R_full, lu_full, step, True
            continue
        lam = 0.5
        while lam >= 1e-4:
            trial = y + lam * dy
            if _monotone(system.residual(trial), lam, lu, dy, norm, natural):
                break
            lam /= 2
        else:
            return _Newton(y, False, it, lu, first)
        y, previous, fresh = trial, np.inf, True
        R, lu = linearise(y)
    return _Newton(y, False, max_iter, lu, first)


def _monotone(R_trial: np.ndarray, lam: float, lu: BandedLU, dy: np.ndarray, norm: float,
              natural: bool, size: float | None = None) -> bool:
    """Whether the step lam dy of :func:`newton` is accepted: |R|_2 decreases (by the
    Armijo fraction 1e-4 lam), or with ``natural`` the simplified Newton correction
    |lu^-1 R(trial)| is at most (1 - lam/4) |dy|.  ``size``: |R_trial|_2 where known.  A
    trial that is not finite is refused (a finite |R|_2 says it is: the entries are looked
    at only where it is not)."""
    if natural:
        if not np.isfinite(R_trial).all():
            return False
        return _norm(lu.solve(-R_trial)) <= (1 - lam / 4) * _norm(dy)
    size = _norm(R_trial) if size is None else size
    if not math.isfinite(size) and not np.isfinite(R_trial).all():
        return False
    return size <= (1 - 1e-4 * lam) * norm


def _step_of(lu: BandedLU, R: np.ndarray, solved: bool) -> tuple[np.ndarray, float]:
    """Newton's step -lu^-1 R and its |.|_inf: where ``solved`` (the linearisation that gave
    ``lu`` solved for this R: native), the ones it worked out (the same numbers), else
    solved here."""
    if solved:
        return lu.newton_step, lu.step_size
    dy = lu.solve(-R)
    return dy, _absmax(dy)


def _size_of(lu: BandedLU) -> float | None:
    """|R|_2 of the residual a linearisation gave with ``lu``, where it worked it out
    (native: beside Newton's step), else None."""
    return lu.residual_norm if lu.newton_step is not None else None


def _norm(v: np.ndarray) -> float:
    """|v|_2 of a vector: numpy's norm (sqrt of v . v, the same number) without its
    dispatch, a few microseconds of each Newton step."""
    return math.sqrt(float(v @ v))


def _absmax(v: np.ndarray) -> float:
    """|v|_inf: ``np.abs(v).max()`` (the same number; NaN where v has one) without the
    method's Python wrappers."""
    return float(_MAXIMUM(np.abs(v)))


_MAXIMUM = np.maximum.reduce


def pseudo_transient(
    system: CovariantSystem, y: np.ndarray, *, s_end: float, ds0: float = DS0,
    max_steps: int = 60, ds_max: float | None = None,
) -> tuple[np.ndarray, list[float], list[np.ndarray], int, bool]:
    """Backward-Euler steps of G v_s = R(v) from y until the flow time passes ``s_end``,
    each at most ``ds_max`` long (a system with drift needs a genuine flow, not a leap).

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
                R, blocks, lu = system.linearise_blocks(y, shift=1.0 / ds)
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


def _tangent(system: CovariantSystem, lu: BandedLU, y: np.ndarray, k_next: float) -> np.ndarray:
    """The predictor y + k1 (1 - k1/k2) dy/dk, exact for y = y_inf + c/k."""
    k1 = system.k
    try:
        dydk = lu.solve(-system.k_derivative(y, at_rest=True))  # y: Newton's last curve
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
    grid: Grid | ChebyshevGrid | None = None,
    max_stages: int = 40,
    max_iter: int = 30,
    abandon: Callable[[np.ndarray], bool] | None = None,
    warm_ds_max: float | None = None,
    natural: bool = False,
    warm_ds0: float = DS0,
    settle: Callable[[np.ndarray], bool] | None = None,
    abandon_warm: Callable[[np.ndarray], bool] | None = None,
    diagnose: bool = True,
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
    grid : Grid or ChebyshevGrid, optional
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

    ``wall_time_s`` is the whole call's time but the warm-up's (``warm_wall_time_s``) and
    the diagnostic's.
    """
    begin = time.perf_counter()
    k = float(k)
    v0 = np.asarray(v0, dtype=float)
    N = v0.shape[0]
    grid = Grid(N, v0[0], v0[-1]) if grid is None else grid
    full = CovariantSystem(grid, lagrangian or Riemannian(model), k)
    y = v0[1:-1].ravel().copy()
    current = warm_k = k if k_start is None or k_start >= k else float(k_start)
    system = full.at_k(current)
    warm_steps, warm_times, warm_curves = 0, [0.0], [full.curve(y)]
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
                system, y, s_end=warm_s, ds0=warm_ds0, ds_max=warm_ds_max,
                max_steps=60 if warm_ds_max is None else 60 + int(4 * warm_s / warm_ds_max))
            if not ok:
                warm_ok = False
                message = (f"the warm-up flow at k = {current:g} stalled at s = "
                           f"{warm_times[-1]:.3g} of {warm_s:g}; ")
        warm_wall = time.perf_counter() - begin
        # no stage where the warm-up's curve already says the nodes are too few
        abandoned = bool(warm_steps and abandon_warm is not None and abandon_warm(full.curve(y)))
        while stages < max_stages and not abandoned:
            stages += 1
            system = full.at_k(current)
            start = y if lu is None else _tangent(full.at_k(reached), lu, y, current)
            last = current >= k
            predicted = lu is not None and not last  # an intermediate stage from the predictor
            result = newton(system, start,
                            max_iter=STAGE_ITER if predicted else max_iter,
                            xtol=XTOL if last else STAGE_XTOL,
                            reuse=grid.reuse_factors, natural=natural,
                            max_first=FAR_PREDICTOR if predicted else np.inf,
                            settle=(None if settle is None or not last else
                                    lambda y: settle(full.curve(y))))
            total += result.iterations
            if result.converged:
                predicted_from = reached  # the stage's start was predicted from there (None: not)
                y, reached, lu = result.y, current, result.lu
                if last:
                    break
                if abandon is not None and abandon(full.curve(y)):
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
    v = full.curve(y)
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
    residual = full.at_k(reached or current).flow_speed(y) if diagnose else math.nan
    return SteadyResult(
        v=v, converged=converged, iterations=total,
        k_reached=float(reached) if reached is not None else 0.0, stages=stages,
        residual=residual, message=message,
        wall_time_s=wall, warm_wall_time_s=warm_wall,
        warm_steps=warm_steps, warm_s=np.array(warm_times), warm_v=np.stack(warm_curves),
        warm_k=warm_k, interrupted=interrupted is not None, warm_ok=warm_ok,
        abandoned=abandoned,
    )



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
    from scipy.interpolate import CubicSpline

    v0 = np.asarray(v0, dtype=float)
    N = v0.shape[0]
    if N <= coarse:
        return solve_steady(model, v0, k=k, **options)
    t, tc = np.linspace(0.0, 1.0, N), np.linspace(0.0, 1.0, coarse)
    first = solve_steady(model, CubicSpline(t, v0, axis=0)(tc), k=k, **options)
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
        fine = solve_steady(model, v1, k=k, **{**options, "k_start": k})
        iterations, stages = iterations + fine.iterations, stages + fine.stages
        wall += fine.wall_time_s + fine.warm_wall_time_s
    message = (f"{first.message} on {coarse} points; on {N} points from there: "
               f"{fine.message}")
    return dataclasses.replace(
        fine, message=message, iterations=iterations, stages=stages, wall_time_s=wall,
        warm_steps=first.warm_steps, warm_s=first.warm_s, warm_v=warm_v, warm_k=first.warm_k,
        warm_wall_time_s=first.warm_wall_time_s, warm_ok=first.warm_ok)


#: The Chebyshev steady solve: the first nodes, the cap (the dense LU's cost grows like
#: (M n)^3; the car needs 64), and the largest trailing Chebyshev coefficient, relative to
#: the largest, of a resolved plan.
NODES_START, NODES_CAP = 16, 64
TAIL_TOL = 1e-5
#: An adaptive solve abandons its continuation in k as soon as a converged stage's tail
#: exceeds ABANDON * TAIL_TOL (it would not shrink at larger k) and refines from there.
ABANDON = 30.0
#: ... and ends the last stage at Newton's stage tolerance where the curve's tail already
#: exceeds SETTLE * TAIL_TOL (the finer nodes solve it to the end; the step then is ~1e-3
#: of the curve, its error ~1e-6, hence the margin): panda_obstacle refines 32 -> 40 -> 48
#: nodes at its target k, each solve to 1e-11 took 3-4 iterations.
SETTLE = 3.0
#: ... and before its first Newton stage where the warm-up's curve already has a tail over
#: WARM_ABANDON * TAIL_TOL.  That curve is not yet a geodesic and its tail a rougher
#: measure, hence the wider margin: on 16 nodes the shipped problems resolved there end
#: their warm-ups at tails up to 5.4e-4 (two_link_circular), the unicycle at 7.1e-3 (its
#: four Newton iterations at k_w on 16 nodes were thrown away at the first stage's tail,
#: 4.5e-4), the car at 3.3e-2 (its Newton at k_w then fails after 10 iterations).  Too
#: rough to predict from, too: the next nodes are 8 more (the prediction from the
#: unicycle's warm-up asked for 32 where 24 resolve it, from the car's for 40 where it
#: needs 64).
WARM_ABANDON = 200.0


def next_nodes(M: int, v: np.ndarray, tail_tol: float = TAIL_TOL) -> int:
    """How many nodes a plan with nodal values ``v`` (on M nodes) needs next: where the
    geometric decay of its Chebyshev coefficients (fitted from the third on) reaches
    ``tail_tol``, at least 8 more than M, a multiple of 8, at most NODES_CAP."""
    a = np.abs(chebyshev.coefficients(v))
    level = np.log10(np.maximum(a.max(axis=1) / max(a.max(), 1e-300), 1e-300))
    j = np.arange(2, M, dtype=float)
    slope, offset = _line(j, level[2:]) if M > 4 else (0.0, 0.0)
    needed = (np.log10(tail_tol) - offset) / slope + 3 if slope < -1e-3 else 2 * M
    return int(min(NODES_CAP, max(M + 8, 8 * np.ceil(needed / 8))))


def _line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """The least-squares line y ~ slope x + offset, in closed form (np.polyfit's fit, without
    its 70 us of scaled Vandermonde and SVD)."""
    dx = x - x.mean()
    slope = float(dx @ (y - y.mean())) / float(dx @ dx)
    return slope, float(y.mean()) - slope * float(x.mean())


@dataclass(frozen=True)
class Spectral:
    """The plan of a Chebyshev steady solve on its nodes.

    Attributes
    ----------
    t : ndarray, shape (M,)
        The Chebyshev–Gauss–Lobatto nodes on [0, 1].
    v : ndarray, shape (M, n)
        The plan's values at the nodes (the polynomial of degree M - 1 through them).
    tail : float
        Its largest trailing Chebyshev coefficient relative to its largest
        (:func:`chebyshev.tail`): how well M nodes resolve it.
    tried : tuple of int
        The node counts solved on, in order (more than one where the plan was refined).
    resolved : bool
        Whether ``tail`` is below the tolerance (else the node cap was hit, or the
        nodes given were too few).
    adaptive : bool
        Whether the node count was chosen by the tail (else given: ``solver.nodes``).
    """

    t: np.ndarray
    v: np.ndarray
    tail: float
    tried: tuple[int, ...]
    resolved: bool
    adaptive: bool = True

    @property
    def M(self) -> int:
        return len(self.t)

    @property
    def stats(self) -> dict[str, int | float | bool | str]:
        """The discretisation's facts, under the names the result file stores them by."""
        return {"discretisation": "chebyshev", "nodes": self.M,
                "nodes_tried": ",".join(map(str, self.tried)), "nodes_tail": self.tail,
                "nodes_resolved": self.resolved}

    def on(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """The plan and its velocity at ``t``, shapes (len(t), n) (or (n,) at a float),
        from the polynomial."""
        return self.polynomial(t), self.velocity(t)

    @functools.cached_property
    def polynomial(self) -> chebyshev.Polynomial:
        return chebyshev.Polynomial(self.v)

    @functools.cached_property
    def velocity(self) -> chebyshev.Polynomial:
        return self.polynomial.derivative()


def solve_on_nodes(
    model: Model,
    sketch: Callable[[np.ndarray], np.ndarray],
    *,
    k: float,
    k_start: float | None = None,
    warm_s: float = 0.0,
    lagrangian: Lagrangian | None = None,
    nodes: int | None = None,
    tail_tol: float = TAIL_TOL,
    warm_ds_max: float | None = None,
    natural: bool = False,
    warm_ds0: float = DS0,
) -> tuple[SteadyResult, Spectral]:
    """The steady solve on Chebyshev nodes (:class:`geodesic.ChebyshevGrid`), refined until
    the plan is resolved.

    ``sketch(t)`` gives the initial curve at any t (ends exactly the start and the goal).
    With ``nodes`` the solve uses that many.  Otherwise it starts on NODES_START nodes and,
    while the plan's trailing Chebyshev coefficients exceed ``tail_tol`` (a plan on too few
    nodes can converge to another curve: its tail says so) or Newton fails, solves again
    on as many nodes as the coefficients' decay asks for (:func:`next_nodes`; 8 more where
    Newton failed: an unconverged curve's tail means nothing; 8 more where the warm-up's
    curve already had too large a tail: :data:`WARM_ABANDON`) -- from the
    previous polynomial by Newton at k where it converged, from the sketch with the
    warm-up where it did not -- up to NODES_CAP.  ``Spectral.resolved`` is False where
    the cap was reached first.
    """
    begin = time.perf_counter()  # the whole, grids and refinements included
    M = nodes or NODES_START
    v0 = sketch(chebyshev.nodes(M))
    ends = v0[0].copy(), v0[-1].copy()  # the nodes' first and last: t = 0 and 1

    def too_few(v: np.ndarray, margin: float = ABANDON) -> bool:  # tails keep their size in k
        return nodes is None and len(v) < NODES_CAP and chebyshev.tail(v) > margin * tail_tol

    def from_sketch(M: int, v0: np.ndarray | None = None) -> SteadyResult:
        v0 = sketch(chebyshev.nodes(M)) if v0 is None else v0
        return solve_steady(model, v0, k=k, k_start=k_start,
                            warm_s=warm_s, lagrangian=lagrangian,
                            grid=ChebyshevGrid(M, ends[0], ends[1]), abandon=too_few,
                            warm_ds_max=warm_ds_max, natural=natural, warm_ds0=warm_ds0,
                            settle=lambda v: too_few(v, SETTLE),  # refined: no last digits
                            abandon_warm=lambda v: too_few(v, WARM_ABANDON), diagnose=False)

    result = first = from_sketch(M, v0)
    tried, iterations = [M], result.iterations
    tail = chebyshev.tail(result.v)
    while nodes is None and (not result.converged or tail > tail_tol) and M < NODES_CAP \
            and not result.interrupted:
        # the tail of a curve Newton did not converge on says nothing, a warm-up's too
        # little (WARM_ABANDON): then 8 more nodes
        finer = (next_nodes(M, result.v, tail_tol)
                 if result.converged or (result.abandoned and result.k_reached > 0)
                 else min(NODES_CAP, M + 8))
        if result.converged or result.abandoned:  # from the coarse plan, at its k
            v1 = chebyshev.resampling(M, finer) @ result.v
            again = solve_steady(model, v1, k=k, k_start=result.k_reached or result.warm_k,
                                 lagrangian=lagrangian, abandon=too_few, natural=natural,
                                 grid=ChebyshevGrid(finer, ends[0], ends[1]),
                                 settle=lambda v: too_few(v, SETTLE), diagnose=False)
            if not (again.converged or again.abandoned):  # no way on from there
                again = from_sketch(finer)
        else:
            again = from_sketch(finer)
        iterations += again.iterations
        M, result = finer, again
        tried.append(M)
        tail = chebyshev.tail(result.v)
    resolved = tail <= tail_tol
    message = result.message
    if len(tried) > 1:
        message += f" on {M} Chebyshev nodes (tried {', '.join(map(str, tried))})"
    if result.converged and not resolved:
        message += (f"; the plan is under-resolved on {M} nodes (trailing Chebyshev "
                    f"coefficients {tail:.1e} of its largest, tolerance {tail_tol:g}"
                    + (f"; at most {NODES_CAP} nodes" if nodes is None else "") + ")")
    # the history of the first solve's warm-up, every iteration and the time of all tries:
    # the whole call's but the first warm-up's (its own entry)
    wall = time.perf_counter() - begin - first.warm_wall_time_s
    # the flow's speed at the plan kept (solve_steady's diagnostic, not timed), at its k
    kept = CovariantSystem(ChebyshevGrid(M, ends[0], ends[1]), lagrangian or Riemannian(model),
                           result.k_reached or result.warm_k)
    residual = kept.flow_speed(result.v[1:-1].ravel())
    result = dataclasses.replace(
        result, message=message, iterations=iterations, wall_time_s=wall, residual=residual,
        warm_steps=first.warm_steps, warm_s=first.warm_s, warm_v=first.warm_v,
        warm_k=first.warm_k, warm_wall_time_s=first.warm_wall_time_s, warm_ok=first.warm_ok)
    return result, Spectral(t=chebyshev.nodes(M), v=result.v, tail=tail, tried=tuple(tried),
                            resolved=resolved, adaptive=nodes is None)
