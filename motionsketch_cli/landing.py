"""Exact landing: Gauss-Newton on the end-point map of the control system.

The GHF's plan is admissible only as k -> infinity, so the controls it yields
miss the goal by O(1/k).  Starting from them, each step here finds the
minimum-energy change of u that cancels the miss to first order:

    x(1) - goal = r,   d x(1) = int_0^1 Psi(t) B(t) du(t) dt   (linearised eq. 1)

with B = F_f(x(t)), A = d(F_f(x) u)/dx along the followed path and Psi(t) the
transition matrix from t to 1 of dz/dt = A z.  Minimising int |du|^2 subject to
d x(1) = -r gives

    du(t) = -B(t)^T Psi(t)^T W^+ r,   W = int Psi B B^T Psi^T dt   (the Gramian).

The end point is always computed by the tight integration of
:func:`controls.follow`; Psi is propagated on the solver's grid by the
trapezoidal rule from A at the grid points (all evaluated at once), an O(h^2)
Jacobian -- enough for Gauss-Newton to converge to the integrator's accuracy
in two or three steps.  W^+ is a least-squares inverse: where holonomic
constraints confine the system, W is singular in their normal directions, in
which the controls cannot (and need not) move the end point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import trapezoid

from .compiled import CompiledProblem
from .controls import follow

#: Stop when |x(1) - goal| falls below this.
LANDING_TOL = 1e-9
#: A correction that stalls (the integrator's accuracy) below this has landed.
LANDED = 1e-6
#: Directions of the Gramian weaker than this (relative) are left alone: the controls cannot
#: move the end point across a holonomic constraint.
GRAMIAN_RCOND = 1e-9


@dataclass(frozen=True)
class Correction:
    """Corrected controls and the path they produce.

    Attributes
    ----------
    u : ndarray, shape (N, p)
    x : ndarray, shape (N, n)
    iterations : int
    misses : tuple of float
        |x(1) - goal| before each step and after the last.
    converged : bool
    message : str
    wall_time_s : float
    """

    u: np.ndarray
    x: np.ndarray
    iterations: int
    misses: tuple[float, ...]
    converged: bool
    message: str
    wall_time_s: float


def _transitions(compiled: CompiledProblem, t: np.ndarray, x: np.ndarray,
                 u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Psi_i (transition t_i -> 1) and B_i = F_f(x_i) at every grid point."""
    F, dF = compiled.functions["jet1"](x)
    B = F[..., compiled.m:]
    # A_i = sum_j u_j dF_f[:, j]/dx, A[i, a, m] = d(F_f u)_a / dx_m
    A = np.einsum("...mak,...k->...am", dF[..., compiled.m:], u)
    h = np.diff(t)[:, None, None]
    eye = np.eye(compiled.n)
    # trapezoid: (I - h/2 A_{i+1}) z_{i+1} = (I + h/2 A_i) z_i, all steps at once
    step = np.linalg.solve(eye - h / 2 * A[1:], eye + h / 2 * A[:-1])
    Psi = np.empty_like(A)
    Psi[-1] = eye
    for i in range(len(t) - 2, -1, -1):  # a product of n x n matrices, inherently sequential
        Psi[i] = Psi[i + 1] @ step[i]
    return Psi, B


def correct_controls(
    compiled: CompiledProblem, t: np.ndarray, u: np.ndarray, *, max_steps: int = 6,
    tol: float = LANDING_TOL,
) -> Correction:
    """Gauss-Newton steps on the end-point map from the controls ``u`` (shape (N, p))."""
    begin = time.perf_counter()
    u = np.array(u, dtype=float)
    x, message = follow(compiled, t, u)
    goal = np.asarray(compiled.goal, dtype=float)
    tried: list[tuple[float, np.ndarray, np.ndarray]] = []
    for it in range(max_steps + 1):
        if not np.isfinite(x).all():
            break
        miss = float(np.linalg.norm(x[-1] - goal))
        tried.append((miss, u, x))
        if miss <= tol or it == max_steps or (it > 1 and miss > 0.5 * tried[-2][0]):
            break  # landed, out of steps, or stalled at the integrator's accuracy
        Psi, B = _transitions(compiled, t, x, u)
        PB = Psi @ B
        W = trapezoid(PB @ np.swapaxes(PB, -1, -2), t, axis=0)
        mu = np.linalg.lstsq(W, x[-1] - goal, rcond=GRAMIAN_RCOND)[0]
        u = u - np.einsum("...ak,a->...k", PB, mu)
        x, message = follow(compiled, t, u)
    if not tried:
        return Correction(u=u, x=x, iterations=0, misses=(), converged=False,
                          message=f"the controls do not integrate: {message}",
                          wall_time_s=time.perf_counter() - begin)
    misses = tuple(m for m, _, _ in tried)
    best = int(np.argmin(misses))
    _, u, x = tried[best]
    iterations = len(tried) - 1
    converged = misses[best] <= LANDED
    if converged:
        text = f"landed within {misses[best]:.1e} of the goal in {best} Gauss-Newton steps"
    else:
        text = (f"the correction stopped after {iterations} steps at {misses[best]:.2e} from the "
                f"goal (from {misses[0]:.2e})")
    return Correction(u=u, x=x, iterations=best, misses=misses,
                      converged=converged, message=text, wall_time_s=time.perf_counter() - begin)
