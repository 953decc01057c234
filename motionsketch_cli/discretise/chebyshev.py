"""Chebyshev–Gauss–Lobatto collocation on t in [0, 1]: nodes, differentiation, integration,
interpolation and coefficients (numpy only).

With M nodes t_j = (1 - cos(pi j / (M - 1))) / 2, j = 0 .. M-1 (both ends included), a
curve is the polynomial of degree M - 1 through its values there.  The matrices here act
on those values (Trefethen, *Spectral Methods in MATLAB*, 2000, ch. 6 and 12):

* ``D``, ``D @ D``: its first and second derivatives at the nodes;
* ``S``: its integral from 0 to each node (the Lobatto IIIA collocation of x' = f,
  exact for polynomials of degree M - 1, superconvergent at t = 1);
* ``coefficients``: its Chebyshev coefficients a_k (T_k(1 - 2 t)), whose decay says how
  well M nodes resolve it;
* ``interpolation(t)``: its values at any t (barycentric formula), and its derivative
  (``resampling``: at the nodes of a finer grid, cached);
  :class:`Polynomial` the same as a function of t, fast at a single t;
  :func:`resolved_polynomial` the interpolant of a smooth function on as many nodes as it
  needs.

The GHF's plans are smooth curves whose coefficients decay geometrically, so a
dozen or two nodes match hundreds of finite-difference points (issue 10).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.discretise.base import Discretisation
from motionsketch_cli.factors import DenseLU
from motionsketch_cli.native.chebyshev import (
    ChebyshevJacobian,
    ChebyshevNodes,
    chebyshev_jacobian,
)

if TYPE_CHECKING:
    from motionsketch_cli.lagrangian import Lagrangian
    from motionsketch_cli.spec.settings import NativeOptions


@lru_cache(maxsize=32)
def nodes(M: int) -> np.ndarray:
    """The M Chebyshev–Gauss–Lobatto nodes on [0, 1], ascending, ends included."""
    return (1.0 - np.cos(np.pi * np.arange(M) / (M - 1))) / 2


@lru_cache(maxsize=32)
def differentiation(M: int) -> tuple[np.ndarray, np.ndarray]:
    """(D, D2): d/dt and d^2/dt^2 of the interpolant at the nodes, shape (M, M)."""
    N = M - 1
    x = np.cos(np.pi * np.arange(M) / N)  # on [-1, 1], descending
    c = np.ones(M)
    c[[0, -1]] = 2.0
    c *= (-1.0) ** np.arange(M)
    dx = x[:, None] - x[None, :]
    Dx = np.outer(c, 1.0 / c) / (dx + np.eye(M))
    Dx -= np.diag(Dx.sum(axis=1))
    D = -2.0 * Dx  # t = (1 - x) / 2
    D.flags.writeable = False
    D2 = D @ D
    D2.flags.writeable = False
    return D, D2


@lru_cache(maxsize=32)
def _chebyshev_values(M: int) -> np.ndarray:
    """T[j, k] = T_k(x_j), the values of the Chebyshev polynomials at the nodes."""
    j, k = np.meshgrid(np.arange(M), np.arange(M), indexing="ij")
    T = np.cos(np.pi * j * k / (M - 1))
    T.flags.writeable = False
    return T


@lru_cache(maxsize=32)
def _to_coefficients(M: int) -> np.ndarray:
    """C with a = C f: the Chebyshev coefficients of the interpolant of nodal values f."""
    N = M - 1
    halve = np.ones(M)
    halve[[0, -1]] = 0.5
    C = (2.0 / N) * (_chebyshev_values(M) * halve[None, :]) * halve[:, None]
    C.flags.writeable = False
    return C


def coefficients(values: np.ndarray) -> np.ndarray:
    """The Chebyshev coefficients (along axis 0) of the interpolant of nodal ``values``."""
    values = np.asarray(values)
    if values.ndim == 2:  # the same product as tensordot's, without its reshaping
        return _to_coefficients(len(values)) @ values
    return np.tensordot(_to_coefficients(len(values)), values, axes=1)


@lru_cache(maxsize=32)
def integration(M: int) -> np.ndarray:
    """S with (S f)_j = int_0^{t_j} p(s) ds, p the interpolant of f, shape (M, M)."""
    N = M - 1
    # integrate the Chebyshev series in x = 1 - 2t: int T_k dx = T_{k+1}/(2(k+1))
    # - T_{k-1}/(2(k-1)) (k >= 2), int T_0 = T_1, int T_1 = T_2 / 4
    K = np.zeros((M + 1, M))  # coefficients of the antiderivative in x, one column per T_k
    K[1, 0] = 1.0
    if M > 1:
        K[2, 1] = 0.25
    for k in range(2, M):
        K[k + 1, k] += 1.0 / (2 * (k + 1))
        K[k - 1, k] -= 1.0 / (2 * (k - 1))
    x = np.cos(np.pi * np.arange(M) / N)
    T = np.cos(np.arange(M + 1)[None, :] * np.arccos(np.clip(x, -1, 1))[:, None])
    F = T @ K  # antiderivative in x at the nodes, per T_k
    F -= F[0]  # from x = 1 (t = 0)
    S = -0.5 * F @ _to_coefficients(M)  # dt = -dx / 2
    S.flags.writeable = False
    return S


def interpolation(M: int, t: np.ndarray, derivative: bool = False) -> np.ndarray:
    """The matrix taking nodal values to the interpolant's values at ``t`` (shape (len(t),
    M)), or with ``derivative`` to its derivative there (barycentric formula)."""
    t = np.asarray(t, dtype=float)
    tj = nodes(M)
    w = (-1.0) ** np.arange(M)
    w[[0, -1]] *= 0.5
    diff = t[:, None] - tj[None, :]
    exact = np.isclose(diff, 0.0, rtol=0, atol=1e-15)
    diff[exact] = 1.0
    q = w[None, :] / diff
    L = q / q.sum(axis=1, keepdims=True)
    rows = exact.any(axis=1)
    L[rows] = exact[rows].astype(float)
    if not derivative:
        return L
    # d/dt of the interpolant = interpolant of D f (a polynomial of lower degree)
    return L @ differentiation(M)[0]


@lru_cache(maxsize=32)
def resampling(M: int, M2: int) -> np.ndarray:
    """:func:`interpolation` from M nodes to the M2 nodes of a finer grid (a refinement's
    prolongation), made once, read-only."""
    L = interpolation(M, nodes(M2))
    L.flags.writeable = False
    return L


class Polynomial:
    """The interpolant of nodal ``values`` (shape (M, ...)) as a function of t in [0, 1]:
    ``p(t)`` for a float gives one value (its Chebyshev series, sum a_k cos(k theta) with
    cos theta = 1 - 2t, clipped to [0, 1]: three numpy operations, 3 us -- the
    followed-path integration calls it at every stage), for an array one row per entry
    (the barycentric formula); ``p.derivative()`` is the polynomial of its derivative."""

    def __init__(self, values: np.ndarray) -> None:
        self.values = np.asarray(values, dtype=float)
        self.M = M = len(self.values)
        self._coefficients = coefficients(self.values.reshape(M, -1))
        self._k = np.arange(M, dtype=float)

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        if np.ndim(t) == 0:
            x = min(1.0, max(-1.0, 1.0 - 2.0 * float(t)))
            T = np.cos(self._k * math.acos(x))  # T_k(x), accurate to rounding
            return (T @ self._coefficients).reshape(self.values.shape[1:])
        return np.tensordot(interpolation(self.M, t), self.values, axes=1)

    def derivative(self) -> Polynomial:
        return Polynomial(np.tensordot(differentiation(self.M)[0], self.values, axes=1))


def resolved_polynomial(f: Callable[[np.ndarray], np.ndarray], *, tol: float = 1e-14,
                        start: int = 33, cap: int = 257) -> Polynomial | None:
    """The Chebyshev interpolant of a smooth function ``f(t)`` (vectorised, values
    (len(t), ...)) on as many nodes as resolve it -- 33, 65, ... up to ``cap`` -- or None
    if its last three coefficients stay above ``tol`` of its largest (chebfun's test:
    the interpolant then equals f to about ``tol`` times its size)."""
    M = start
    while M <= cap:
        values = np.asarray(f(nodes(M)), dtype=float)
        if not np.isfinite(values).all():
            return None
        a = np.abs(coefficients(values.reshape(M, -1)))
        if a[-3:].max() <= tol * max(float(a.max()), 1e-300):
            return Polynomial(values)
        M = 2 * M - 1  # nested: the new nodes interleave the old
    return None


@lru_cache(maxsize=32)
def sobolev_inverse(M: int, power: float = 2.0) -> np.ndarray:
    """W^-1 for the norm |f|^2 = sum_k (1 + k^2)^power a_k^2 of nodal values f (a = C f):
    W^-1 = T diag(1 / (1 + k^2)^power) T^T.  A smooth least change in this norm keeps the
    landing's controls spectrally accurate (an L2 change is rough at the node scale)."""
    k = np.arange(M)
    T = _chebyshev_values(M)
    Winv = (T / (1.0 + k**2) ** power) @ T.T
    Winv.flags.writeable = False
    return Winv


