"""Second-order central differences on N evenly spaced points: the flow's method of lines and
a steady solve's default discretisation of a system with drift.

On a :class:`Grid` (a = v_tt, p = v_t) the Jacobian of the covariant residual is
block-tridiagonal,

    dR_i/dv_i     = -2/h^2 M + R_x,
    dR_i/dv_i+-1  =  1/h^2 M +- R_p / (2h),

from the Lagrangian's blocks R_x, R_p, R_a = M, and is assembled straight into LAPACK's
banded storage.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from motionsketch_cli.discretise.base import Discretisation
from motionsketch_cli.factors import BandedLU


@lru_cache(maxsize=16)
def band_positions(M: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat positions of the lower, diagonal and upper blocks of a block-tridiagonal matrix
    (M block rows of n x n blocks) in LAPACK's banded LU storage: bandwidth bw = 2n - 1 on
    each side, entry (r, c) in row 2 bw + r - c, the top bw rows left for the fill-in."""
    bw = 2 * n - 1
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")

    def where(rows: np.ndarray, offset: int) -> np.ndarray:
        r = rows[:, None, None] * n + a
        c = (rows + offset)[:, None, None] * n + b
        return ((2 * bw + r - c) * (M * n) + c).ravel()

    return where(np.arange(1, M), -1), where(np.arange(M), 0), where(np.arange(M - 1), 1)


class Grid(Discretisation):
    """N points t_i = i h on [0, 1] with the start and the goal at the ends, and
    second-order central differences; the unknowns ``y`` are the N - 2 interior points,
    flattened point by point.

    The discretisation seam: a :class:`discretise.residual.CovariantSystem` asks a grid for the
    points, velocities and accelerations of a curve and for the banded assembly of the Jacobian
    blocks; another family of discretisations is another grid.
    """

    #: Whether Newton should keep its factors for chord steps (banded LU is cheap: no).
    reuse_factors = False

    def __init__(self, N: int, start: np.ndarray, goal: np.ndarray) -> None:
        self.start = np.asarray(start, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        self.N, self.n, self.M = N, len(self.start), N - 2
        self.h = 1.0 / (N - 1)
        self.t = np.linspace(0.0, 1.0, N)

    def points(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interior points, v_t and v_tt there (second-order central differences)."""
        v = self.curve(y)
        h = self.h
        return v[1:-1], (v[2:] - v[:-2]) / (2 * h), (v[2:] - 2 * v[1:-1] + v[:-2]) / h**2

    def factorise(self, Rx: np.ndarray, Rp: np.ndarray, G: np.ndarray, shift: float
                  ) -> BandedLU:
        """The Jacobian dR/dy - shift diag(M) from the Lagrangian's blocks at the interior
        points, block-tridiagonal, assembled into LAPACK's banded storage and factorised."""
        n, h = self.n, self.h
        bandwidth = 2 * n - 1
        lower, diag, upper = band_positions(self.M, n)
        ab = np.zeros((3 * bandwidth + 1, self.M * n))
        flat = ab.reshape(-1)
        Gh, Ph = G / h**2, Rp / (2 * h)
        flat[lower] = (Gh - Ph)[1:].ravel()
        flat[diag] = (Rx - (2 / h**2 + shift) * G).ravel()
        flat[upper] = (Gh + Ph)[:-1].ravel()
        return BandedLU(ab, bandwidth)


