"""The landing's least-change step without condensing: the states of the grid path kept as
unknowns beside the controls (multiple shooting), one sparse saddle-point solve.

The landing (:mod:`controls.landing`) linearises its grid path's recursion,

    dx_(j+1) = A_j dx_j + B0_j du_j + Bm_j (S du)_j + B1_j du_(j+1) - c_j,   dx_0 = 0,

and takes the least change of the controls, min du^T Q du, whose path ends on the goal,
dx_(N-1) = -miss.  It condenses the recursion into the transitions Psi_j = A_(N-2) ... A_j and
inverts the Gramian J Q^-1 J^T, J = sum_j Psi_(j+1) B_j: on a chaotic system (a chain of three
links swung up in 2 s) Psi grows so large that the Gramian's condition, its square, passes
float64's, and the landing stalls at a residual of 3e-5 whatever the grid.  Here the same
step is the saddle point

    [ Q   0   -G^T  0  ] [du]   [  0   ]
    [ 0   0    L^T  E^T] [dx] = [  0   ]
    [-G   L    0    0  ] [lam]  [ -c   ]
    [ 0   E    0    0  ] [mu]   [-miss ]

(L the recursion's block-bidiagonal matrix, G du its controls' term, E the last state), solved
by sparse LU: the transitions are never formed, and the system's condition is Psi's, not its
square (the argument for multiple over single shooting).  Its unknowns are ordered by time
(u_j, the step j's multipliers, x_(j+1)), where the matrix is banded and its LU in that
order fills only the band, and its pattern is built once for a landing's grid, each step
filling in its values: a step on PHLAME's five-link chain at 51200 points (n = 10, p = 5)
3.2 s, against 10.3 s assembled in the block order and reordered by COLAMD (most of it the
LU's fill, the rest the assembly).  :class:`Saddle` keeps the factors: a landing that keeps
its Jacobians for several steps (a chord method's) solves again in 0.085 s there.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.lazy import library

if TYPE_CHECKING:
    import scipy.sparse as sps
    import scipy.sparse.linalg as spla
else:
    sps = library("scipy.sparse")
    spla = library("scipy.sparse.linalg")


def _blocks(rows: np.ndarray, cols: np.ndarray, a: int, b: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of the entries of a x b blocks at block rows ``rows`` and block
    columns ``cols`` (K,), each block's in C order."""
    r = (rows[:, None, None] * a + np.arange(a)[None, :, None]).repeat(b, axis=2)
    c = (cols[:, None, None] * b + np.arange(b)[None, None, :]).repeat(a, axis=1)
    return r.ravel(), c.ravel()


@lru_cache(maxsize=8)
def _interleaved(N: int, n: int, p: int) -> np.ndarray:
    """The position of each unknown (du, dx, lam, mu in the module docstring's order) in the
    order of time -- u_j, the step j's multipliers, x_(j+1), then mu --: the saddle's matrix
    in that order is banded (its bandwidth a few (2 n + p)), and its LU in that order (no
    column reordering) fills only the band: on PHLAME's three-link chain at 3200 points 0.08 s
    against 0.15 s in the block order reordered by COLAMD, whose fill grows faster than the
    points (7.7 s a solve on its five-link one at 51200)."""
    J = N - 1
    time = np.concatenate([np.repeat(np.arange(N), p) * 3,
                           np.repeat(np.arange(J), n) * 3 + 1,
                           np.repeat(np.arange(J), n) * 3 + 2,
                           np.full(n, 3 * N)])
    order = np.argsort(time, kind="stable")
    where = np.empty_like(order)
    where[order] = np.arange(len(order))
    return where


