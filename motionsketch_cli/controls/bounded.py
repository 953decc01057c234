"""The landing's least-change step within limits: the controls' (a robot's torque limits) and
the states' (its joint positions and velocities).

A step of :func:`controls.landing.correct_controls` takes the least change du of the
controls, in the norm du^T Q du of the interpolated control (Q acts on each control alike),
that satisfies the linearised end-point map J du = r; the states after it are, to first
order, x(du) = b + X du (the grid path's recursion, :class:`StatePath`).  Within limits it is
the quadratic program

    min du^T Q du   subject to   J du = r,   lower <= u + du <= upper,   x_lo <= x(du) <= x_hi,

solved here by fixing what the step carries beyond a limit at that limit and solving again,
until nothing is left beyond (an active set that only grows, a few rounds: what is beyond are
a plan's saturated arcs).  With the fixed controls' entries A (the others F) held at d_A,
and the fixed states' rows X_s appended to J as K = [J; X_s], R = [r; x_s - b_s]:

    du_F = Q_FF^-1 (K_F^T mu - Q_FA d_A),
    (K_F Q_FF^-1 K_F^T) mu = R - K_A d_A + K_F Q_FF^-1 Q_FA d_A,

each control's Q_FF banded like Q (rows and columns left out of a band matrix leave a band
matrix), so that a step costs O(N) banded solves whatever the number of fixed entries.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.lazy import library
from motionsketch_cli.model.limits import drawn_inside

if TYPE_CHECKING:
    import scipy.linalg as linalg
    import scipy.sparse as sps
else:  # imported at the first landing within limits
    linalg = library("scipy.linalg")
    sps = library("scipy.sparse")

#: The most rounds of fixing entries at their limits a step takes.
ROUNDS = 8
#: The knots are held this share of each limit's half-width inside it: the cubic spline
#: between the knots overshoots the corner where a saturated arc ends (the single swing-up
#: limited to 2.3 N m: 3.8e-5 N m beyond, its knots on the limit).
INSET = 1e-3
#: A step holds at most this many states, whose rows take at most STATE_NUMBERS numbers
#: (their adjoints, (N - 1) n each): beyond them the worst entries are held and the rest left
#: to the check.  A 7-joint arm whose velocities are saturated for most of the horizon asks
#: for thousands (PHLAME's third Kinova scenario: a dense Gramian of 7000 rows, solved by
#: least squares, held the landing for minutes; on 12800 landing points, gigabytes of rows).
STATE_ROWS, STATE_NUMBERS = 400, 20_000_000


@dataclass(frozen=True)
class StatePath:
    """The grid path's states after a step du, to first order, x(du) = b + X du, and its
    limits (the nodes after the first: the start is fixed).

    ``base`` (N, n) is b; ``apply(du)`` gives X du (N, n); ``rows(nodes, coords)`` gives the
    rows of X for those entries, (k, N, p)."""

    base: np.ndarray
    apply: Callable[[np.ndarray], np.ndarray]
    rows: Callable[[np.ndarray, np.ndarray], np.ndarray]
    limits: tuple[np.ndarray, np.ndarray]


def bounded_step(du: np.ndarray, u: np.ndarray, J: np.ndarray, r: np.ndarray,
                 gram: sps.spmatrix, limits: tuple[np.ndarray, np.ndarray] | None,
                 rcond: float, states: StatePath | None = None) -> np.ndarray:
    """The least-change step within ``limits`` (lower, upper) of the controls, each (p,), and
    the ``states``' (see the module docstring), from the unbounded step ``du`` (N, p) of the
    controls ``u`` (N, p), with J (N, n, p) and ``r`` (n,) of the end-point map, ``gram`` the
    sparse Q, and the Gramian's ``rcond``."""
    N, p = u.shape
    lower, upper = drawn_inside(limits, INSET) if limits is not None else (np.full(p, -np.inf),
                                                             np.full(p, np.inf))
    fixed = np.zeros((N, p), dtype=bool)
    held = np.zeros((N, p))  # the limit each fixed control is held at
    nodes_s, coords_s = np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    targets_s = np.zeros(0)
    rows = np.zeros((0, N, p))
    if states is not None:  # held on them (the followed states are checked on the grid)
        x_lo, x_hi = states.limits
        room = min(STATE_ROWS, STATE_NUMBERS // max(1, (N - 1) * len(x_lo)))
    for _ in range(ROUNDS):
        beyond = ((u + du > upper) | (u + du < lower)) & ~fixed
        new = np.zeros((0, 2), dtype=int)
        if states is not None:
            x = states.base + states.apply(du)
            excess = np.maximum(x - x_hi, x_lo - x)
            excess[0] = 0.0
            excess[nodes_s, coords_s] = 0.0
            new = np.argwhere(excess > 0.0)
            if len(new) > room - len(nodes_s):  # the worst that fit
                worst = np.argsort(-excess[new[:, 0], new[:, 1]])[:max(0, room - len(nodes_s))]
                new = new[np.sort(worst)]
        if not beyond.any() and not len(new):
            break
        fixed |= beyond
        held[beyond] = np.clip(u + du, lower, upper)[beyond]
        if len(new):
            nodes_s = np.concatenate([nodes_s, new[:, 0]])
            coords_s = np.concatenate([coords_s, new[:, 1]])
            targets_s = np.concatenate([targets_s, np.clip(x[new[:, 0], new[:, 1]],
                                                           x_lo[new[:, 1]], x_hi[new[:, 1]])])
            rows = np.concatenate([rows, states.rows(new[:, 0], new[:, 1])])  # (k, N, p)
        K, R = J, r
        if len(nodes_s):
            K = np.concatenate([J, np.moveaxis(rows, 0, 1)], axis=1)
            R = np.concatenate([r, targets_s - states.base[nodes_s, coords_s]])
        du = _solve(K, R, gram, fixed, held - u, rcond)
    return du


def _solve(K: np.ndarray, R: np.ndarray, gram: sps.spmatrix, fixed: np.ndarray,
           d: np.ndarray, rcond: float) -> np.ndarray:
    """min du^T Q du subject to K du = R (K (N, k, p)) with the ``fixed`` entries of du held
    at ``d`` (the module docstring's reduced system, control by control)."""
    N, k, p = K.shape
    du = np.where(fixed, d, 0.0)
    gramian = np.zeros((k, k))
    rhs = np.array(R, dtype=float)
    solved = []
    for c in range(p):
        free, held = ~fixed[:, c], fixed[:, c]
        if not free.any():
            solved.append(None)
            rhs -= K[held, :, c].T @ d[held, c]
            continue
        factor = _band_factor(gram[free][:, free])
        W = linalg.cho_solve_banded((factor, False), K[free, :, c])  # Q_FF^-1 K_F^T
        s = linalg.cho_solve_banded((factor, False), gram[free][:, held] @ d[held, c])
        gramian += K[free, :, c].T @ W
        rhs += K[free, :, c].T @ s - K[held, :, c].T @ d[held, c]
        solved.append((free, W, s))
    mu = np.linalg.lstsq(gramian, rhs, rcond=rcond)[0]
    for c, part in enumerate(solved):
        if part is not None:
            free, W, s = part
            du[free, c] = W @ mu - s
    return du


def _band_factor(matrix: sps.spmatrix) -> np.ndarray:
    """The banded upper Cholesky factor of a symmetric positive definite band matrix."""
    dia = sps.dia_matrix(matrix)
    width = int(max(0, dia.offsets.max())) if dia.offsets.size else 0
    n = matrix.shape[0]
    band = np.zeros((width + 1, n))  # upper band storage: band[width - d, j] = M[j - d, j]
    for d in range(width + 1):
        band[width - d, d:] = dia.diagonal(d)
    return linalg.cholesky_banded(band)
