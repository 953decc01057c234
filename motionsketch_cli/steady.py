"""The flow's limit s -> infinity directly: Newton on the discretised geodesic equation.

    R(v) = v_tt + Gamma(v)(v_t, v_t) = 0,   v(0) = start, v(1) = goal,

on the same grid and with the same exact block-tridiagonal Jacobian as the
method of lines (:class:`flow.Discretisation`), with a backtracking line
search on |R|.  Newton straight from a sketch may converge to a useless
stationary point (the unicycle's straight line), so the default path warm-
starts it from a short flow (``auto``).  Large k is reached by continuation:
k is raised geometrically, each Newton solve starting from the last, the step
shrinking where Newton fails.

Convergence is declared on the Newton step, |dv|_inf <= ``xtol`` (1 + |v|_inf):
the residual itself is a second difference and cannot fall below about
eps |v| / h^2, so a residual tolerance would have to scale like 1/h^2.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_banded

from .compiled import CompiledProblem
from .flow import Discretisation

#: Newton stops when the step is below this (relative to the curve's size).
XTOL = 1e-11


@dataclass(frozen=True)
class SteadyResult:
    """Outcome of a Newton solve of the steady GHF.

    Attributes
    ----------
    v : ndarray, shape (N, n)
        The last iterate (the solution if ``converged``).
    converged : bool
    iterations : int
        Newton iterations, over all continuation stages.
    k_reached : float
        The largest k at which Newton converged (the target k on success).
    stages : int
        Continuation stages tried.
    residual : float
        max |R| at the last iterate.
    message : str
    wall_time_s : float
    """

    v: np.ndarray
    converged: bool
    iterations: int
    k_reached: float
    stages: int
    residual: float
    message: str
    wall_time_s: float


def newton(
    disc: Discretisation, y: np.ndarray, *, max_iter: int = 30, xtol: float = XTOL
) -> tuple[np.ndarray, bool, int, float]:
    """Damped Newton on ``disc.rhs(y) = 0``; returns (y, converged, iterations, max|R|)."""
    R = disc.rhs(0.0, y)
    norm = float(np.linalg.norm(R))  # the 2-norm: |R|^2 decreases along a Newton step
    scale = 1 + float(np.abs(y).max())
    for it in range(1, max_iter + 1):
        try:
            bw = disc.bandwidth
            dy = solve_banded((bw, bw), disc.jacobian_banded(y), -R, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):  # singular or non-finite Jacobian
            return y, False, it, float(np.abs(R).max())
        if not np.isfinite(dy).all():
            return y, False, it, float(np.abs(R).max())
        if float(np.abs(dy).max()) <= xtol * scale:
            return y, True, it, float(np.abs(R).max())
        lam = 1.0
        while lam >= 1e-4:
            trial = y + lam * dy
            R_trial = disc.rhs(0.0, trial)
            norm_trial = float(np.linalg.norm(R_trial))
            if np.isfinite(norm_trial) and norm_trial <= (1 - 1e-4 * lam) * norm:
                break
            lam /= 2
        else:
            return y, False, it, float(np.abs(R).max())
        y, R, norm = trial, R_trial, norm_trial
        if lam * float(np.abs(dy).max()) <= xtol * scale:
            return y, True, it, float(np.abs(R).max())
    return y, False, max_iter, float(np.abs(R).max())


def solve_steady(
    compiled: CompiledProblem,
    v0: np.ndarray,
    *,
    k: float | None = None,
    k_start: float | None = None,
    max_stages: int = 40,
    max_iter: int = 30,
) -> SteadyResult:
    """Solve R(v) = 0 at penalty ``k`` from the curve ``v0`` (shape (N, n)).

    If ``k_start`` is given (and below k), continue in k from it: k_start,
    k_start q, ... up to k, with q = 10 at first, and q -> sqrt(q) after a
    failed stage (retried from the last converged curve).
    """
    begin = time.perf_counter()
    k = compiled.k if k is None else float(k)
    N = v0.shape[0]
    y = np.asarray(v0, dtype=float)[1:-1].ravel().copy()
    current = k if k_start is None or k_start >= k else float(k_start)
    reached, factor, total, stages = None, 10.0, 0, 0
    norm = np.inf
    while stages < max_stages:
        stages += 1
        disc = Discretisation(compiled.with_k(current), N)
        y_new, ok, its, norm = newton(disc, y, max_iter=max_iter)
        total += its
        if ok:
            y, reached = y_new, current
            if current >= k:
                break
            current = min(k, current * factor)
        else:
            if reached is None or factor < 1.01:
                break
            factor = np.sqrt(factor)
            current = min(k, reached * factor)
    converged = reached is not None and reached >= k
    if converged:
        message = f"Newton converged at k = {k:g} ({total} iterations, {stages} stages)"
    elif reached is None:
        message = f"Newton did not converge at k = {current:g} from the initial curve"
    else:
        message = (f"continuation in k stalled at k = {reached:g} (target {k:g}); "
                   "try more points or a smaller k")
    return SteadyResult(
        v=Discretisation(compiled, N).curve(y), converged=converged, iterations=total,
        k_reached=float(reached) if reached is not None else 0.0, stages=stages,
        residual=norm, message=message, wall_time_s=time.perf_counter() - begin,
    )
