"""LAPACK's LU factors of the Newton and landing matrices, kept for reuse: dense (getrf, the
Chebyshev grid's and the landing's) and banded (gbtrf, the differences' grid)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.lazy import library

if TYPE_CHECKING:
    import scipy.linalg.lapack as lapack
else:  # LAPACK's LU, imported at the first factorisation (scipy.linalg: 0.3 s of a command
    # that only reads a result)
    lapack = library("scipy.linalg.lapack")


class DenseLU:
    """LAPACK's LU factors (getrf) of a dense matrix, reusable (the Chebyshev grid's).

    ``newton_step``: where the factors come from a native linearisation, which solved
    A dy = -R for its own residual R with them (:mod:`native`), that dy -- the same numbers
    as ``solve(-R)``, without a second call; else None.  With it ``residual_norm``, |R|_2,
    and ``step_size``, |dy|_inf (NaN where dy has one): numpy's numbers, worked out in the
    same call."""

    newton_step: np.ndarray | None = None
    residual_norm: float = math.nan
    step_size: float = math.nan

    def __init__(self, A: np.ndarray) -> None:
        if not np.isfinite(A).all():
            raise np.linalg.LinAlgError("the matrix is not finite")
        self.lu, self.piv, info = lapack.dgetrf(A, overwrite_a=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"the matrix is singular (getrf info {info})")

    @classmethod
    def from_factors(cls, lu: np.ndarray, piv: np.ndarray,
                     newton_step: np.ndarray | None = None, *,
                     residual_norm: float = math.nan, step_size: float = math.nan) -> DenseLU:
        """The factors getrf left (Fortran order; 0-based pivots, scipy's convention)."""
        self = cls.__new__(cls)
        self.lu, self.piv, self.newton_step = lu, piv, newton_step
        self.residual_norm, self.step_size = residual_norm, step_size
        return self

    def solve(self, rhs: np.ndarray, transposed: bool = False) -> np.ndarray:
        """The solution x of A x = rhs (with ``transposed``: of A^T x = rhs)."""
        x, info = lapack.dgetrs(self.lu, self.piv, rhs, trans=int(transposed))
        if info != 0:
            raise np.linalg.LinAlgError(f"getrs info {info}")
        return x


class BandedLU:
    """LAPACK's LU factors (gbtrf) of a banded matrix given in its storage, reusable."""

    newton_step: np.ndarray | None = None  # as DenseLU's: never known here

    def __init__(self, ab: np.ndarray, bw: int) -> None:
        if not np.isfinite(ab).all():
            raise np.linalg.LinAlgError("the matrix is not finite")
        self.bw = bw
        self.lu, self.piv, info = lapack.dgbtrf(ab, bw, bw, overwrite_ab=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"the matrix is singular (gbtrf info {info})")

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """The solution x of A x = rhs."""
        x, info = lapack.dgbtrs(self.lu, self.bw, self.bw, rhs, self.piv)
        if info != 0:
            raise np.linalg.LinAlgError(f"gbtrs info {info}")
        return x
