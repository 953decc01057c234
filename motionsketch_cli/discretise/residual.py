"""The discretised Euler-Lagrange equation in covariant form, for the steady solve and the flow.

The flow's limit s -> infinity solves R(v) = M v_tt + b(v, v_t) = 0 (for the
metric's energy M = G and b as in eq. 10, :mod:`lagrangian`: the geodesic
equation v_tt + Gamma(v)(v_t, v_t) = 0 of eq. 9 multiplied by G, which has the
same solutions and needs no inverse of G).  On a :class:`Grid` with central
differences (a = v_tt, p = v_t) the Jacobian is block-tridiagonal,

    dR_i/dv_i     = -2/h^2 M + R_x,
    dR_i/dv_i+-1  =  1/h^2 M +- R_p / (2h),

from the Lagrangian's blocks R_x, R_p, R_a = M, and is assembled straight into
LAPACK's banded storage.  The same system with the mass term, R - M (v -
v_old) / ds, is one backward-Euler step of the GHF written as M v_s = R: the
pseudo-transient continuation of :mod:`steady` follows the flow with it.

R is affine in k (G = k A + B in every metric form, and the obstacle barrier
is a factor), so dR/dk = R|_{k=1} - R|_{k=0} exactly.
"""

from __future__ import annotations

import functools
from functools import lru_cache
from typing import Any

import numpy as np

from motionsketch_cli.factors import BandedLU, DenseLU
from motionsketch_cli.lagrangian import Lagrangian, residual
from motionsketch_cli.native.lib import ChebyshevNodes, chebyshev_jacobian


