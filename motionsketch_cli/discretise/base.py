"""The discretisation seam: a curve of N points whose ends are the start and the goal, and
what a discretisation must give the covariant residual (:mod:`residual`).

A :class:`Discretisation` holds the fixed ends and the unknowns' layout (the N - 2 interior
points, flattened point by point), gives a curve's points, velocities and accelerations
(:meth:`Discretisation.points`) and assembles and factorises the Jacobian from the
Lagrangian's blocks at those points (:meth:`Discretisation.factorise`).  Second-order
differences (:mod:`differences`) and Chebyshev collocation (:mod:`chebyshev`) are its
implementations; a new one is one module and its option in ``solver:``.  Its contract test
(``tests/contract/test_discretisation.py``) checks :meth:`Discretisation.factorise` against
differences of :meth:`Discretisation.points` through a Lagrangian's R.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from motionsketch_cli.lagrangian import Lagrangian


class Discretisation(ABC):
    """A curve of N points whose ends are the start and the goal; the unknowns ``y`` are
    the N - 2 interior points, flattened point by point (``M`` of them, ``n`` states).

    Implementers set ``start``, ``goal``, ``N``, ``n``, ``M`` and ``t`` (the curve's times
    in [0, 1]) and give :meth:`points` and :meth:`factorise`; the capabilities below have
    declared defaults.
    """

    start: np.ndarray
    goal: np.ndarray
    N: int
    n: int
    M: int
    t: np.ndarray
    #: Whether Newton should keep its factors for chord steps (where factorising costs
    #: several residuals).
    reuse_factors: bool = False
    #: Newton steps below this (relative to the curve's size) are rounding.
    rounding_floor: float = 0.0

    def curve(self, y: np.ndarray) -> np.ndarray:
        """The whole curve, shape (N, n), from the interior unknowns."""
        v = np.empty((self.N, self.n))
        v[0], v[-1] = self.start, self.goal
        v[1:-1] = y.reshape(self.M, self.n)
        return v

    @abstractmethod
    def points(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, v_t, v_tt) at the interior points, shapes (M, n)."""

    @abstractmethod
    def factorise(self, Rx: np.ndarray, Rp: np.ndarray, G: np.ndarray, shift: float) -> Any:
        """The Jacobian dR/dy - shift diag(G) from the Lagrangian's blocks at the interior
        points, factorised (:mod:`factors`); raises numpy.linalg.LinAlgError where it is
        singular or not finite."""

    # ---- fused native calls (a declared capability: None where there is none) --------
    def linearise(self, lagrangian: Lagrangian, y: np.ndarray, k: float, shift: float
                  ) -> tuple | None:
        """(R, blocks, factors) in one native call, or None (the default)."""
        return None

    def residual(self, lagrangian: Lagrangian, y: np.ndarray, k: float) -> np.ndarray | None:
        """R alone in one native call, or None (the default)."""
        return None

    def k_derivative_at_rest(self, lagrangian: Lagrangian, y: np.ndarray, k: float
                             ) -> np.ndarray | None:
        """dR/dk at rest in one native call, or None (the default)."""
        return None