def least_change_step(A: np.ndarray, B0: np.ndarray, Bm: np.ndarray, B1: np.ndarray,
                      S: sps.csr_matrix, Q: sps.csr_matrix, c: np.ndarray, miss: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(du (N, p), dx (N - 1, n)): the least change of the controls under the gram ``Q``
    (N, N, one control's) whose linearised grid path ends on the goal, from the steps'
    Jacobians A (N - 1, n, n) and B0, Bm, B1 (N - 1, n, p), the local cubic ``S`` (N - 1, N,
    four nodes a row) of the midpoints, the defects c (N - 1, n) and the end's miss (n,)
    (the module docstring): :class:`Saddle`'s one step."""
    return Saddle(A, B0, Bm, B1, S, Q).step(c, miss)


class Saddle:
    """The saddle point of the module docstring for the steps' Jacobians A (N - 1, n, n)
    and B0, Bm, B1 (N - 1, n, p), assembled and factorised once in the order of time
    (:func:`_interleaved`), on the pattern of :func:`_pattern` (the same for every step of
    a landing: its values alone are new); :meth:`step` solves it for any defects and miss
    (a landing that keeps its Jacobians for several steps factorises once)."""

    def __init__(self, A: np.ndarray, B0: np.ndarray, Bm: np.ndarray, B1: np.ndarray,
                 S: sps.csr_matrix, Q: sps.csr_matrix) -> None:
        J, n, p = B0.shape
        N = J + 1
        self.shape = (N, n, p)
        pattern = self.pattern = _pattern(N, n, p, S, Q)
        # G's blocks of step j on the controls of its four nodes k: S_jk Bm_j, and B0_j on
        # u_j, B1_j on u_(j+1) (both among them)
        G = pattern.weights[:, :, None, None] * Bm[:, None]
        G[steps := np.arange(J), pattern.at] += B0
        G[steps, pattern.at + 1] += B1
        L = np.concatenate([np.ones(J * n), -A[1:].ravel()])
        H = np.repeat(pattern.gram, p)  # Q kron I_p: Q_jk on the p diagonal entries
        # the entries in the order of the pattern's: H, -G, L, E, each then its transpose
        values = np.concatenate([H, -G.ravel(), -G.ravel(), L, L, np.ones(2 * n)])
        K = sps.csc_matrix((values[pattern.order], pattern.indices, pattern.indptr),
                           shape=(pattern.size,) * 2)
        try:
            self._lu = spla.splu(K, permc_spec="NATURAL")
        except RuntimeError:  # exactly singular: every step is NaN, which the landing reports
            self._lu = None

    def step(self, c: np.ndarray, miss: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(du (N, p), dx (N - 1, n)) for the defects c (N - 1, n) and the miss (n,)."""
        N, n, p = self.shape
        J, where = N - 1, self.pattern.where
        if self._lu is None:
            return np.full((N, p), np.nan), np.full((J, n), np.nan)
        rhs = np.zeros(self.pattern.size)
        rhs[where[N * p + J * n:]] = np.concatenate([-np.ravel(c), -np.ravel(miss)])
        z = self._lu.solve(rhs)[where]
        return z[:N * p].reshape(N, p), z[N * p:N * p + J * n].reshape(J, n)


@dataclass(frozen=True)
class Pattern:
    """The saddle's sparsity in the order of time, for the local cubic ``S`` and the gram
    ``Q`` it was built for (held: their identities key the cache): the CSC ``indices`` and
    ``indptr`` and the ``order`` that takes the entries there, the unknowns' positions
    ``where`` (:func:`_interleaved`) and the ``size``; S's four ``weights`` a row (J, 4),
    the position of u_j among a row's four nodes (``at``, (J,)), and Q's entries ``gram``;
    the (N, n, p) it is for (``shape``)."""

    shape: tuple[int, int, int]
    order: np.ndarray
    indices: np.ndarray
    indptr: np.ndarray
    where: np.ndarray
    size: int
    weights: np.ndarray
    at: np.ndarray
    gram: np.ndarray
    S: object
    Q: object


#: The last landing grid's :class:`Pattern` (a landing's steps all take one).
_LAST: list[Pattern] = []


def _pattern(N: int, n: int, p: int, S: sps.csr_matrix, Q: sps.csr_matrix) -> Pattern:
    """The :class:`Pattern` of the saddle on N points (n states, p controls) with the local
    cubic ``S`` and the gram ``Q`` (the landing's, cached by N: the same objects every
    step), built once: the entries of H = Q kron I_p (du, du), -G (lam, du), L (lam, dx) and
    E (mu, dx), each followed by its transpose, none twice."""
    if _LAST and _LAST[0].S is S and _LAST[0].Q is Q and _LAST[0].shape == (N, n, p):
        return _LAST[0]
    J = N - 1
    given = S, Q
    S = sps.csr_matrix(S, copy=True)
    S.sort_indices()
    if not (np.diff(S.indptr) == 4).all():
        raise ValueError("the local cubic takes four nodes a row")
    nodes = S.indices.reshape(J, 4)
    at = np.arange(J) - nodes[:, 0]
    if not ((nodes[:, 1:] - nodes[:, :-1] == 1).all() and (at >= 0).all() and (at <= 2).all()):
        raise ValueError("the local cubic's four nodes are consecutive, u_j and u_(j+1) among "
                         "them")
    Qc = sps.coo_matrix(Q)
    u0, x0, l0, m0 = 0, N * p, N * p + J * n, N * p + 2 * J * n  # the unknowns' offsets
    steps = np.arange(J)
    Gr, Gc = _blocks(steps.repeat(4), nodes.ravel(), n, p)
    diagonal = np.arange(p)
    Hr, Hc = (Qc.row[:, None] * p + diagonal).ravel(), (Qc.col[:, None] * p + diagonal).ravel()
    Lr, Lc = _blocks(steps[1:], steps[:-1], n, n)
    Lr, Lc = np.concatenate([np.arange(J * n), Lr]), np.concatenate([np.arange(J * n), Lc])
    Er, Ec = np.arange(n), (J - 1) * n + np.arange(n)
    where = _interleaved(N, n, p)
    rows = where[np.concatenate([Hr + u0, Gr + l0, Gc + u0, Lr + l0, Lc + x0, Er + m0,
                                 Ec + x0])]
    cols = where[np.concatenate([Hc + u0, Gc + u0, Gr + l0, Lc + x0, Lr + l0, Ec + x0,
                                 Er + m0])]
    size = m0 + n
    order = np.lexsort((rows, cols))
    indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=size))])
    pattern = Pattern(shape=(N, n, p), order=order, indices=rows[order].astype(np.int32),
                      indptr=indptr.astype(np.int32), where=where, size=size,
                      weights=S.data.reshape(J, 4), at=at, gram=Qc.data, S=given[0],
                      Q=given[1])
    _LAST[:] = [pattern]
    return pattern
