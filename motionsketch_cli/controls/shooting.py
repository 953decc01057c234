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
square (the argument for multiple over single shooting).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.lazy import library

if TYPE_CHECKING:
    import scipy.sparse as sps
    import scipy.sparse.linalg as spla
else:
    sps = library("scipy.sparse")
    spla = library("scipy.sparse.linalg")


def _blocks(rows: np.ndarray, cols: np.ndarray, values: np.ndarray, shape: tuple[int, int]
            ) -> sps.coo_matrix:
    """The sparse matrix with the blocks ``values`` (K, a, b) at block rows ``rows`` and
    block columns ``cols`` (K,) of sizes a x b."""
    K, a, b = values.shape
    r = (rows[:, None, None] * a + np.arange(a)[None, :, None]).repeat(b, axis=2)
    c = (cols[:, None, None] * b + np.arange(b)[None, None, :]).repeat(a, axis=1)
    return sps.coo_matrix((values.ravel(), (r.ravel(), c.ravel())), shape=shape)


def least_change_step(A: np.ndarray, B0: np.ndarray, Bm: np.ndarray, B1: np.ndarray,
                      S: sps.csr_matrix, Q: sps.csr_matrix, c: np.ndarray, miss: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(du (N, p), dx (N - 1, n)): the least change of the controls under the gram ``Q``
    (N, N, one control's) whose linearised grid path ends on the goal, from the steps'
    Jacobians A (N - 1, n, n) and B0, Bm, B1 (N - 1, n, p), the local cubic ``S`` (N - 1, N)
    of the midpoints, the defects c (N - 1, n) and the end's miss (n,) (the module
    docstring)."""
    J, n, p = B0.shape
    N = J + 1
    steps = np.arange(J)
    # G du = B0_j du_j + B1_j du_(j+1) + Bm_j sum_k S_jk du_k
    S = S.tocoo()
    G = (_blocks(steps, steps, B0, (J * n, N * p)) + _blocks(steps, steps + 1, B1, (J * n, N * p))
         + _blocks(S.row, S.col, S.data[:, None, None] * Bm[S.row], (J * n, N * p)))
    below = _blocks(steps[1:], steps[:-1], -A[1:], (J * n, J * n))
    L = sps.identity(J * n, format="coo") + below
    E = sps.coo_matrix((np.ones(n), (np.arange(n), (J - 1) * n + np.arange(n))),
                       shape=(n, J * n))
    H = sps.kron(Q, sps.identity(p))
    K = sps.bmat([[H, None, -G.T, None],
                  [None, sps.coo_matrix((J * n, J * n)), L.T, E.T],
                  [-G, L, None, None],
                  [None, E, None, None]], format="csc")
    rhs = np.concatenate([np.zeros(N * p + J * n), -np.ravel(c), -np.ravel(miss)])
    with warnings.catch_warnings():  # a singular saddle: NaN, which the landing reports
        warnings.simplefilter("ignore", sps.linalg.MatrixRankWarning)
        z = spla.spsolve(K, rhs)
    return z[:N * p].reshape(N, p), z[N * p:N * p + J * n].reshape(J, n)
