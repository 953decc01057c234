"""Exact landing: Newton on the end-point map of the control system, on the solver's grid.

The GHF's plan is admissible only as k -> infinity, so the controls it yields
miss the goal by O(1/k).  The correction solves, for the controls u_i at the N
grid points and the states x_1 .. x_{N-1} together,

    x_{j+1} = Phi_j(x_j; u_j, u_{j+1/2}, u_{j+1})    (one RK4 step of eq. 1, x_0 = start)
    x_{N-1} = goal,

where u_{j+1/2} is the cubic spline of the u_i at the midpoint (the interpolant
:func:`controls.follow` integrates), so that the grid path is that integration
up to RK4's O(h^4) error.  The system is underdetermined; each step takes the
minimum-energy change of u that satisfies its linearisation (a Gauss-Newton
step of the end-point map, with the defects c_j = x_{j+1} - Phi_j solved at
the same time):

    dx_{j+1} = A_j dx_j + B_j du - c_j,      A_j = dPhi_j/dx_j (chain rule through the stages)

    J du = goal - x_{N-1} + sum_j Psi_{j+1} c_j,   J = sum_j Psi_{j+1} B_j,
    du = Q^-1 J^T mu,   (J Q^-1 J^T) mu = goal - x_{N-1} + sum_j Psi_{j+1} c_j,

where u^T Q u = int |u(t)|^2 dt for the interpolated u(t) (Simpson's rule on
the nodes and midpoints the steps use): the change of least energy of the
control really applied, and a smooth one (a diagonal Q, the trapezoid
weights alone, lets du oscillate at the grid's scale near the ends).  The
spline's midpoints depend on every node (a dense operator), so J and Q use
the local cubic through the four nearest nodes instead, which differs from the
spline by O(h^4): Q is banded and everything is O(N), while the residual
(the defects) keeps the exact spline, so the iteration still converges to the
spline's solution, at a linear rate of order h^4 instead of quadratically --
indistinguishable in two or three steps;

and Psi_j = A_{N-2} ... A_j the transition to the end, obtained from one
banded triangular solve (LAPACK tbtrs) with the block-bidiagonal matrix of the
recursion instead of a loop over the grid.  J Q^-1 J^T is the controllability
Gramian; it is inverted in the least-squares sense, because where holonomic
constraints confine the system it is singular in their normal directions, in
which the controls cannot (and need not) move the end point.

The iteration starts from the plan itself (x_i = v(t_i)), whose defects are
already O(1/k); two or three steps land it to 1e-12 on the grid.  A system with
drift, unstable as a swing-up is, takes Phi_j extrapolated from one RK4 step and
two half steps instead (``extrapolate``: O(h^5)), with the same Newton matrix.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.controls.bounded import StatePath, bounded_step
from motionsketch_cli.controls.follow import rk4_step
from motionsketch_cli.controls.shooting import Saddle
from motionsketch_cli.lazy import library
from motionsketch_cli.splines import CubicSpline
from motionsketch_cli.status import Status
from motionsketch_cli.systems import ControlSystem

if TYPE_CHECKING:
    import scipy.linalg as linalg
    import scipy.linalg.lapack as lapack
    import scipy.sparse as sps
else:  # imported at the first landing (none of it on a command that only reads a result)
    linalg = library("scipy.linalg")
    lapack = library("scipy.linalg.lapack")
    sps = library("scipy.sparse")

#: Stop when the defects and the end-point miss are below this (relative to the state's size).
LANDING_TOL = 1e-11
#: A correction whose residual stalls below this has landed.
LANDED = 1e-6
#: Directions of the Gramian weaker than this (relative) are left alone: the controls cannot
#: move the end point across a holonomic constraint.
GRAMIAN_RCOND = 1e-9
#: The same for a system without holonomic constraints, whose Gramian is regular but may be
#: ill-conditioned: an unstable system's (the double pendulum's swing-up: at 1e-9 the
#: landing stalls at a residual of 3e-3, at 1e-12 it lands to 2e-15 in four steps).
FREE_RCOND = 1e-14
#: Why a landing stopped where the state or its Jacobian stopped being finite.
NON_FINITE = "the controls drive the state to non-finite values"
#: ... where the linearised control system (the defects' Jacobian in the states) is singular,
#: and where the end point's Gramian cannot be inverted.
SINGULAR = "the linearised control system is singular"
NO_GRAMIAN = "the controllability Gramian is not finite or cannot be inverted"
#: A landing by multiple shooting keeps its steps' Jacobians and its saddle's factors (a chord
#: step: the step map's values alone) while each step divides its residual by 1 / CHORD at
#: least; where one does not, it takes them afresh.
CHORD = 0.05


def gramian_solve(gramian: np.ndarray, r: np.ndarray, rcond: float = GRAMIAN_RCOND,
                  rest: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The least-squares solution of gramian mu = r for a symmetric positive semidefinite
    Gramian, eigenvalues below GRAMIAN_RCOND of the largest treated as zero (what
    ``lstsq`` does with that rcond, by a symmetric eigendecomposition: five times faster
    on the n x n Gramians here; the landing on a uniform grid keeps ``lstsq``, whose
    rounding its recorded numbers carry).  With ``rest`` also the dropped eigenvectors as
    columns: the directions no step of the linearised system moves the end point along
    (the holonomic constraints' normals there)."""
    inverse = GramianInverse(gramian, rcond)
    return (inverse(r), inverse.rest) if rest else inverse(r)