def tail(values: np.ndarray, count: int = 3) -> float:
    """How unresolved a curve of nodal ``values`` (shape (M, n)) is: the largest of its last
    ``count`` Chebyshev coefficients relative to its largest, per coordinate, worst over them.

    A coordinate that hardly moves (a joint whose values vary by 1e-12: its coefficients
    are rounding) is measured against TAIL_FLOOR of the largest coefficient of all instead
    of its own, so that its rounding does not count as a lack of resolution."""
    a = np.abs(coefficients(values))
    largest = a.max(axis=0)
    scale = np.maximum(largest, max(TAIL_FLOOR * float(largest.max()), 1e-300))
    return float((a[-count:].max(axis=0) / scale).max())


#: The smallest coordinate scale :func:`tail` measures against, relative to the largest.
TAIL_FLOOR = 1e-9


# --------------------------------------------------------------------------- the grid


@lru_cache(maxsize=32)
def _native_jacobian(M: int, folder: Path | None) -> ChebyshevJacobian | None:
    """The C assembler of an M-node grid's Jacobian (:func:`native.chebyshev.
    chebyshev_jacobian`), made once a process per M and folder: its argument types and
    addresses were 20 of a grid's 32 us, and a solve makes 2-6 grids."""
    D, D2 = differentiation(M)
    return chebyshev_jacobian(D[1:-1, 1:-1], D2[1:-1, 1:-1],
                              np.concatenate([D[1:-1], D2[1:-1]]), folder)


