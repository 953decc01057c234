"""Exact landing on a Chebyshev plan's nodes: Picard-Newton on the collocated end-point map.

The plan of a Chebyshev steady solve is a polynomial; its controls are landed on its nodes,
the control system integrated by the nodes' integration matrix S (Lobatto IIIA collocation,
exact for polynomials of the nodes' degree, :func:`discretise.chebyshev.integration`), the
change of the controls weighted by a Sobolev norm (:func:`discretise.chebyshev.
sobolev_inverse`, power :data:`SOBOLEV_POWER`) so that it stays smooth; the chord steps keep
the Newton matrix while they contract by :data:`CHORD_GAIN`.  The shared pieces (the
Gramian's inverse, the result :class:`landing.Correction`) are :mod:`landing`'s.
"""

from __future__ import annotations

import time

import numpy as np

from motionsketch_cli.controls.landing import (
    ENERGY_STEPS,
    GRAMIAN_RCOND,
    LANDED,
    LANDING_TOL,
    NO_GRAMIAN,
    NON_FINITE,
    SINGULAR,
    Correction,
    GramianInverse,
    _correction,
    _energy_shift,
    _progress,
)
from motionsketch_cli.discretise import chebyshev
from motionsketch_cli.factors import DenseLU
from motionsketch_cli.systems import ControlSystem


def _unreachable(miss: float, end: np.ndarray, normals: np.ndarray) -> bool:
    """Whether a landing that is within LANDED has stalled before its next step: its
    residual ``miss`` is the end point's miss ``end`` (not a defect), and at least half of
    that lies along ``normals``, the directions the last step's Gramian dropped (the
    constraints' normals: the collocated flow drifts off them by its discretisation error,
    which no step corrects).  The next step could then not halve the miss, and the stall
    test of :func:`_progress` would stop after it: the arms' landings on nodes took a
    third linearisation for a miss of 1.30e-9 -> 1.30e-9."""
    if normals.shape[1] == 0 or miss > LANDED:
        return False
    size = float(np.linalg.norm(end))
    return size >= miss and float(np.linalg.norm(normals.T @ end)) >= 0.5 * size


#: Sobolev power of the least change of the controls on Chebyshev nodes: (1 + j^2)^2.
SOBOLEV_POWER = 2.0


#: A landing on nodes keeps its last step's factors (L's LU, J, the Gramian) for the next
#: steps while each of them divides the residual by at least CHORD_GAIN (chord steps).
CHORD_GAIN = 30.0


