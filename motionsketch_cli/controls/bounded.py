"""The landing's least-change step within the controls' limits (a robot's torque limits).

A step of :func:`controls.landing.correct_controls` takes the least change du of the
controls, in the norm du^T Q du of the interpolated control, that satisfies the linearised
end-point map J du = r.  Within limits lower <= u + du <= upper it is the quadratic program

    min du^T Q du   subject to   J du = r,   lower <= u + du <= upper,

solved here by fixing the entries that the unbounded step carries beyond a limit at that
limit and solving again, until none is left beyond (an active set that only grows, a few
rounds: the entries beyond are a plan's saturated arcs).  With the fixed entries a, the
step is du = Q^-1 (J^T mu + E_a^T nu), where E_a picks them, and (mu, nu) solves the
Gramian of all the constraints,

    [ J Q^-1 J^T     J Q^-1 E_a^T  ] [mu]   [ r ]
    [ E_a Q^-1 J^T   E_a Q^-1 E_a^T] [nu] = [ d ],   d = limit - u at the fixed entries,

whose blocks are the unbounded step's Q^-1 J^T at the fixed entries and the entries of
Q^-1 (Q acts on each control alike: entries of different controls do not couple).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.lazy import library

if TYPE_CHECKING:
    import scipy.linalg as linalg
else:  # imported at the first landing within limits
    linalg = library("scipy.linalg")

#: The most rounds of fixing entries at their limits a step takes.
ROUNDS = 8
#: The knots are held this share of each limit's half-width inside it: the cubic spline
#: between the knots overshoots the corner where a saturated arc ends (the single swing-up
#: limited to 2.3 N m: 3.8e-5 N m beyond, its knots on the limit).
INSET = 1e-3


def bounded_step(du: np.ndarray, u: np.ndarray, QJ: np.ndarray, gramian: np.ndarray,
                 r: np.ndarray, Q: np.ndarray, limits: tuple[np.ndarray, np.ndarray],
                 rcond: float) -> np.ndarray:
    """The least-change step within ``limits`` (lower, upper), each (p,) (see the module
    docstring), from the unbounded step ``du`` (N, p) of the controls ``u`` (N, p), with
    ``QJ`` = Q^-1 J^T (N, n, p), the end point's ``gramian`` J Q^-1 J^T and right-hand side
    ``r`` (n,), ``Q``'s banded Cholesky factor, and the Gramian's ``rcond``."""
    lower, upper = inset(limits)
    N, p = u.shape
    n = len(r)
    fixed = np.zeros((N, p), dtype=bool)
    limit = np.zeros((N, p))  # the limit each fixed entry is held at
    for _ in range(ROUNDS):
        beyond = ((u + du > upper) | (u + du < lower)) & ~fixed
        if not beyond.any():
            break
        fixed |= beyond
        limit[beyond] = np.clip(u + du, lower, upper)[beyond]
        nodes, controls = np.nonzero(fixed)
        columns = np.unique(nodes)
        # Q^-1 e_i for the nodes with a fixed entry (every control's alike)
        inverse = linalg.cho_solve_banded((Q, False), np.eye(N)[:, columns])
        at = np.searchsorted(columns, nodes)
        a = len(nodes)
        big = np.zeros((n + a, n + a))
        big[:n, :n] = gramian
        cross = QJ[nodes, :, controls]  # (a, n): e_a^T Q^-1 J^T
        big[n:, :n], big[:n, n:] = cross, cross.T
        same = controls[:, None] == controls[None, :]
        big[n:, n:] = np.where(same, inverse[nodes][:, at], 0.0)
        d = limit[nodes, controls] - u[nodes, controls]
        rhs = np.concatenate([r, d])
        solution = np.linalg.lstsq(big, rhs, rcond=rcond)[0]
        mu, nu = solution[:n], solution[n:]
        du = np.einsum("iap,a->ip", QJ, mu)
        for c in range(p):
            mine = controls == c
            du[:, c] += inverse[:, at[mine]] @ nu[mine]
        du[fixed] = d  # exactly on the limit (rounding)
    return du


def inset(limits: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """``limits`` (lower, upper) drawn :data:`INSET` of their half-width inside (an
    unbounded side stays so)."""
    lower, upper = (np.asarray(b, dtype=float) for b in limits)
    with np.errstate(invalid="ignore"):  # inf - inf
        half = np.where(np.isfinite(upper - lower), (upper - lower) / 2, 0.0)
    return lower + INSET * half, upper - INSET * half