@lru_cache(maxsize=32)
def _chebyshev_operators(M: int, n: int) -> tuple[np.ndarray, ...]:
    """What a :class:`ChebyshevGrid` of M nodes in n states holds apart from its ends, made
    once (65 of its 75 us) and shared read-only: the nodes t, D and D^2, their interior
    blocks, the interior rows of both stacked (v_t and v_tt in one product:
    :meth:`ChebyshevGrid.nodes`), the interior blocks side by side, shape (M - 2, 1, M - 2,
    2) (:meth:`ChebyshevGrid.factorise`), and the flat positions of the Jacobian's diagonal
    blocks."""
    D, D2 = differentiation(M)
    Di, D2i = D[1:-1, 1:-1], D2[1:-1, 1:-1]
    rows = np.ascontiguousarray(np.concatenate([D[1:-1], D2[1:-1]]))
    D12 = np.ascontiguousarray(np.stack([Di, D2i], axis=-1))[:, None]
    m, a, b = np.meshgrid(np.arange(M - 2), np.arange(n), np.arange(n), indexing="ij")
    size = (M - 2) * n
    diagonal = ((m * n + a) * size + m * n + b).ravel()
    made = (nodes(M), D, D2, Di, D2i, rows, D12, diagonal)
    for array in made:
        array.flags.writeable = False
    return made