def land_on_nodes(
    system: ControlSystem, M: int, u: np.ndarray, *, start: np.ndarray, goal: np.ndarray,
    v: np.ndarray | None = None, max_steps: int = 8, tol: float = LANDING_TOL,
    objective: str = "change", rcond: float = GRAMIAN_RCOND, extrapolate: bool = False,
) -> Correction:
    """Land the controls ``u`` (shape (M, p), at M Chebyshev nodes) on ``goal``.

    Integral (Picard) collocation of xdot = f(x, u) on the nodes (:mod:`chebyshev`):

        x_j = x_0 + sum_k S_jk f(x_k, u_k),   j = 1 .. M-1,   x_{M-1} = goal,

    S the spectral integration matrix (the Lobatto IIIA method of order 2M - 2 at
    t = 1).  Each Gauss-Newton step eliminates the states, dx = L^-1 (B du - c) with
    L = I - S f_x, B = S f_u and c the defects, and takes the least change of u in the
    Sobolev norm sum_k (1 + k^2)^2 a_k^2 of its Chebyshev coefficients that moves the end
    point onto the goal: du = W^-1 J^T mu, (J W^-1 J^T) mu = r, J = E L^-1 B.  An L2
    change would be rough at the node scale and stall the landed error near 1e-9; this
    one converges spectrally (issue 10).  The Gramian J W^-1 J^T is inverted in the
    least-squares sense: holonomic constraints make it singular in their normals.

    ``objective="energy"`` takes the new controls of least energy instead, in the
    Clenshaw-Curtis quadrature of |u|^2 on the nodes (W = diag(w); exact for polynomials
    of degree M - 1, so an approximation of u's L2 norm, of degree 2M - 2), whose fixed
    point is the minimum-energy transfer's stationary point
    (:func:`controls.landing.correct_controls`); it is smooth there, u = W^-1 J^T mu, J's columns
    being the weights times smooth sensitivities.

    After a full step, the next ones reuse its factors -- L's LU, J and the Gramian, so
    that a step costs f at the nodes and two triangular solves instead of f's Jacobians,
    L, B and a dense LU -- while each divides the residual by CHORD_GAIN or more (a chord
    iteration: linear, at a rate of the first change's size, ~1e-3 of u; the unicycle's
    three full steps were 0.9 of its 1.2 ms landing).  Where one does not, the next step is
    a full one again.  An energy landing's free steps are all full, and so are the steps
    of a system whose Gramian drops directions (holonomic constraints: the stale normals of
    a chord step let its changes leak across the current ones, and two_link_vertical's
    landed energy moved by 1.8e-7, its final-state error from 5.5e-10 to 2.1e-9).
    """
    begin = time.perf_counter()
    u = np.array(u, dtype=float)
    p, n = u.shape[1], system.n
    S = chebyshev.integration(M)[1:]  # rows 1 .. M-1
    minus_S = -S
    Winv = (chebyshev.sobolev_inverse(M, SOBOLEV_POWER) if objective == "change"
            else np.diag(1.0 / chebyshev.integration(M)[-1]))
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    x = np.array(v, dtype=float) if v is not None else np.tile(start, (M, 1))
    x[0] = start
    scale = 1 + float(np.abs(x).max())
    misses: list[float] = []
    message, best = "", None
    free = ENERGY_STEPS if objective == "energy" else 0
    max_steps += free
    normals = np.zeros((n, 0))  # the directions the last step's Gramian dropped
    chord = None  # the last full step's (lu, end, B, WJ, its Gramian's inverse)
    with np.errstate(all="ignore"):  # not finite: reported
        for it in range(max_steps + 1):
            # after a step, f alone first: the last iterate needs no Jacobians (the Panda's
            # landing is one step, and its second linearisation was 0.2 of its 1.1 ms)
            f, f_x, f_u = (system.linearised(x, u) if it == 0 else
                           (system.velocity(x, u), None, None))
            if not np.isfinite(f).all():
                message = NON_FINITE
                break
            c = x[1:] - start - S @ f  # defects (M-1, n)
            best, stop = _progress(misses, best, it, c, x[-1] - goal, u, x, tol * scale,
                                   max_steps, free)
            if stop or (it > free and _unreachable(misses[-1], x[-1] - goal, normals)):
                break
            if chord is not None and misses[-1] * CHORD_GAIN > misses[-2]:
                chord = None  # the last step gained too little: a full one
            if chord is not None:
                lu, end, B, WJ, inverse = chord
                du = (inverse(goal - x[-1] + end.T @ c.ravel()) @ WJ).reshape(M, p)
                u, x = _stepped(u, x, du, lu, B, c)
                continue
            if f_x is None:
                f, f_x, f_u = system.linearised(x, u)
            if not (np.isfinite(f).all() and np.isfinite(f_x).all()):
                message = NON_FINITE
                break
            # L = I - S (blockdiag f_x over nodes 1..M-1), B = S blockdiag(f_u over all
            # nodes): outer products, one broadcast product each (exact: the same numbers as
            # einsum's, in a third of the time); I - S f_x without forming I.  L is formed
            # transposed in C order -- L^T[j, b, i, a] = L[i, a, j, b] -- so that L itself is
            # the Fortran-ordered view LAPACK factorises in place (no copy), and the flat
            # view's diagonal is L's
            LT = np.multiply(minus_S.T[1:, None, :, None],
                             f_x[1:, :, None, :].transpose(0, 3, 2, 1), order="C")
            LT.reshape(-1)[::(M - 1) * n + 1] += 1.0
            B = np.multiply(S[:, None, :, None], f_u.transpose(1, 0, 2)[None],
                            order="C").reshape((M - 1) * n, M * p)
            try:  # only the end point's row block of L^-1 is needed: E L^-1 = (L^-T E^T)^T
                lu = DenseLU(LT.reshape((M - 1) * n, (M - 1) * n).T)
                end = lu.solve(np.eye((M - 1) * n, n, -(M - 2) * n), transposed=True)
            except np.linalg.LinAlgError:
                message = SINGULAR
                break
            J = (end.T @ B).reshape(n, M, p)  # the end point's sensitivity E L^-1 B
            r = goal - x[-1] + end.T @ c.ravel()  # ... + E L^-1 c
            WJ = (Winv @ J).reshape(n, M * p)  # W^-1 J^T, per control component
            gramian = WJ @ J.reshape(n, M * p).T
            try:
                if not (np.isfinite(gramian).all() and np.isfinite(r).all()):
                    raise np.linalg.LinAlgError
                inverse = GramianInverse(gramian, rcond)
            except np.linalg.LinAlgError:
                message = NO_GRAMIAN
                break
            du, normals = (inverse(r) @ WJ).reshape(M, p), inverse.rest
            if it < free:
                du = (du + (_energy_shift(gramian, np.moveaxis(J, 1, 0), u) @ WJ).reshape(M, p)
                      - u)
            elif normals.shape[1] == 0:  # a Gramian of full rank (no holonomic normals)
                chord = (lu, end, B, WJ, inverse)
            u, x = _stepped(u, x, du, lu, B, c)
    best_it, u_best, x_best = best if best is not None else (0, u, x)
    return _correction(u_best, x_best, best_it, misses, message, begin)


def _stepped(u: np.ndarray, x: np.ndarray, du: np.ndarray, lu: DenseLU, B: np.ndarray,
             c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A landing step on nodes: u + du and the states moved by dx = L^-1 (B du - c), as new
    arrays (the best iterate is kept by reference: :func:`_progress`)."""
    x = x.copy()
    x[1:] += lu.solve(B @ du.ravel() - c.ravel()).reshape(x[1:].shape)
    return u + du, x
