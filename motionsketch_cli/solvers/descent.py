"""Descent on the discrete action: the GHF's implicit steps in s, each kept where the action
falls.

The GHF (eq. 9) is the gradient flow of the action E[v] = int_0^1 v_t^T G(v) v_t dt (eq. 5):
along it E falls, and its limit s -> infinity is a geodesic.  On N evenly spaced points
t_i = i h the action is taken by the midpoint rule,

    E_h(v) = sum_i e_i,   e_i = Delta_i^T G(m_i) Delta_i / h,
    Delta_i = v_(i+1) - v_i,   m_i = (v_i + v_(i+1)) / 2,

a variational discretisation: its Euler-Lagrange equations grad E_h = 0 are central
differences of the geodesic equation (eq. 10), consistent to O(h^2) with the covariant
residual R = 0 of :mod:`discretise.differences`.  Its gradient and its block-tridiagonal
Hessian H are closed forms in the metric's jet (G, dG, ddG) at the midpoints,

    de/dm = Delta^T dG Delta / h,    de/dDelta = 2 G Delta / h,
    d2e/dm2 = Delta^T ddG Delta / h,  d2e/dm dDelta = 2 dG Delta / h,  d2e/dDelta2 = 2 G / h,

v_i entering m_i with the factor 1/2 and Delta_(i-1), Delta_i with +1, -1.

On these points the flow reads M v_s = -grad E_h / 2, the mass M_i = h (G(m_(i-1)) + G(m_i)) / 2
(eq. 9 with G applied: G v_s = G v_tt + b, and R = -grad E_h / (2 h) + O(h^2)).  A linearly
implicit Euler step of length ds (Rosenbrock-Euler) solves

    (H + 2 M / ds) delta = -grad E_h,

by banded Cholesky.  It is kept where E_h(v + delta) < E_h(v) -- the flow's own monotonicity,
which the barrier (the action is infinite at an obstacle, NaN inside) makes a guarantee that
no kept curve puts a midpoint into an obstacle (between them the dense checks of the result
look) -- and where it moves no point by more than :data:`TRUST` of the curve's size; ds then
grows 4x, else it shrinks 4x (16x where the refused step is nearly as long as the one refused
before it: :data:`UNDAMPED`) and the step is tried again.  As ds grows the step becomes
Newton's on grad E_h = 0: the flow's limit directly.  Where H + 2 M / ds is not positive
definite (far from a minimum) the step takes each segment's Hessian with its negative
eigenvalues set to 0 (:func:`convexified`), a descent direction at the same ds.

A system with drift descends the affine GHF's action, int (v_t - T f0)^T G (v_t - T f0) dt,
the same way: its Lagrangian is a sum of squares |r|^2, the segments' jets r's by a rule
(``rule``: the midpoint's, or on the curve's Hermite path: :mod:`solvers.residual_action`),
G = r_p^T r_p.

This is what a sketch drawn by a sampling planner needs: its polygon near the obstacles is
far from Newton's basin on R = 0 (``newton_failed`` on most MotionBenchMaker requests),
while a step that lowers the action can always be found, and every kept step is a step of the
flow.  The steady solve then polishes the curve by Newton on R = 0 (:func:`solvers.steady.
solve_steady`), a few iterations away.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli import interrupts
from motionsketch_cli.lazy import library
from motionsketch_cli.model.base import Model
from motionsketch_cli.solvers.residual_action import residual_action, residual_action_jet
from motionsketch_cli.solvers.segments import assembled
from motionsketch_cli.splines import CubicSpline

if TYPE_CHECKING:
    import scipy.linalg as linalg
else:  # imported at the first descent (not by a command that only reads a result)
    linalg = library("scipy.linalg")

#: A step may move a point by at most this fraction of the curve's size (the warm-up's rule,
#: :data:`solvers.steady.TRUST`).
TRUST = 0.25
#: ... and a system with drift's, by its residuals: its velocities move with its positions
#: (a swing-up's by several times the curve's size), and it has no obstacles to jump over;
#: at 0.25 the double pendulum's swing-up took 302 steps and did not settle in 600, at 1.0
#: it settles in 93.
DRIFT_TRUST = 1.0
#: First step in flow time, and the factor it grows by after a kept step (shrinks by after a
#: refused one).
DS0, GROWTH = 1e-2, 4.0
#: The longest step: beyond it the step is Newton's to rounding.
DS_MAX = 1e12
#: A refused trial at least this fraction of the size of the one refused just before it
#: (ds still too long for the damping 2 M / ds to shorten the step) shrinks ds by GROWTH^2:
#: on 21 MotionBenchMaker requests 7 % fewer trials, the same minima.
UNDAMPED = 0.8
#: The descent stops when its step is below this (relative to the curve's size): the polish
#: by Newton on R = 0 does the rest (the two discretisations' solutions differ by O(h^2)).
XTOL = 1e-7
#: Steps tried (kept and refused) before giving up.
MAX_STEPS = 600
#: Where the grid has at least twice as many points, the descent runs on this many first, then
#: Newton on R = 0 on the grid's from the first's minimum (its cubic spline), or where that is
#: not kept the descent on the grid's with steps of FINE_DS0 at once (Newton's, nearly: a
#: minimum prolonged is within its basin).  MotionBenchMaker requests on 250 points: the same
#: minima to 1e-9, in 0.4-0.6 s instead of 0.7-1.7 s; Newton straight from the spline, 21 of
#: them: the same zeros of R to 2e-12, the descent and polish 80-123 -> 74-103 ms a request.
COARSE_POINTS, FINE_DS0 = 100, 100.0
#: Newton's iterations on R = 0 from the descent's minimum, at most (a stage): it converges
#: in 3-5 where it does (MotionBenchMaker), and where it does not the plan is the minimum
#: itself (:func:`solvers.descended.solve_descended`): cage 10 spent the default 30, 1.2 s,
#: before it fell back.
POLISH_ITER = 10
#: The descent's interior points keep this far inside the bounds (radians, or metres): the
#: path between them, a spline, bulges past a point that sits on a limit (2.3e-5 rad on
#: MotionBenchMaker's table_under_pick request 1, on 250 points).
BOUND_MARGIN = 1e-3


@dataclass(frozen=True)
class DescentResult:
    """The descent's last curve and its history.

    Attributes
    ----------
    v : ndarray, shape (N, n)
        The last kept curve.
    converged : bool
        Whether the step fell below :data:`XTOL`.
    steps : int
        Steps tried (kept and refused).
    kept : int
        Steps kept: the curves of the history after the first.
    s : ndarray, shape (kept + 1,)
        Flow times of the kept curves, from 0.
    curves : ndarray, shape (kept + 1, N, n)
    energy : float
        E_h of the last curve.
    message : str
    wall_time_s : float
    interrupted : bool
    energies : ndarray, shape (kept + 1,)
        E_h of the kept curves.
    held : int
        Entries of the last curve on a bound (with ``bounds``).
    """

    v: np.ndarray
    converged: bool
    steps: int
    kept: int
    s: np.ndarray
    curves: np.ndarray
    energy: float
    message: str
    wall_time_s: float
    interrupted: bool = False
    energies: np.ndarray = field(default_factory=lambda: np.zeros(0))
    held: int = 0


def action(model: Model, v: np.ndarray, k: float, horizon: float = 1.0,
           rule: str = "midpoint") -> float:
    """E_h(v) of the curve v (N, n) on evenly spaced points (the module docstring; a system
    with drift's, over the ``horizon``, by its residuals: :mod:`solvers.residual_action`);
    +inf where it is not finite (a point inside an obstacle)."""
    if model.has_drift:
        return residual_action(model, v, k, horizon, rule)
    h = 1.0 / (len(v) - 1)
    d = np.diff(v, axis=0)
    mid = 0.5 * (v[1:] + v[:-1])
    if _conformal(model):
        b = (model.barrier_value(mid) if model.barrier_value is not None
             else _factor(model, mid)[0])
        value = float(b @ np.einsum("ja,ja->j", d, d)) / h
    else:
        G = model.full_metric(mid, k, order=0)[0]
        value = float(np.einsum("ja,jab,jb->", d, G, d)) / h
    return value if math.isfinite(value) else math.inf


def _conformal(model: Model) -> bool:
    """Whether G = beta I: the projector form without covectors (G = I + (k - 1) Q, Q = 0),
    times the barrier's factor where there is one (:func:`model.projector.covector_metric`)."""
    return model.form == "projector" and model.m == 0


def _factor(model: Model, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """beta's jet at the points x (M, n): the model's barrier, or 1 without one."""
    if model.has_barrier and model.barrier is not None:
        return model.barrier(x)
    M, n = x.shape
    return np.ones(M), np.zeros((M, n)), np.zeros((M, n, n))


def action_jet(model: Model, v: np.ndarray, k: float, horizon: float = 1.0,
               rule: str = "midpoint"
               ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(E_h, grad E_h (N, n), the segments' Hessians (N - 1, 2n, 2n) -- d2 e_i over
    (v_i, v_(i+1)) --, the mass M (N, n, n)) at the curve v (N, n): the closed forms of the
    module docstring, over all points at once (:func:`assemble` sums the segments into the
    Hessian's blocks); a system with drift's by its residuals
    (:func:`solvers.residual_action.residual_action_jet`)."""
    if model.has_drift:
        return residual_action_jet(model, v, k, horizon, rule)
    N, n = v.shape
    h = 1.0 / (N - 1)
    d = np.diff(v, axis=0)
    mid = 0.5 * (v[1:] + v[:-1])
    if _conformal(model):  # G = beta I: the factor's jet, no (n, n, n, n) arrays
        b, db, ddb = _factor(model, mid)
        dd = np.einsum("ja,ja->j", d, d)
        G = b[:, None, None] * np.eye(n)
        value = float(b @ dd) / h
        e_m = dd[:, None] * db / h
        e_d = 2.0 * b[:, None] * d / h
        e_mm = dd[:, None, None] * ddb / h
        e_md = 2.0 * db[:, :, None] * d[:, None, :] / h
    else:
        G, dG, ddG = model.full_metric(mid, k, order=2)
        dGd = np.einsum("jcab,jb->jca", dG, d)  # (dG Delta)[c, a] = sum_b d_c G_ab Delta_b
        value = float(np.einsum("ja,jab,jb->", d, G, d)) / h
        e_m = np.einsum("jca,ja->jc", dGd, d) / h
        e_d = 2.0 * np.einsum("jab,jb->ja", G, d) / h
        e_mm = np.einsum("jcdab,ja,jb->jcd", ddG, d, d) / h
        e_md = 2.0 * dGd / h  # d2e / dm_c dDelta_a
    return (value, *assembled(e_m, e_d, e_mm, e_md, 2.0 * G / h, G, h))


def assemble(segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Hessian's diagonal blocks (N, n, n) and the blocks coupling v_i to v_(i+1)
    (N - 1, n, n), summed from the segments' (N - 1, 2n, 2n)."""
    n = segments.shape[-1] // 2
    diagonal = np.zeros((len(segments) + 1, n, n))
    diagonal[:-1] += segments[:, :n, :n]
    diagonal[1:] += segments[:, n:, n:]
    return diagonal, segments[:, :n, n:]


def convexified(segments: np.ndarray) -> np.ndarray:
    """Each segment's Hessian with its negative eigenvalues set to 0: their sum is positive
    semi-definite, so that a step with it descends wherever the exact Hessian is indefinite
    (the barrier's curvature far from a minimum).

    In the orthonormal coordinates (m', Delta') = ((v_i + v_(i+1)), v_(i+1) - v_i) / sqrt(2)
    a segment's Hessian is K = [[K11, K12], [K12^T, K22]].  For a conformal metric G = beta I
    (a robot in joint space) K22 = 4 beta / h I and K12 = (2 |Delta| / h) dbeta c^T, c =
    Delta / |Delta|, is of rank one: K is 4 beta / h on the n - 1 directions (0, y), y
    orthogonal to c, and its other eigenpairs are those of the (n + 1) x (n + 1) matrix
    [[K11, K12 c], [c^T K12^T, 4 beta / h]] on (x, alpha c) -- the same projection from
    eigenproblems of n + 1 instead of 2n (7 joints: 0.6 ms for 99 segments instead of 2).
    Segments without that structure take the 2n x 2n eigenproblem."""
    reduced = _rank_one_parts(segments)
    if reduced is None:
        w, V = np.linalg.eigh(segments)
        return (V * np.maximum(w, 0.0)[:, None, :]) @ np.swapaxes(V, 1, 2)
    K, c = reduced
    w, W = np.linalg.eigh(K)
    negative = (W * np.minimum(w, 0.0)[:, None, :]) @ np.swapaxes(W, 1, 2)
    n = c.shape[1]  # F: (x, alpha) -> (v_i, v_(i+1)) = (x - alpha c, x + alpha c) / sqrt(2)
    F = np.empty((len(c), 2 * n, n + 1))
    F[:, :n, :n] = F[:, n:, :n] = np.eye(n) / math.sqrt(2.0)
    F[:, :n, n], F[:, n:, n] = -c / math.sqrt(2.0), c / math.sqrt(2.0)
    return segments - F @ negative @ np.swapaxes(F, 1, 2)


#: How near a segment's K22 must be to a multiple of I, and its K12 to rank one (relative to
#: their sizes), for :func:`convexified`'s eigenproblem of n + 1.
RANK_ONE = 1e-12


def _rank_one_parts(segments: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(the segments' reduced matrices (N - 1, n + 1, n + 1), their directions c (N - 1, n))
    of :func:`convexified`, where every segment has a conformal metric's structure (K22 a
    multiple of I, K12 of rank one); else None."""
    n = segments.shape[-1] // 2
    h11, h12 = segments[:, :n, :n], segments[:, :n, n:]
    h21, h22 = segments[:, n:, :n], segments[:, n:, n:]
    K11 = 0.5 * (h11 + h12 + h21 + h22)
    K12 = 0.5 * (h12 + h22 - h11 - h21)
    K22 = 0.5 * (h11 + h22 - h12 - h21)
    scale = np.abs(segments).max(axis=(1, 2))[:, None]
    d = np.einsum("jaa->j", K22) / n
    if (np.abs(K22 - d[:, None, None] * np.eye(n)).max(axis=(1, 2)) > RANK_ONE * scale[:, 0]
            ).any():
        return None
    row = np.argmax(np.einsum("jab,jab->ja", K12, K12), axis=1)
    c = K12[np.arange(len(K12)), row]
    size = np.linalg.norm(c, axis=1, keepdims=True)
    c = np.where(size > 0.0, c / np.where(size > 0.0, size, 1.0), np.eye(n)[0])
    u = np.einsum("jab,jb->ja", K12, c)
    if (np.abs(K12 - u[:, :, None] * c[:, None, :]).max(axis=(1, 2)) > RANK_ONE * scale[:, 0]
            ).any():
        return None
    K = np.empty((len(segments), n + 1, n + 1))
    K[:, :n, :n], K[:, :n, n], K[:, n, :n], K[:, n, n] = K11, u, u, d
    return K, c


@lru_cache(maxsize=16)
def _band_positions(M: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions in scipy's upper banded storage (u = 2n - 1 superdiagonals, entry (r, c),
    r <= c, at [u + r - c, c]) of the diagonal blocks' upper triangles and of the coupling
    blocks, for M block rows of n x n blocks: (rows, columns) of each, flat in the blocks'
    C order (the diagonal's upper triangle selected by :func:`_upper`)."""
    u = 2 * n - 1
    i, a, c = np.meshgrid(np.arange(M), np.arange(n), np.arange(n), indexing="ij")
    keep = c >= a
    r, col = i * n + a, i * n + c
    i2, a2, c2 = np.meshgrid(np.arange(M - 1), np.arange(n), np.arange(n), indexing="ij")
    r2, col2 = i2 * n + a2, (i2 + 1) * n + c2
    return (u + r - col)[keep], col[keep], (u + r2 - col2).ravel(), col2.ravel()


@lru_cache(maxsize=16)
def _upper(n: int) -> np.ndarray:
    """The mask of an n x n block's upper triangle, diagonal included."""
    a, c = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    return c >= a


def _step(diagonal: np.ndarray, coupling: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """-A^-1 grad for the symmetric block-tridiagonal A of the interior points (its diagonal
    blocks (M, n, n), couplings (M - 1, n, n)), by banded Cholesky; raises LinAlgError where A
    is not positive definite."""
    M, n = grad.shape
    rows, cols, crow, ccol = _band_positions(M, n)
    ab = np.zeros((2 * n, M * n))
    ab[rows, cols] = diagonal[:, _upper(n)].ravel()
    ab[crow, ccol] = coupling.ravel()
    return -linalg.solveh_banded(ab, grad.ravel(), check_finite=False).reshape(M, n)


def _damped_step(segments: np.ndarray, mass: np.ndarray, grad: np.ndarray, ds: float,
                 held: np.ndarray) -> np.ndarray:
    """The step (H + 2 M / ds) delta = -grad at the interior points, with the exact H, or
    where that is not positive definite with the :func:`convexified` one (a descent direction
    at the same ds, instead of a shorter step)."""
    def solve(diagonal: np.ndarray, coupling: np.ndarray) -> np.ndarray:
        return _step(*_hold(diagonal[1:-1] + (2.0 / ds) * mass[1:-1], coupling[1:-1],
                            grad[1:-1], held))

    try:
        return solve(*assemble(segments))
    except np.linalg.LinAlgError:
        return solve(*assemble(convexified(segments)))


def _hold(diagonal: np.ndarray, coupling: np.ndarray, grad: np.ndarray, held: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The step's system with the ``held`` entries (M, n) (on a bound, the gradient pushing
    out) fixed: their rows and columns those of the identity, their gradient 0 (projected
    Newton, Bertsekas 1982)."""
    if not held.any():
        return diagonal, coupling, grad
    free = (~held).astype(float)
    diagonal = diagonal * free[:, :, None] * free[:, None, :]
    rows, columns = np.nonzero(held)
    diagonal[rows, columns, columns] = 1.0
    coupling = coupling * free[:-1, :, None] * free[1:, None, :]
    return diagonal, coupling, grad * free


def descend(model: Model, v0: np.ndarray, k: float, *, ds0: float = DS0, xtol: float = XTOL,
            max_steps: int = MAX_STEPS, bounds: tuple[np.ndarray, np.ndarray] | None = None,
            horizon: float = 1.0, rule: str = "midpoint") -> DescentResult:
    """Descend the discrete action from the curve v0 (N, n), ends fixed, at penalty ``k`` by
    the flow's implicit steps (the module docstring), until the step is below ``xtol``
    (1 + |v|_inf) or ``max_steps`` steps were tried.  Ctrl-C or SIGTERM stops it with the
    last kept curve (``interrupted``).

    With ``bounds`` (lower, upper), shapes (n,) (a robot's joint limits), the points are kept
    within them: each trial is projected onto the box, and the entries on a bound whose
    gradient pushes out are held there for the step (projected Newton): the descent then
    ends on the action's least value within the bounds, a path that may run along a limit
    (``DescentResult.held``: how many entries end on one).  This is what an end on a limit
    needs, where the limits' barrier (:mod:`backends.pinocchio.joint_limits`) has no room on
    that side."""
    begin = time.perf_counter()
    v = np.array(v0, dtype=float)
    if bounds is not None:  # the sketch's interior points into the box first
        v[1:-1] = np.clip(v[1:-1], *bounds)
    scale = 1.0 + float(np.abs(v).max())
    trust = DRIFT_TRUST if model.has_drift else TRUST
    s, ds = 0.0, ds0
    times, curves = [0.0], [v.copy()]
    energies: list[float] = []
    converged = interrupted = False
    steps = 0
    message = ""
    refused = math.inf  # the last refused trial's size
    try:
        E, grad, segments, mass = action_jet(model, v, k, horizon, rule)
        energies.append(E)
        if not math.isfinite(E) or not np.isfinite(grad).all():
            message = "the sketch's action is not finite (a point inside an obstacle)"
            steps = max_steps
        while steps < max_steps:
            steps += 1
            held = _held(v[1:-1], grad[1:-1], bounds)
            try:
                delta = _damped_step(segments, mass, grad, ds, held)
                trial = v.copy()
                trial[1:-1] += delta
                if bounds is not None:
                    trial[1:-1] = np.clip(trial[1:-1], *bounds)
                size = float(np.abs(trial - v).max())
            except (np.linalg.LinAlgError, ValueError):
                size = math.inf
            if not size <= trust * scale:  # indefinite, not finite, or too long
                ds /= GROWTH**2 if size >= UNDAMPED * refused else GROWTH
                refused = size
                if ds < 1e-14:
                    message = "the descent's steps shrank to nothing"
                    break
                continue
            E_trial = action(model, trial, k, horizon, rule)
            if (size <= xtol * scale or _settled(rule, ds, grad, trial - v, E)) \
                    and E_trial <= E * (1 + 1e-12):
                v, converged = trial, True
                s += ds
                times.append(s)
                curves.append(v.copy())
                energies.append(E_trial)
                break
            if not E_trial < E:
                ds /= GROWTH**2 if size >= UNDAMPED * refused else GROWTH
                refused = size
                if ds < 1e-14:
                    message = "the descent's steps shrank to nothing"
                    break
                continue
            v, s = trial, s + ds
            E, grad, segments, mass = action_jet(model, v, k, horizon, rule)
            times.append(s)
            curves.append(v.copy())
            energies.append(E)
            ds = min(ds * GROWTH, DS_MAX)
            refused = math.inf
        else:
            message = message or f"the descent did not settle in {max_steps} steps"
    except KeyboardInterrupt as exc:
        interrupted = True
        message = f"interrupted ({interrupts.name(exc)}) during the descent"
    kept = len(times) - 1
    if converged:
        message = (f"descent: the action fell from {energies[0]:.6g} to {energies[-1]:.6g} "
                   f"in {kept} implicit steps of the flow ({steps} tried) to s = {s:.3g}")
    elif not interrupted:
        message = (f"{message} (the action fell from {energies[0]:.6g} to {energies[-1]:.6g} "
                   f"in {kept} steps)") if energies else message
    on_bound = 0 if bounds is None else int(((v[1:-1] <= bounds[0])
                                              | (v[1:-1] >= bounds[1])).sum())
    if on_bound and not interrupted:
        message += f"; {on_bound} of its values on a bound"
    return DescentResult(v=v, converged=converged, steps=steps, kept=kept, s=np.array(times),
                         curves=np.stack(curves), energy=energies[-1] if energies else math.nan,
                         message=message, wall_time_s=time.perf_counter() - begin,
                         interrupted=interrupted, energies=np.array(energies), held=on_bound)


#: The Hermite path's action (:mod:`solvers.hermite_action`) is stiff -- its Hessian's
#: condition grows as h^-4, 4e11 on PHLAME's three-link swing-up on 100 points -- and there a
#: Newton step stays above :data:`XTOL` from rounding alone: it settles where a step at
#: ds >= NEWTONIAN (Newton's, nearly) predicts the action to fall by less than DECREMENT of it.
NEWTONIAN, DECREMENT = 1e6, 1e-10


def _settled(rule: str, ds: float, grad: np.ndarray, delta: np.ndarray, E: float) -> bool:
    """Whether the step ``delta`` (N, n) at ``ds`` from a curve with action E and gradient
    ``grad`` (N, n) is Newton's, nearly, on the Hermite path's action and its predicted fall
    -grad . delta is below :data:`DECREMENT` of E."""
    return (rule == "hermite" and ds >= NEWTONIAN
            and -float(np.vdot(grad, delta)) <= DECREMENT * abs(E))


def _held(w: np.ndarray, grad: np.ndarray, bounds: tuple[np.ndarray, np.ndarray] | None
          ) -> np.ndarray:
    """The entries of the interior points w (M, n) on a bound whose gradient pushes out
    (descending would leave the box there)."""
    if bounds is None:
        return np.zeros(w.shape, dtype=bool)
    return ((w <= bounds[0]) & (grad > 0)) | ((w >= bounds[1]) & (grad < 0))


def descend_coarse(model: Model, v0: np.ndarray, k: float, *,
                   bounds: tuple[np.ndarray, np.ndarray] | None = None, horizon: float = 1.0,
                   rule: str = "midpoint"
                   ) -> DescentResult | None:
    """:func:`descend` on :data:`COARSE_POINTS` evenly spaced points (v0 (N, n) interpolated
    linearly), its curves prolonged to the N points by their cubic splines (the sketch itself
    first, the ends v0's, the interior points clipped to the ``bounds``; ``energies`` are E_h
    on the coarse points); None where the grid is smaller than twice COARSE_POINTS."""
    N, n = v0.shape
    if N < 2 * COARSE_POINTS:
        return None
    t, tc = np.linspace(0.0, 1.0, N), np.linspace(0.0, 1.0, COARSE_POINTS)
    coarse = descend(model, np.stack([np.interp(tc, t, v0[:, j]) for j in range(n)], axis=1),
                     k, bounds=bounds, horizon=horizon, rule=rule)
    curves = CubicSpline(tc, coarse.curves, axis=1)(t)
    curves[:, 0], curves[:, -1] = v0[0], v0[-1]
    curves[0] = v0  # the sketch itself, not its interpolant
    if bounds is not None:
        curves[1:, 1:-1] = np.clip(curves[1:, 1:-1], *bounds)
    message = (f"descent on {COARSE_POINTS} points: {coarse.message}" if not coarse.converged
               else f"descent on {COARSE_POINTS} points: the action fell from "
                    f"{coarse.energies[0]:.6g} to {coarse.energy:.6g} in {coarse.kept} "
                    f"implicit steps of the flow ({coarse.steps} tried) to s = "
                    f"{coarse.s[-1]:.3g}")
    return dataclasses.replace(coarse, v=curves[-1], curves=curves, message=message)


def descend_finer(model: Model, coarse: DescentResult | None, v0: np.ndarray, k: float, *,
                  bounds: tuple[np.ndarray, np.ndarray] | None = None, horizon: float = 1.0,
                  rule: str = "midpoint"
                  ) -> DescentResult:
    """:func:`descend` on the N points of v0 (N, n) from the ``coarse`` minimum prolonged
    (:func:`descend_coarse`), with steps of :data:`FINE_DS0` at once (Newton's, nearly: a
    minimum prolonged is within its basin); the history is both's.  Where there is no coarse
    minimum, or the fine descent does not settle from it (a spline between the coarse points
    can cut a corner into an obstacle), it is :func:`descend` on the N points from v0."""
    if coarse is None or not (coarse.converged or coarse.interrupted):
        return descend(model, v0, k, bounds=bounds, horizon=horizon, rule=rule)
    if coarse.interrupted:
        return coarse
    fine = descend(model, coarse.v, k, bounds=bounds, ds0=FINE_DS0, horizon=horizon, rule=rule)
    if not (fine.converged or fine.interrupted):
        return descend(model, v0, k, bounds=bounds, horizon=horizon, rule=rule)
    s = np.concatenate([coarse.s, coarse.s[-1] + fine.s[1:]])
    message = (f"descent on {COARSE_POINTS} points, then {len(v0)}: the action fell from "
               f"{coarse.energies[0]:.6g} to {fine.energy:.6g} in {len(s) - 1} implicit steps "
               f"of the flow ({coarse.steps + fine.steps} tried) to s = {s[-1]:.3g}")
    if fine.held:
        message += f"; {fine.held} of its values on a bound"
    return dataclasses.replace(
        fine, steps=coarse.steps + fine.steps, kept=len(s) - 1, s=s,
        curves=np.concatenate([coarse.curves, fine.curves[1:]]),
        energies=np.concatenate([coarse.energies, fine.energies[1:]]),
        message=fine.message if fine.interrupted else message,
        wall_time_s=coarse.wall_time_s + fine.wall_time_s)
