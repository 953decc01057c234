"""The discretised Euler-Lagrange equation in covariant form, for the steady solve and the flow.

The flow's limit s -> infinity solves R(v) = M v_tt + b(v, v_t) = 0 (for the
metric's energy M = G and b as in eq. 10, :mod:`lagrangian`: the geodesic
equation v_tt + Gamma(v)(v_t, v_t) = 0 of eq. 9 multiplied by G, which has the
same solutions and needs no inverse of G), on a :class:`discretise.base.Discretisation`,
which assembles its Jacobian from the Lagrangian's blocks.  The same system with the mass
term, R - M (v - v_old) / ds, is one backward-Euler step of the GHF written as M v_s = R:
the pseudo-transient continuation of :mod:`solvers.steady` follows the flow with it.

R is affine in k (G = k A + B in every metric form, and the obstacle barrier
is a factor), so dR/dk = R|_{k=1} - R|_{k=0} exactly.  k is an argument of every method:
one system serves a whole continuation in k.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from motionsketch_cli.discretise.base import Discretisation
from motionsketch_cli.lagrangian import Lagrangian, residual


class CovariantSystem:
    """R(v, k) = M v_tt + b on a discretisation's interior points (:mod:`lagrangian`) at any
    penalty k, and its Jacobian (the discretisation assembles and factorises it)."""

    def __init__(self, grid: Discretisation, lagrangian: Lagrangian) -> None:
        self.grid, self.lagrangian = grid, lagrangian

    def curve(self, y: np.ndarray) -> np.ndarray:
        return self.grid.curve(y)

    def residual(self, y: np.ndarray, k: float) -> np.ndarray:
        """R at the interior points, flattened (in one native call where the grid has one:
        :meth:`discretise.base.Discretisation.residual`)."""
        R = self.grid.residual(self.lagrangian, y, k)
        return residual(self.lagrangian, *self.grid.points(y), k).ravel() if R is None else R

    def flow_speed(self, y: np.ndarray, k: float) -> float:
        """max |M^-1 R| (= |v_tt + Gamma(v)(v_t, v_t)|): how fast the flow still moves v."""
        x, p, a = self.grid.points(y)
        M, b = self.lagrangian.split(x, p, k)
        R = np.einsum("...lj,...j->...l", M, a) + b
        with np.errstate(all="ignore"):
            try:
                speed = np.abs(np.linalg.solve(M, R[..., None])).max()
            except np.linalg.LinAlgError:
                return float("inf")
        return float(speed) if np.isfinite(speed) else float("inf")

    def k_derivative(self, y: np.ndarray, k: float, at_rest: bool = False) -> np.ndarray:
        """dR/dk at y (exact: R is affine in k; :meth:`lagrangian.Lagrangian.k_derivative`);
        ``at_rest``: y is a zero of R at ``k`` (a converged curve), which the Lagrangian
        may use (:meth:`lagrangian.Lagrangian.k_derivative_at_rest`)."""
        if at_rest:
            dR = self.grid.k_derivative_at_rest(self.lagrangian, y, k)
            if dR is not None:
                return dR
            return self.lagrangian.k_derivative_at_rest(*self.grid.points(y), k).ravel()
        return self.lagrangian.k_derivative(*self.grid.points(y)).ravel()

    def linearise(self, y: np.ndarray, k: float, shift: float = 0.0) -> tuple[np.ndarray, Any]:
        """R(y) and the factorised dR/dy - shift * diag(M) (the grid assembles it).

        ``shift = 1/ds`` gives the matrix of a backward-Euler step of length ds of
        M v_s = R; ``shift = 0`` the Newton matrix.

        Raises
        ------
        numpy.linalg.LinAlgError
            If the matrix is singular or not finite.
        """
        R, _, lu = self.linearise_blocks(y, k, shift)
        return R, lu

    def linearise_blocks(self, y: np.ndarray, k: float, shift: float = 0.0
                         ) -> tuple[np.ndarray, tuple[np.ndarray, ...], Any]:
        """:meth:`linearise` and the Jacobian's blocks (:meth:`linearisation`), for another
        shift's :meth:`factorise`; in one native call where the grid has one."""
        out = self.grid.linearise(self.lagrangian, y, k, shift)
        if out is not None:
            return out
        R, blocks = self.linearisation(y, k)
        return R, blocks, self.factorise(blocks, shift)

    def linearisation(self, y: np.ndarray, k: float
                      ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """R(y) and the Jacobian's blocks (R_x, R_p, G) at every point: one evaluation of the
        Lagrangian's terms, to be factorised at any shift (:meth:`factorise`)."""
        R, Rx, Rp, G = self.lagrangian.linearise(*self.grid.points(y), k)
        return R.ravel(), (Rx, Rp, G)

    def factorise(self, blocks: tuple[np.ndarray, ...], shift: float = 0.0) -> Any:
        """dR/dy - shift * diag(M), assembled by the grid from :meth:`linearisation`'s blocks
        and factorised.

        Raises
        ------
        numpy.linalg.LinAlgError
            If the matrix is singular or not finite.
        """
        return self.grid.factorise(*blocks, shift)
