"""Damped Newton on the steady GHF R(y, k) = 0, with chord steps and its acceptance tests.

Convergence is declared on the Newton step, |dy|_inf <= xtol (1 + |y|_inf): the residual is
a second difference and cannot fall below about eps |y| / h^2.  The matrix is that of a
backward-Euler step of length NEWTON_DS in flow time (:data:`NEWTON_DS`), which keeps it
regular where the solutions form a family.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.discretise.residual import CovariantSystem

if TYPE_CHECKING:
    from motionsketch_cli.factors import BandedLU

#: Newton stops when the step is below this (relative to the curve's size).
XTOL = 1e-11
#: Intermediate continuation stages stop at this step size: they only have to bring the next
#: predictor close (over the shipped problems 1e-3 gives the same final curves to 1e-11 as
#: 1e-6, in 95 iterations instead of 113).
STAGE_XTOL = 1e-3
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


@dataclass
class _Newton:
    y: np.ndarray
    converged: bool
    iterations: int
    lu: BandedLU | None  # the last Newton matrix, factorised (for the tangent predictor)
    first_step: float = np.inf  # |dy|_inf of the first step: how far the start was


def newton(system: CovariantSystem, y: np.ndarray, k: float, *, max_iter: int = 30,
           xtol: float = XTOL, reuse: bool = False, natural: bool = False,
           max_first: float = np.inf,
           settle: Callable[[np.ndarray], bool] | None = None) -> _Newton:
    """Damped Newton on R(y, k) = 0 from y, with backtracking on |R|_2.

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
    the curve's size (:data:`solvers.steady.FAR_PREDICTOR`).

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
    floor = system.grid.rounding_floor * size
    shift = 1.0 / NEWTON_DS

    def linearise(y: np.ndarray) -> tuple[np.ndarray, BandedLU | None]:
        try:
            return system.linearise(y, k, shift=shift)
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
            R_chord = system.residual(y + dy, k)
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
            if _monotone(system.residual(trial, k), lam, lu, dy, norm, natural):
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