@lru_cache(maxsize=16)
def _band_positions(M: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


class _FixedEnds:
    """A curve of N points whose ends are the start and the goal; the unknowns ``y`` are
    the N - 2 interior points, flattened point by point."""

    start: np.ndarray
    goal: np.ndarray
    N: int
    n: int
    M: int

    def curve(self, y: np.ndarray) -> np.ndarray:
        """The whole curve, shape (N, n), from the interior unknowns."""
        v = np.empty((self.N, self.n))
        v[0], v[-1] = self.start, self.goal
        v[1:-1] = y.reshape(self.M, self.n)
        return v


class Grid(_FixedEnds):
    """N points t_i = i h on [0, 1] with the start and the goal at the ends, and
    second-order central differences; the unknowns ``y`` are the N - 2 interior points,
    flattened point by point.

    The discretisation seam: a :class:`CovariantSystem` asks a grid for the points,
    velocities and accelerations of a curve and for the banded assembly of the
    Jacobian blocks; another family of discretisations is another grid.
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
        lower, diag, upper = _band_positions(self.M, n)
        ab = np.zeros((3 * bandwidth + 1, self.M * n))
        flat = ab.reshape(-1)
        Gh, Ph = G / h**2, Rp / (2 * h)
        flat[lower] = (Gh - Ph)[1:].ravel()
        flat[diag] = (Rx - (2 / h**2 + shift) * G).ravel()
        flat[upper] = (Gh + Ph)[:-1].ravel()
        return BandedLU(ab, bandwidth)


@lru_cache(maxsize=32)
def _chebyshev_operators(M: int, n: int) -> tuple[np.ndarray, ...]:
    """What a :class:`ChebyshevGrid` of M nodes in n states holds apart from its ends, made
    once (65 of its 75 us) and shared read-only: the nodes t, D and D^2, their interior
    blocks, the interior rows of both stacked (v_t and v_tt in one product:
    :meth:`ChebyshevGrid.nodes`), the interior blocks side by side, shape (M - 2, 1, M - 2,
    2) (:meth:`ChebyshevGrid.factorise`), and the flat positions of the Jacobian's diagonal
    blocks."""
    from motionsketch_cli.discretise import chebyshev

    D, D2 = chebyshev.differentiation(M)
    Di, D2i = D[1:-1, 1:-1], D2[1:-1, 1:-1]
    rows = np.ascontiguousarray(np.concatenate([D[1:-1], D2[1:-1]]))
    D12 = np.ascontiguousarray(np.stack([Di, D2i], axis=-1))[:, None]
    m, a, b = np.meshgrid(np.arange(M - 2), np.arange(n), np.arange(n), indexing="ij")
    size = (M - 2) * n
    diagonal = ((m * n + a) * size + m * n + b).ravel()
    made = (chebyshev.nodes(M), D, D2, Di, D2i, rows, D12, diagonal)
    for array in made:
        array.flags.writeable = False
    return made


class ChebyshevGrid(_FixedEnds):
    """M Chebyshev–Gauss–Lobatto nodes on [0, 1] (:mod:`chebyshev`) with the start and the goal
    at the ends: v_t = D v and v_tt = D^2 v use every node, so the Jacobian is dense in the
    node index (M - 2 blocks of n x n per block row), and a dozen or two nodes resolve a
    smooth plan that second-order differences need hundreds of points for (issue 10)."""

    #: The dense Jacobian and its LU cost four residuals at 16 nodes: Newton keeps them
    #: for chord steps once it converges fast (:func:`steady.newton`).
    reuse_factors = True

    def __init__(self, M: int, start: np.ndarray, goal: np.ndarray) -> None:
        self.start = np.asarray(start, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        self.N, self.n, self.M = M, len(self.start), M - 2
        (self.t, self.D, self.D2, self.Di, self.D2i, self._rows, self._D12,
         self._diagonal) = _chebyshev_operators(M, self.n)
        #: Newton steps below this (relative) are rounding: D^2's entries grow like M^4, and
        #: the residual's rounding with them (at M = 48 a 1e-11 step cannot be met)
        self.rounding_floor = 1e-16 * M**4
        #: the same Jacobian assembled in C, where native code is available (:mod:`native`)
        self._native = chebyshev_jacobian(M)

    def points(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interior nodes, v_t and v_tt there (spectral differentiation)."""
        x, p, a = self.nodes(y)
        return x, p, a

    def nodes(self, y: np.ndarray) -> np.ndarray:
        """:meth:`points` as one array, shape (3, M, n): x, v_t, v_tt at the interior nodes
        (one product of the stacked rows of D and D^2 with the curve, written in place)."""
        M, n = self.M, self.n
        out = np.empty((3, M, n))
        out[0] = y.reshape(M, n)
        np.matmul(self._rows, self.curve(y), out=out[1:].reshape(2 * M, n))
        return out

    def linearise(self, lagrangian: Lagrangian, y: np.ndarray, k: float, shift: float
                  ) -> tuple[np.ndarray, tuple[np.ndarray, ...], DenseLU] | None:
        """(R, the blocks, the factorised Jacobian) in one native call where the Lagrangian
        has one (``linearise_lu``: the nodes' v_t and v_tt, its terms, this grid's matrix and
        getrf without leaving C; the same numbers as :meth:`factorise` on
        :meth:`CovariantSystem.linearisation`'s blocks), else None."""
        out = self._fused_call(lagrangian, "linearise_lu", y, k, shift)
        if out is None:
            return None
        R, blocks, lu = out
        return R.ravel(), blocks, lu

    def residual(self, lagrangian: Lagrangian, y: np.ndarray, k: float) -> np.ndarray | None:
        """R alone, flattened, in one native call where the Lagrangian has one
        (``residual_nodes``: the nodes' v_t and v_tt and R = G a + b without leaving C, with
        the sums of :meth:`linearise`'s R), else None."""
        R = self._fused_call(lagrangian, "residual_nodes", y, k)
        return None if R is None else R.ravel()

    def k_derivative_at_rest(self, lagrangian: Lagrangian, y: np.ndarray, k: float
                             ) -> np.ndarray | None:
        """:meth:`lagrangian.Lagrangian.k_derivative_at_rest`, flattened, by the Lagrangian's
        native ``k_derivative_at_rest_nodes`` where it has one, else None."""
        dR = self._fused_call(lagrangian, "k_derivative_at_rest_nodes", y, k)
        return None if dR is None else dR.ravel()

    def _fused_call(self, lagrangian: Lagrangian, name: str, y: np.ndarray, k: float,
                    *rest: float) -> Any:
        """The Lagrangian's native ``name`` at this grid's curve with interior values ``y``
        (``name(y, k, the grid's ChebyshevNodes, *rest)``), or None where it has none, native
        code is off, or it declines."""
        fused = getattr(lagrangian, name, None)
        if fused is None or self._native is None:
            return None
        return fused(y, k, self._fused, *rest)

    @functools.cached_property
    def _fused(self) -> ChebyshevNodes:
        """What the fused calls need of this grid besides its Jacobian's assembler (made at
        the first: a grid for a diagnostic never needs it)."""
        return ChebyshevNodes(self._native, self.start, self.goal)

    def factorise(self, Rx: np.ndarray, Rp: np.ndarray, G: np.ndarray, shift: float
                  ) -> DenseLU:
        """dR_i/dv_j = R_x,i delta_ij + R_p,i D_ij + G_i D2_ij, minus shift G_i delta_ij.

        The first two terms are one stacked product, J[i, a, j, b] = sum over t of
        [D, D2][i, j, t] [R_p, G][i, a, t, b]: half the time of two broadcast products and
        a sum at 14 nodes, a quarter at 32 (the intermediate arrays are J's size) -- or, where
        native code is available, one C call that writes J in column-major order, which
        LAPACK factorises in place (:func:`native.chebyshev_jacobian`)."""
        M, n = self.M, self.n
        if self._native is not None:
            return DenseLU(self._native(Rx, Rp, G, shift))
        B = np.empty((M, n, 2, n))
        B[:, :, 0], B[:, :, 1] = Rp, G
        J = np.matmul(self._D12, B)  # (M, n, M, n) in C order: the flat view below is J
        flat = J.reshape(-1)
        flat[self._diagonal] += (Rx - shift * G).ravel()
        return DenseLU(J.reshape(M * n, M * n))


class CovariantSystem:
    """R(v) = M v_tt + b on a grid's interior points (:mod:`lagrangian`) at penalty ``k``,
    and its banded Jacobian."""

    def __init__(self, grid: Grid | ChebyshevGrid, lagrangian: Lagrangian, k: float) -> None:
        self.grid, self.lagrangian, self.k = grid, lagrangian, float(k)

    def at_k(self, k: float) -> CovariantSystem:
        """The same grid and Lagrangian at penalty ``k``."""
        return CovariantSystem(self.grid, self.lagrangian, k)

    def curve(self, y: np.ndarray) -> np.ndarray:
        return self.grid.curve(y)

    def residual(self, y: np.ndarray) -> np.ndarray:
        """R at the interior points, flattened (in one native call where the grid has one:
        :meth:`ChebyshevGrid.residual`)."""
        fused = getattr(self.grid, "residual", None)
        R = None if fused is None else fused(self.lagrangian, y, self.k)
        return residual(self.lagrangian, *self.grid.points(y), self.k).ravel() if R is None else R

    def flow_speed(self, y: np.ndarray) -> float:
        """max |M^-1 R| (= |v_tt + Gamma(v)(v_t, v_t)|): how fast the flow still moves v."""
        x, p, a = self.grid.points(y)
        M, b = self.lagrangian.split(x, p, self.k)
        R = np.einsum("...lj,...j->...l", M, a) + b
        with np.errstate(all="ignore"):
            try:
                speed = np.abs(np.linalg.solve(M, R[..., None])).max()
            except np.linalg.LinAlgError:
                return float("inf")
        return float(speed) if np.isfinite(speed) else float("inf")

    def k_derivative(self, y: np.ndarray, at_rest: bool = False) -> np.ndarray:
        """dR/dk at y (exact: R is affine in k; :meth:`lagrangian.Lagrangian.k_derivative`);
        ``at_rest``: y is a zero of R at this k (a converged curve), which the Lagrangian
        may use (:meth:`lagrangian.Lagrangian.k_derivative_at_rest`)."""
        if at_rest:
            fused = getattr(self.grid, "k_derivative_at_rest", None)
            dR = None if fused is None else fused(self.lagrangian, y, self.k)
            if dR is not None:
                return dR
            return self.lagrangian.k_derivative_at_rest(*self.grid.points(y), self.k).ravel()
        return self.lagrangian.k_derivative(*self.grid.points(y)).ravel()

    def linearise(self, y: np.ndarray, shift: float = 0.0) -> tuple[np.ndarray, BandedLU]:
        """R(y) and the factorised dR/dy - shift * diag(M) (the grid assembles it).

        ``shift = 1/ds`` gives the matrix of a backward-Euler step of length ds of
        M v_s = R; ``shift = 0`` the Newton matrix.

        Raises
        ------
        numpy.linalg.LinAlgError
            If the matrix is singular or not finite.
        """
        R, _, lu = self.linearise_blocks(y, shift)
        return R, lu

    def linearise_blocks(self, y: np.ndarray, shift: float = 0.0
                         ) -> tuple[np.ndarray, tuple[np.ndarray, ...], BandedLU | DenseLU]:
        """:meth:`linearise` and the Jacobian's blocks (:meth:`linearisation`), for another
        shift's :meth:`factorise`; in one native call where the grid has one."""
        fused = getattr(self.grid, "linearise", None)
        out = None if fused is None else fused(self.lagrangian, y, self.k, shift)
        if out is not None:
            return out
        R, blocks = self.linearisation(y)
        return R, blocks, self.factorise(blocks, shift)

    def linearisation(self, y: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """R(y) and the Jacobian's blocks (R_x, R_p, G) at every point: one evaluation of the
        Lagrangian's terms, to be factorised at any shift (:meth:`factorise`)."""
        R, Rx, Rp, G = self.lagrangian.linearise(*self.grid.points(y), self.k)
        return R.ravel(), (Rx, Rp, G)

    def factorise(self, blocks: tuple[np.ndarray, ...], shift: float = 0.0) -> BandedLU:
        """dR/dy - shift * diag(M), assembled by the grid from :meth:`linearisation`'s blocks
        and factorised.

        Raises
        ------
        numpy.linalg.LinAlgError
            If the matrix is singular or not finite.
        """
        return self.grid.factorise(*blocks, shift)