class ChebyshevGrid(Discretisation):
    """M Chebyshev–Gauss–Lobatto nodes on [0, 1] (:mod:`chebyshev`) with the start and the goal
    at the ends: v_t = D v and v_tt = D^2 v use every node, so the Jacobian is dense in the
    node index (M - 2 blocks of n x n per block row), and a dozen or two nodes resolve a
    smooth plan that second-order differences need hundreds of points for (issue 10)."""

    #: The dense Jacobian and its LU cost four residuals at 16 nodes: Newton keeps them
    #: for chord steps once it converges fast (:func:`solvers.steady.newton`).
    reuse_factors = True

    def __init__(self, M: int, start: np.ndarray, goal: np.ndarray,
                 native: NativeOptions | None = None) -> None:
        self.start = np.asarray(start, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        self.N, self.n, self.M = M, len(self.start), M - 2
        (self.t, self.D, self.D2, self.Di, self.D2i, self._rows, self._D12,
         self._diagonal) = _chebyshev_operators(M, self.n)
        #: Newton steps below this (relative) are rounding: D^2's entries grow like M^4, and
        #: the residual's rounding with them (at M = 48 a 1e-11 step cannot be met)
        self.rounding_floor = 1e-16 * M**4
        #: the same Jacobian assembled in C, where native code is on and builds
        #: (:mod:`native.chebyshev`)
        self._native = (_native_jacobian(M, native.folder)
                        if native is not None and native.enabled else None)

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
        :meth:`discretise.residual.CovariantSystem.linearisation`'s blocks), else None."""
        out = self._fused_call(lagrangian.linearise_lu, y, k, shift)
        if out is None:
            return None
        R, blocks, lu = out
        return R.ravel(), blocks, lu

    def residual(self, lagrangian: Lagrangian, y: np.ndarray, k: float) -> np.ndarray | None:
        """R alone, flattened, in one native call where the Lagrangian has one
        (``residual_nodes``: the nodes' v_t and v_tt and R = G a + b without leaving C, with
        the sums of :meth:`linearise`'s R), else None."""
        R = self._fused_call(lagrangian.residual_nodes, y, k)
        return None if R is None else R.ravel()

    def k_derivative_at_rest(self, lagrangian: Lagrangian, y: np.ndarray, k: float
                             ) -> np.ndarray | None:
        """:meth:`lagrangian.Lagrangian.k_derivative_at_rest`, flattened, by the Lagrangian's
        native ``k_derivative_at_rest_nodes`` where it has one, else None."""
        dR = self._fused_call(lagrangian.k_derivative_at_rest_nodes, y, k)
        return None if dR is None else dR.ravel()

    def _fused_call(self, call: Callable[..., Any], y: np.ndarray, k: float, *rest: float
                    ) -> Any:
        """One of the Lagrangian's fused native calls at this grid's curve with interior
        values ``y`` (``call(y, k, the grid's ChebyshevNodes, *rest)``; a Lagrangian without
        one returns None), or None where native code is off here."""
        if self._native is None:
            return None
        return call(y, k, self._fused, *rest)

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
        LAPACK factorises in place (:func:`native.chebyshev.chebyshev_jacobian`)."""
        M, n = self.M, self.n
        if self._native is not None:
            return DenseLU(self._native(Rx, Rp, G, shift))
        B = np.empty((M, n, 2, n))
        B[:, :, 0], B[:, :, 1] = Rp, G
        J = np.matmul(self._D12, B)  # (M, n, M, n) in C order: the flat view below is J
        flat = J.reshape(-1)
        flat[self._diagonal] += (Rx - shift * G).ravel()
        return DenseLU(J.reshape(M * n, M * n))