class GramianInverse:
    """The least-squares inverse of a symmetric positive semidefinite Gramian
    (:func:`gramian_solve`), kept for several right-hand sides (a landing's chord steps):
    its eigendecomposition, the eigenvalues below ``rcond`` of the largest dropped."""

    def __init__(self, gramian: np.ndarray, rcond: float) -> None:
        # LAPACK's divide and conquer, as numpy's eigh, without its gufunc machinery and
        # without a switch between numpy's and scipy's OpenBLAS: 2.7 against 8.4 us a call
        # on 3 x 3
        w, V, info = lapack.dsyevd(gramian)
        if info != 0:
            raise np.linalg.LinAlgError(f"syevd info {info}")
        # ascending: the eigenvalues kept are the last ones (slices, not masks)
        cut = rcond * max(-float(w[0]), float(w[-1]), 1e-300)
        first = int(np.searchsorted(w, cut, side="right"))
        self.V, self.w = V[:, first:], w[first:]
        #: the dropped eigenvectors as columns (the holonomic constraints' normals)
        self.rest = V[:, :first]

    def __call__(self, r: np.ndarray) -> np.ndarray:
        """mu, the least-squares solution of gramian mu = r."""
        return self.V @ ((self.V.T @ r) / self.w)


@dataclass(frozen=True)
class Correction:
    """Corrected controls and the path they produce on the grid.

    Attributes
    ----------
    u : ndarray, shape (N, p)
    x : ndarray, shape (N, n)
        The grid path (RK4 on the solver's grid) of the corrected controls.
    iterations : int
    misses : tuple of float
        The residual max(|defects|, |x_{N-1} - goal|) before each step and after
        the last; once the defects vanish it is the end point's miss.
    converged : bool
    message : str
    wall_time_s : float
    shooting : bool
        Whether it landed by multiple shooting (:mod:`controls.shooting`).
    """

    u: np.ndarray
    x: np.ndarray
    iterations: int
    misses: tuple[float, ...]
    converged: bool
    message: str
    wall_time_s: float
    shooting: bool = False

    @property
    def status(self) -> Status:
        """``finished`` (landed) or ``newton_failed``."""
        return Status.FINISHED if self.converged else Status.NEWTON_FAILED

    @property
    def stats(self) -> dict[str, int | float | bool | str]:
        """Counts and wall time, under the names the result file stores them by."""
        return {"correction_steps": self.iterations, "correction_landed": self.converged,
                "correction_message": self.message,
                "correction_wall_time_s": self.wall_time_s}


#: Weights of the cubic through four neighbouring nodes at the middle of an interval: the
#: midpoint controls of the RK4 steps (interior, first interval, last interval).
_INTERIOR = np.array([-1.0, 9.0, 9.0, -1.0]) / 16
_FIRST = np.array([5.0, 15.0, -5.0, 1.0]) / 16


@lru_cache(maxsize=8)
def _midpoint_operators(N: int) -> tuple[sps.csr_matrix, np.ndarray]:
    """S with u_{j+1/2} = (S u)_j, the local cubic interpolant, and the Cholesky factor of
    its Gram matrix Q (banded upper storage), int u(t)^2 dt ~ u^T Q u by Simpson's rule:
    Q = diag(h/3 inside, h/6 at the ends) + 2h/3 S^T S."""
    S = _local_cubic(N)
    Q = _gram(N).todia()
    band = np.zeros((4, N))  # upper band storage: band[3 - d, j] = Q[j - d, j]
    for d in range(4):
        band[3 - d, d:] = Q.diagonal(d)
    return S, linalg.cholesky_banded(band)


@lru_cache(maxsize=8)
def _local_cubic(N: int) -> sps.csr_matrix:
    """S of :func:`_midpoint_operators`: u_{j+1/2} = (S u)_j by the cubic through the four
    nearest nodes."""
    rows = np.repeat(np.arange(N - 1), 4)
    first = np.clip(np.arange(N - 1) - 1, 0, N - 4)  # the first of the four nodes used
    cols = (first[:, None] + np.arange(4)).ravel()
    weights = np.tile(_INTERIOR, (N - 1, 1))
    weights[0], weights[-1] = _FIRST, _FIRST[::-1]
    return sps.csr_matrix((weights.ravel(), (rows, cols)), shape=(N - 1, N))


@lru_cache(maxsize=8)
def _gram(N: int) -> sps.csr_matrix:
    """Q of :func:`_midpoint_operators`, sparse."""
    h = 1.0 / (N - 1)
    S = _local_cubic(N)
    w = np.full(N, h / 3)
    w[[0, -1]] = h / 6
    return (sps.diags(w) + (2 * h / 3) * (S.T @ S)).tocsr()


def _through_controls(adjoint: np.ndarray, B0: np.ndarray, Bm: np.ndarray, B1: np.ndarray,
                      S: sps.csr_matrix) -> np.ndarray:
    """The gradients in the controls (N, k, p) of k linear functions of the grid path's
    states whose adjoints on the steps are ``adjoint`` (N - 1, k, n): through u_j (B0),
    u_{j+1/2} (Bm, by the local cubic S) and u_{j+1} (B1) of each step."""
    N1, k, _ = adjoint.shape
    p = B0.shape[-1]
    out = np.zeros((N1 + 1, k, p))
    out[:-1] += adjoint @ B0
    out[1:] += adjoint @ B1
    out += (S.T @ (adjoint @ Bm).reshape(N1, k * p)).reshape(N1 + 1, k, p)
    return out


def _state_path(x: np.ndarray, c: np.ndarray, ab: np.ndarray, B: tuple[np.ndarray, ...],
                S: sps.csr_matrix, limits: tuple[np.ndarray, np.ndarray]) -> StatePath:
    """The grid path's states after a landing step, to first order (:class:`bounded.
    StatePath`): x + dx with L dx = B du - c (the recursion's band ``ab``, the step's
    Jacobians B = (B0, Bm, B1) in the controls), and the rows of X by the adjoint solves
    L^T z = e (the local cubic's midpoints, as J's)."""
    N, n = x.shape
    B0, Bm, B1 = B

    def solve(g: np.ndarray) -> np.ndarray:
        out = np.zeros((N, n))
        out[1:] = lapack.dtbtrs(ab, g.reshape(-1, 1), uplo="L")[0].reshape(N - 1, n)
        return out

    def apply(du: np.ndarray) -> np.ndarray:
        g = (np.einsum("jap,jp->ja", B0, du[:-1]) + np.einsum("jap,jp->ja", Bm, S @ du)
             + np.einsum("jap,jp->ja", B1, du[1:]))
        return solve(g)

    def rows(nodes: np.ndarray, coords: np.ndarray) -> np.ndarray:
        e = np.zeros(((N - 1) * n, len(nodes)))
        e[(nodes - 1) * n + coords, np.arange(len(nodes))] = 1.0
        z = lapack.dtbtrs(ab, e, uplo="L", trans="T")[0].reshape(N - 1, n, len(nodes))
        return np.moveaxis(_through_controls(np.swapaxes(z, 1, 2), B0, Bm, B1, S), 1, 0)

    return StatePath(base=x + solve(-c), apply=apply, rows=rows, limits=limits)


@lru_cache(maxsize=8)
def _not_a_knot(N: int) -> tuple[np.ndarray, np.ndarray]:
    """LU factors (gbtrf) of the system for the second derivatives M of the not-a-knot cubic
    spline on N uniform points: M_{j-1} + 4 M_j + M_{j+1} = 6 (second difference) / h^2
    inside, M_0 - 2 M_1 + M_2 = 0 and its mirror (a continuous third derivative at t_1 and
    t_{N-2})."""
    ab = np.zeros((7, N))  # bands 2 + 2, and 2 rows for the fill-in; row 4 is the diagonal
    ab[4] = 4.0
    ab[3, 1:] = ab[5, :-1] = 1.0
    ab[4, [0, -1]] = 1.0
    ab[3, 1], ab[2, 2] = -2.0, 1.0  # first row: M_0 - 2 M_1 + M_2
    ab[5, -2], ab[6, -3] = -2.0, 1.0  # last row: M_{N-3} - 2 M_{N-2} + M_{N-1}
    lu, piv, info = lapack.dgbtrf(ab, 2, 2)
    assert info == 0
    return lu, piv


def midpoints(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """u at the interval midpoints, from the cubic spline :func:`controls.follow` integrates
    (the not-a-knot spline, :class:`splines.CubicSpline`, here on the uniform grid in closed
    form):
    u(t_j + h/2) = (u_j + u_{j+1}) / 2 - h^2 (M_j + M_{j+1}) / 16."""
    if len(t) < 4:
        return CubicSpline(t, u, axis=0)(0.5 * (t[1:] + t[:-1]))
    h, M = _second_derivatives(t, u)
    return 0.5 * (u[1:] + u[:-1]) - h**2 / 16 * (M[1:] + M[:-1])


def spline_at(t: np.ndarray, u: np.ndarray, fractions: tuple[float, ...]) -> list[np.ndarray]:
    """u at t_j + s h inside every interval, for each fraction s: the spline of
    :func:`midpoints` (one solve for its second derivatives M serves them all),
    u_j (1 - s) + u_{j+1} s - h^2 s (1 - s) ((2 - s) M_j + (1 + s) M_{j+1}) / 6."""
    if len(t) < 4:
        spline = CubicSpline(t, u, axis=0)
        return [spline(t[:-1] + s * (t[1:] - t[:-1])) for s in fractions]
    h, M = _second_derivatives(t, u)
    return [(1 - s) * u[:-1] + s * u[1:]
            - h**2 * s * (1 - s) / 6 * ((2 - s) * M[:-1] + (1 + s) * M[1:])
            for s in fractions]


def _second_derivatives(t: np.ndarray, u: np.ndarray) -> tuple[float, np.ndarray]:
    """(h, M): the step of the uniform grid t and the not-a-knot spline's u'' at its nodes."""
    N = len(t)
    h = float(t[1] - t[0])
    rhs = np.zeros(u.shape)
    rhs[1:-1] = 6 * (u[2:] - 2 * u[1:-1] + u[:-2]) / h**2
    lu, piv = _not_a_knot(N)
    M, _ = lapack.dgbtrs(lu, 2, 2, rhs.reshape(N, -1), piv)
    return h, M.reshape(u.shape)


def rk4_steps(
    system: ControlSystem, h: float, x: np.ndarray, u0: np.ndarray, um: np.ndarray,
    u1: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of xdot = f(x, u) from every row of x, and its Jacobian.

    Parameters
    ----------
    x : ndarray, shape (J, n)
    u0, um, u1 : ndarray, shape (J, p)
        Controls at the start, the midpoint and the end of each step.

    Returns
    -------
    Phi : ndarray, shape (J, n)
    D : ndarray, shape (J, n, n + 3p)
        dPhi / d(x, u0, um, u1), by the chain rule through the four stages.
    """
    J, n = x.shape
    p = u0.shape[1]
    eye = np.zeros((n, n + 3 * p))
    eye[:, :n] = np.eye(n)
    if system.state_free:  # xdot = u: the stages' Jacobians in x vanish, B = I (the same sums)
        D = np.zeros((J, n, n + 3 * p))
        D[:] = eye
        for column, weight in ((n, 1.0), (n + p, 4.0), (n + 2 * p, 1.0)):
            D[:, range(n), range(column, column + n)] = h / 6 * weight
        return x + h / 6 * (u0 + 2 * um + 2 * um + u1), D
    k1, K1, B1 = system.linearised(x, u0)
    k2, K2, B2 = system.linearised(x + 0.5 * h * k1, um)
    k3, K3, B3 = system.linearised(x + 0.5 * h * k2, um)
    k4, K4, B4 = system.linearised(x + h * k3, u1)
    D1 = np.zeros((J, n, n + 3 * p))
    D1[..., :n], D1[..., n:n + p] = K1, B1
    D2 = K2 @ (eye + 0.5 * h * D1)
    D2[..., n + p:n + 2 * p] += B2
    D3 = K3 @ (eye + 0.5 * h * D2)
    D3[..., n + p:n + 2 * p] += B3
    D4 = K4 @ (eye + h * D3)
    D4[..., n + 2 * p:] += B4
    Phi = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return Phi, eye + h / 6 * (D1 + 2 * D2 + 2 * D3 + D4)


def _recursion_band(A: np.ndarray) -> np.ndarray:
    """The block-bidiagonal matrix L (I on the diagonal, -A_j below it) in LAPACK's lower
    band storage: L dx = g is the recursion dx_{j+1} = A_j dx_j + g_j with dx_0 = 0."""
    J, n, _ = A.shape
    ab = np.zeros((2 * n, J * n))
    ab[0] = 1.0
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    cols = np.arange(J - 1)[:, None, None] * n + b  # block (j+1, j) holds -A_{j+1}
    ab[n + a - b, cols] = -A[1:]
    return ab


def correct_controls(
    system: ControlSystem, t: np.ndarray, u: np.ndarray, *, start: np.ndarray,
    goal: np.ndarray, v: np.ndarray | None = None, max_steps: int = 8, tol: float = LANDING_TOL,
    objective: str = "change", rcond: float = GRAMIAN_RCOND, extrapolate: bool = False,
    limits: tuple[np.ndarray, np.ndarray] | None = None,
    state_limits: tuple[np.ndarray, np.ndarray] | None = None, shooting: bool = False,
) -> Correction:
    """Land the controls ``u`` (shape (N, p)) of ``system`` from ``start`` on ``goal``,
    starting from the path ``v`` (:func:`_correct`, whose docstring tells the steps); where
    a least-change landing from the plan does not land, by continuation in its defects
    (:func:`_by_continuation`).  ``limits`` (lower, upper), each (p,), and ``state_limits``,
    each (n,): the least-change steps keep the controls and the grid path's states within
    them (:func:`bounded.bounded_step`).

    Where the least change from the plan of a system with drift (``extrapolate``) stalls, or
    at once with ``shooting`` (a landing on a finer grid after one that needed it), it is
    tried again by multiple shooting
    (:mod:`controls.shooting`: the same steps without the Gramian, whose condition a chaotic
    system drives past float64's) before the continuation: PHLAME's three-link swing-up on its
    Hermite path stalls at 3e-5 on any grid, and lands to 7e-15 in 3 steps so.  Those steps
    keep no limits (their QP is the Gramian's): where the landed controls leave them, the
    result's check says so (``out_of_limits``)."""
    options = {"start": start, "goal": goal, "max_steps": max_steps, "tol": tol,
               "rcond": rcond, "extrapolate": extrapolate, "limits": limits,
               "state_limits": state_limits}
    shoot = shooting and extrapolate and v is not None and objective == "change"
    first = _correct(system, t, u, v=v, objective=objective, shooting=shoot, **options)
    if shoot:
        return replace(first, shooting=True, message=f"{first.message} (by multiple shooting)")
    if first.converged or v is None or objective != "change":
        return first
    if not extrapolate:  # driftless: a holonomic constraint's normals make the saddle singular
        return _by_continuation(system, t, u, v, first, options)
    shot = _correct(system, t, u, v=v, objective=objective, shooting=True, **options)
    if shot.converged:
        return replace(shot, wall_time_s=first.wall_time_s + shot.wall_time_s, shooting=True,
                       message=f"{shot.message} (by multiple shooting: the Gramian's steps "
                               f"stalled, {first.message})")
    return _by_continuation(system, t, u, v, first, options)


#: A landing by continuation in the defects (:func:`_by_continuation`) takes at most this many
#: stages, each at most this many Newton steps.
CONTINUATION_STAGES, STAGE_STEPS = 24, 6


def _by_continuation(system: ControlSystem, t: np.ndarray, u: np.ndarray, v: np.ndarray,
                     plain: Correction, options: dict) -> Correction:
    """The landing of :func:`_correct` by continuation in the defects: the plan meets the
    start and the goal and leaves defects c0 = x_(j+1) - Phi_j of its controls (an
    inadmissible residue, O(1/k)); stage lam keeps the defects (1 - lam) c0 and lands, from
    the stage before, lam growing to 1 (doubling its step after a stage that landed, a quarter
    of it after one that did not).  A full step of an unstable system's landing from the plan
    can leave the region where its linearisation holds (PHLAME's double pendulum over 2 s:
    2.4e-3 of defects -> 1.76 -> 4.4), a short stage does not.  Returns the last stage's
    landing where it landed, else ``plain`` (the landing from the plan)."""
    begin = time.perf_counter()
    h = float(t[1] - t[0])
    x = np.array(v, dtype=float)
    x[0] = options["start"]
    c0 = x[1:] - _flow_map(system, h, t, u, x, options["extrapolate"])
    if not np.isfinite(c0).all():
        return plain
    lam, step, stages, steps, landed = 0.0, 0.25, 0, 0, None
    while stages < CONTINUATION_STAGES:
        stages += 1
        trial = min(1.0, lam + step)
        stage = _correct(system, t, u, v=x, objective="change", target=(1.0 - trial) * c0,
                         **{**options, "max_steps": STAGE_STEPS})
        steps += stage.iterations
        if stage.converged:
            lam, u, x = trial, stage.u, stage.x
            if lam == 1.0:
                landed = stage
                break
            step *= 2.0
        else:
            step /= 4.0
            if step < 1e-3:
                break
    if landed is None:
        return replace(plain, wall_time_s=plain.wall_time_s + time.perf_counter() - begin)
    text = (f"{landed.message} (by continuation in the plan's defects: {stages} stages, "
            f"{steps} Newton steps; from the plan, {plain.message})")
    return replace(landed, iterations=steps, message=text,
                   wall_time_s=plain.wall_time_s + time.perf_counter() - begin)


def _flow_map(system: ControlSystem, h: float, t: np.ndarray, u: np.ndarray, x: np.ndarray,
              extrapolate: bool) -> np.ndarray:
    """Phi_j(x_j, u): the landing's step map from every point but the last (RK4, or with
    ``extrapolate`` its local extrapolation), as :func:`_correct` takes it."""
    um = midpoints(t, u)
    with np.errstate(all="ignore"):
        Phi = rk4_step(system, h, x[:-1], u[:-1], um, u[1:])
        return _extrapolated(system, h, t, u, x, um, Phi) if extrapolate else Phi


def _extrapolated(system: ControlSystem, h: float, t: np.ndarray, u: np.ndarray,
                  x: np.ndarray, um: np.ndarray, single: np.ndarray) -> np.ndarray:
    """The step map extrapolated from the ``single`` RK4 step and two of half its size,
    Phi_(1/2) + (Phi_(1/2) - Phi_1) / 15, the controls at the quarter points from the same
    spline (:func:`_correct`'s ``extrapolate``)."""
    quarter, three_quarters = spline_at(t, u, (0.25, 0.75))
    half = rk4_step(system, h / 2, x[:-1], u[:-1], quarter, um)
    half = rk4_step(system, h / 2, half, um, three_quarters, u[1:])
    return half + (half - single) / 15


def _correct(
    system: ControlSystem, t: np.ndarray, u: np.ndarray, *, start: np.ndarray,
    goal: np.ndarray, v: np.ndarray | None = None, max_steps: int = 8, tol: float = LANDING_TOL,
    objective: str = "change", rcond: float = GRAMIAN_RCOND, extrapolate: bool = False,
    target: np.ndarray | None = None, limits: tuple[np.ndarray, np.ndarray] | None = None,
    state_limits: tuple[np.ndarray, np.ndarray] | None = None, shooting: bool = False,
) -> Correction:
    """The landing's Newton steps: the controls ``u`` (shape (N, p)) of ``system`` from
    ``start`` onto ``goal``, starting from the path ``v``.

    ``v`` (shape (N, n)) is the plan the controls came from; without it the
    iteration starts from the constant curve at the start.  ``objective``: each step
    takes the least ``change`` of u (the module docstring), or the least ``energy`` of
    the new controls, u + du = Q^-1 J^T mu with (J Q^-1 J^T) mu = r + J u: its fixed
    point u = Q^-1 J^T mu is a stationary point of int |u|^2 among the controls that
    land (the first-order condition of the minimum-energy transfer), reached from the
    GHF's controls (:data:`LANDING_OBJECTIVES`).  ``rcond``: the Gramian's directions
    weaker than this (relative) are left alone (GRAMIAN_RCOND: the normals of holonomic
    constraints; FREE_RCOND without them).

    With ``extrapolate`` the defects are those of the step extrapolated from one RK4 step
    and two of half the size, Phi* = Phi_{1/2} + (Phi_{1/2} - Phi_1) / 15 (local
    extrapolation: order 5, controls at the quarter points from the same spline), while
    the Newton matrix keeps the single step's Jacobian: the iteration converges, linearly
    at a rate of order h^4, to controls whose exact end point is the goal up to O(h^5)
    instead of RK4's O(h^4) -- what an unstable system needs (the double pendulum's
    landed controls on 3200 points end 8.2e-6 from the goal with RK4's defects).

    ``target`` (N - 1, n): defects to keep instead of none (a stage of
    :func:`_by_continuation`).  ``limits``, ``state_limits``: the least-change steps'
    controls and states stay within them (:func:`bounded.bounded_step`; not the energy
    steps', nor with ``shooting``: each least-change step by :class:`shooting.Saddle`, the
    states kept as unknowns).

    With ``shooting`` the steps are a chord method's: the Jacobians and the saddle's factors
    are kept while each step divides the residual by 1 / :data:`CHORD` at least (a step then
    costs the step map's values alone: on PHLAME's five-link chain at 51200 points 3 of 7
    steps take Jacobians), taken afresh where one does not; and once landed the steps go on
    while they halve the residual, to rounding, because a chaotic system amplifies what the
    defects leave along its path (the three-link chain's landed miss is 1.1e-6 where they
    stop at the tolerance, 1.3e-7 at rounding).
    """
    begin = time.perf_counter()
    N, p = u.shape
    n = system.n
    h = float(t[1] - t[0])
    S, Q = _midpoint_operators(N)
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    u = np.array(u, dtype=float)
    x = np.array(v, dtype=float) if v is not None else np.tile(start, (N, 1))
    x[0] = start
    scale = 1 + float(np.abs(x).max())
    misses: list[float] = []
    message = ""
    best = None
    free = ENERGY_STEPS if objective == "energy" else 0
    max_steps += free
    D = saddle = None  # the steps' Jacobians and, by shooting, the saddle's factors
    for it in range(max_steps + 1):
        fresh = D is None or it <= free or not shooting  # the chord's: shooting's alone
        with np.errstate(all="ignore"):
            um = midpoints(t, u)
            if fresh:
                Phi, D = rk4_steps(system, h, x[:-1], u[:-1], um, u[1:])
                saddle = None
            else:  # the chord's step: the values alone
                Phi = rk4_step(system, h, x[:-1], u[:-1], um, u[1:])
            if extrapolate:
                Phi = _extrapolated(system, h, t, u, x, um, Phi)
        with np.errstate(all="ignore"):
            finite = bool(np.isfinite(Phi).all() and np.isfinite(D).all())
        if not finite:
            message = NON_FINITE
            break
        c = x[1:] - Phi  # defects of x_{j+1} = Phi_j
        if target is not None:
            c = c - target
        miss = x[-1] - goal
        best, stop = _progress(misses, best, it, c, miss, u, x, tol * scale, max_steps, free)
        if (not fresh and it < max_steps and misses[-1] > tol * scale
                and misses[-1] > CHORD * misses[-2]):
            # the kept Jacobians no longer contract: Newton's step from this iterate
            with np.errstate(all="ignore"):
                _, D = rk4_steps(system, h, x[:-1], u[:-1], um, u[1:])
            if not np.isfinite(D).all():
                message = NON_FINITE
                break
            saddle, stop = None, False
        elif (stop and shooting and free <= it < max_steps and misses[-1] <= tol * scale
              and (len(misses) < 2 or misses[-1] < 0.5 * misses[-2])):
            # landed: the chord's steps go on while they halve the defects (to rounding, as
            # Newton's last step overshoots to), which a chaotic system amplifies along
            # its path to its end point's real miss
            stop = False
        if stop:
            break
        A, B0, Bm, B1 = (D[..., :n], D[..., n:n + p], D[..., n + p:n + 2 * p],
                         D[..., n + 2 * p:])
        if shooting and it >= free:
            if saddle is None:
                saddle = Saddle(A, B0, Bm, B1, S, _gram(N))
            du, dx = saddle.step(c, miss)
            if not (np.isfinite(du).all() and np.isfinite(dx).all()):
                message = SINGULAR
                break
            u = u + du
            x = x.copy()
            x[1:] += dx
            continue
        ab = _recursion_band(A)  # (the Gramian's steps take their Jacobians afresh)
        # Psi^T for every node 1 .. N-1: L^T Z = e_end (n right-hand sides)
        end = np.zeros(((N - 1) * n, n))
        end[-n:] = np.eye(n)
        Z, info = lapack.dtbtrs(ab, end, uplo="L", trans="T")
        if info != 0:
            message = SINGULAR
            break
        Psi = np.swapaxes(Z.reshape(N - 1, n, n), -1, -2)  # Psi[j] = Psi_{j+1}
        # J du: contributions of u_j, u_{j+1/2} (through the spline) and u_{j+1} to x_{N-1}
        with np.errstate(all="ignore"):  # not finite: reported below
            Jn = _through_controls(Psi, B0, Bm, B1, S)
            drift = np.einsum("jab,jb->a", Psi, c)  # sum_j Psi_{j+1} c_j
        r = -miss + drift
        try:
            if not np.isfinite(Jn).all():
                raise np.linalg.LinAlgError
            with np.errstate(all="ignore"):
                QJ = linalg.cho_solve_banded((Q, False), Jn.reshape(N, n * p)).reshape(N, n, p)
                gramian = np.einsum("iap,ibp->ab", QJ, Jn)
            if not (np.isfinite(gramian).all() and np.isfinite(r).all()):
                raise np.linalg.LinAlgError
            mu = np.linalg.lstsq(gramian, r, rcond=rcond)[0]
        except np.linalg.LinAlgError:
            message = NO_GRAMIAN
            break
        du = np.einsum("iap,a->ip", QJ, mu)
        if it < free:
            du = du + np.einsum("iap,a->ip", QJ, _energy_shift(gramian, Jn, u)) - u
        elif limits is not None or state_limits is not None:
            path = None if state_limits is None else _state_path(
                x, c, ab, (B0, Bm, B1), S, state_limits)
            du = bounded_step(du, u, Jn, r, _gram(N), limits, rcond, path)
        g = (np.einsum("jap,jp->ja", B0, du[:-1]) + np.einsum("jap,jp->ja", Bm, midpoints(t, du))
             + np.einsum("jap,jp->ja", B1, du[1:]) - c)
        dx, info = lapack.dtbtrs(ab, g.reshape(-1, 1), uplo="L")
        if info != 0 or not np.isfinite(dx).all():
            message = SINGULAR
            break
        u = u + du
        x = x.copy()
        x[1:] += dx.reshape(N - 1, n)
    best_it, u_best, x_best = best if best is not None else (0, u, x)
    return _correction(u_best, x_best, best_it, misses, message, begin)


_MAXIMUM = np.maximum.reduce


def _progress(misses: list[float], best: tuple | None, it: int, c: np.ndarray,
              miss: np.ndarray, u: np.ndarray, x: np.ndarray, limit: float, max_steps: int,
              free: int = 0) -> tuple[tuple, bool]:
    """Record a landing iterate's residual (the largest defect or the end-point miss) and
    keep the best iterate; returns (best, whether to stop: landed, out of steps, or stalled
    at rounding level -- the residual no longer halves).  The first ``free`` steps (the
    energy steps) run regardless and their iterates are not kept as the best.  The best is
    kept by reference: the landing loops make new arrays of u and x at every step, never
    writing into an iterate's."""
    misses.append(max(float(_MAXIMUM(np.abs(c), axis=None)), math.sqrt(float(miss @ miss))))
    if best is None or (it >= free and misses[-1] < misses[best[0]]):
        best = (it, u, x)
    if it < free:
        return best, False
    stop = (misses[-1] <= limit or it == max_steps
            or (it > free + 1 and misses[-1] > 0.5 * misses[-2]))
    return best, stop


def _correction(u: np.ndarray, x: np.ndarray, iterations: int, misses: list[float],
                message: str, begin: float) -> Correction:
    """The Correction of a landing's best iterate, with its one-line message.

    The controls it was given count as landed only where it stopped on them at once (they
    met the tolerance): where it took steps and none did better (an energy landing that
    wandered off on an unstable system), their residual on the grid -- defects the system
    amplifies along the path, 8e-7 of them a 1e-4 miss for the double pendulum -- is no
    landing, whatever its size."""
    worst = misses[iterations] if misses else np.inf
    converged = worst <= LANDED and (iterations > 0 or len(misses) == 1)
    if converged:
        text = f"landed within {worst:.1e} of the goal in {iterations} Newton steps"
    elif not misses:
        text = f"the correction failed: {message}"
    else:
        text = (f"the correction stopped after {len(misses) - 1} steps without landing: its "
                f"residual on the grid (defects and end-point miss) is {worst:.2e}, from "
                f"{misses[0]:.2e}" + (f"; {message}" if message else ""))
    return Correction(u=u, x=x, iterations=iterations, misses=tuple(misses),
                      converged=converged, message=text, wall_time_s=time.perf_counter() - begin)


#: How a landing step changes the controls (:func:`correct_controls`).
LANDING_OBJECTIVES = ("change", "energy")
#: An ``energy`` landing takes this many minimum-energy steps (a fixed-point iteration,
#: linear), then least-change steps that land to LANDING_TOL (Newton-like).
ENERGY_STEPS = 8


def _energy_shift(gramian: np.ndarray, J: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The part of mu that moves the least change to the least energy: solves
    (J W^-1 J^T) mu' = J u, so that u + du = W^-1 J^T (mu + mu')."""
    return gramian_solve(gramian, np.einsum("iap,ip->a", J, u), FREE_RCOND)


