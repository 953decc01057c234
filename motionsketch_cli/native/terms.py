"""The geodesic terms as native code: one C call for R, R_x, R_p and G at every point.

On the Chebyshev default's dozen or two nodes a linearisation is not arithmetic but
numpy's fixed cost per call: the generated metric jet (one call per statement, 70-360
of them) and the ~25 contractions of :func:`lagrangian.covariant_jacobians`, about 2 us
each whatever the size, 0.2-0.3 ms a linearisation (issue 10).  Here a generated table (the
symbolic backend's metric or covectors: the same common subexpressions as its numpy code,
printed by sympy's C99 printer) and a fixed driver that gathers G = k A + B and its jet from
it (``c/metric.c``) and forms

    R_l    = G_lj a_j + b_l,   b_l = d_m g_lj p_j p_m - 1/2 d_l g_jm p_j p_m   (eq. 10)
    R_p,lj = d_m g_lj p_m + d_j g_lm p_m - d_l g_jm p_m
    R_x,lm = d_m d_k g_lj p_j p_k + d_m g_lj a_j - 1/2 d_l d_m g_ij p_i p_j

point by point (the same sums as :func:`lagrangian.covariant_jacobians`, derivative axes
over the metric's ``active`` states) are compiled once by the system's C compiler into a
shared library (:func:`lib.library`) and called through ctypes.  In the projector form G =
k Q + P the table is the covectors' jet and the driver (``c/projector_core.c``,
``c/projector.c``) repeats the sums of :func:`model.projector.geodesic_terms` (points first), the
m x m inverse of F_c^T F_c by Gauss-Jordan with partial pivoting.  A table too large
(:data:`MAX_TABLE`), no compiler or a failed build: None, and the numpy path serves, with
the same numbers to rounding.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.factors import DenseLU
from motionsketch_cli.native.chebyshev import ChebyshevNodes
from motionsketch_cli.native.lib import (
    INT,
    PTR,
    Arena,
    blas,
    build_in_background,
    lapack,
    library,
    source,
)

#: Largest table (its C text, characters) compiled: beyond, the compiler's time and memory
#: outgrow what a solve saves (the shipped problems' tables: 0.15-13 kB).
MAX_TABLE = 500_000
#: The drivers of a table's library, after the header and the table.
METRIC = ("chebyshev.c", "chebyshev_lu.c", "metric.c")
PROJECTOR = ("projector_core.c", "chebyshev.c", "chebyshev_lu.c", "projector.c")


def table_library(table: str, driver: Sequence[str], folder: Path | None
                  ) -> ctypes.CDLL | None:
    """The library of a generated C ``table`` with its ``driver`` (:data:`METRIC`,
    :data:`PROJECTOR`), or None (a table too large, no compiler, a failed build)."""
    if len(table) > MAX_TABLE:
        return None
    return library(_code(table, driver), folder)


def build_table_in_background(table: str, driver: Sequence[str], folder: Path | None
                              ) -> None:
    """Start the build of :func:`table_library`'s library in the background
    (:func:`lib.build_in_background`; nothing for a table too large)."""
    if len(table) <= MAX_TABLE:
        build_in_background(_code(table, driver), folder)


def _code(table: str, driver: Sequence[str]) -> str:
    """The C text of a table's library: the header, the table, its driver."""
    return source("header.h") + table + "\n" + source(*driver)


def metric_terms(table: str, nu: int, gathers: Sequence[np.ndarray], active: np.ndarray,
                 n: int, folder: Path | None) -> NativeTerms | None:
    """The native terms of a generated metric G = k A + B (its table ``native_metric``), or
    None (:func:`table_library`).  An obstacle barrier's factor is the Lagrangian's to apply
    (:func:`lagrangian.barrier_terms`)."""
    lib = table_library(table, METRIC, folder)
    return None if lib is None else NativeTerms(lib, n, active, nu, tuple(gathers))


def projector_terms(table: str, nu: int, gathers: Sequence[np.ndarray], active: np.ndarray,
                    n: int, m: int, folder: Path | None) -> NativeProjector | None:
    """The native terms of the projector form from a generated covectors' jet (its table
    ``native_covectors``), or None (:func:`table_library`)."""
    lib = table_library(table, PROJECTOR, folder)
    return None if lib is None else NativeProjector(lib, n, m, active, nu, tuple(gathers))


class _LUArena(Arena):
    """The blocks C writes a Chebyshev Newton matrix's LU, its int32 pivots and Newton's step
    to (:meth:`NativeTerms.linearise_lu`: :meth:`factors`, read by :func:`_factors`),
    apart from the terms' (whose point counts may be a grid of differences': no (M n)^2
    there), for n states a point."""

    def __init__(self, n: int) -> None:
        super().__init__(lambda M: (M * n) ** 2 + 2 * M * n + 2)
        self.n = n

    def factors(self, M: int) -> tuple[np.ndarray, tuple[tuple[int, ...], int]]:
        """The block for M points, the fused call's arguments into it for the factors and
        the step, and the address of the step's sizes (``step_sizes``: after the step)."""
        return self.addresses(M, self._layout)

    def _layout(self, M: int, at: int) -> tuple[tuple[int, ...], int]:
        """(J, pivots, getrf, step, getrs, ddot) for M n unknowns in the block at ``at``, and
        the address after the step."""
        size = M * self.n
        return ((at, at + 8 * size * size, lapack("dgetrf"), at + 8 * (size * size + size),
                 lapack("dgetrs"), blas("ddot")), at + 8 * (size * size + 2 * size))


def _factors(block: np.ndarray, size: int, info: int) -> Any:
    """The DenseLU of the factors C left in ``block`` (the LU, the int32 pivots, then Newton's
    step for the call's residual: :attr:`factors.DenseLU.newton_step`), views of one copy,
    with the residual's |R|_2 and the step's |dy|_inf C worked out after them."""
    if info != 0:
        raise np.linalg.LinAlgError("the matrix is not finite" if info < 0 else
                                    f"the matrix is singular (getrf info {info})")
    square = size * size
    kept = block[:square + 2 * size + 2].copy()
    squares, largest = kept[square + 2 * size:].tolist()
    return DenseLU.from_factors(kept[:square].reshape(size, size, order="F"),
                                kept[square:square + size].view(np.int32)[:size],
                                kept[square + size:square + 2 * size],
                                residual_norm=math.sqrt(squares), step_size=largest)


def _fused_lu(terms: NativeTerms | NativeProjector, call: Any, y: np.ndarray, k: float,
              grid: ChebyshevNodes, shift: float, outputs: int) -> tuple[np.ndarray, Any]:
    """One fused Chebyshev Newton step of ``terms``' C ``call`` (``ms_linearise_lu``,
    ``ms_projector_lu``: the same arguments after their terms' own) at the interior values
    ``y``: (a copy of the first ``outputs`` values the call wrote after x, p, a, the
    DenseLU of its factors, :func:`_factors`)."""
    mn = len(y)
    with terms._arena.lock, terms._lus.lock:
        block, (head, pointers, curve) = terms._arena.addresses(mn // terms.n, terms._layout)
        factors, (trailing, sizes) = terms._lus.factors(mn // terms.n)
        block[:mn] = y
        info = call(*head, float(k), *pointers, *grid.jacobian.addresses, float(shift),
                    *trailing, grid.jacobian.rows, grid.ends, curve, blas("dgemm"), sizes)
        out = block[3 * mn:3 * mn + outputs].copy()
        return out, _factors(factors, mn, info)


class NativeTerms:
    """R, R_x, R_p and G (:meth:`linearise`), G and b (:meth:`split`) of the energy
    p^T G p, from the compiled table of a model's generated metric (``native_metric``)."""

    def __init__(self, lib: ctypes.CDLL, n: int, active: np.ndarray, nu: int,
                 gathers: tuple[np.ndarray, ...]) -> None:
        self.n, self.r, self.nu = n, len(active), nu
        self.active = np.asarray(active, dtype=np.intp)  # the states G depends on
        kA, B, iG, idG, iddG = (np.ascontiguousarray(g, dtype=np.int64) for g in gathers)
        self._keep = (np.ascontiguousarray(active, dtype=np.int64), kA, B, iG, idG, iddG)
        self.ne = len(kA)
        r, n2 = self.r, n * n
        work = nu + self.ne + r * n2 + r * r * n2 + r * n + n  # the C driver's scratch
        # layout: x, p, a | R, Rx, Rp, G, (d_m G) p (the outputs, contiguous) | scratch |
        # the curve (linearise_lu's v_t and v_tt)
        self._arena = Arena(lambda M: 4 * M * n + 3 * M * n2 + M * r * n + work
                            + (M + 2) * n)
        self._work = work
        self._lus = _LUArena(n)
        self._addresses = tuple(a.ctypes.data for a in self._keep)
        self._lin = lib.ms_linearise
        self._lin.argtypes = [INT] * 5 + [PTR] * 6 + [ctypes.c_double] + [PTR] * 9
        self._lin.restype = INT
        self._split = lib.ms_split
        self._split.argtypes = [INT] * 5 + [PTR] * 5 + [ctypes.c_double] + [PTR] * 5
        self._split.restype = INT
        self._lin_lu = lib.ms_linearise_lu
        self._lin_lu.argtypes = (self._lin.argtypes + [PTR, PTR, ctypes.c_double] + [PTR] * 5
                                 + [PTR] * 6)
        self._lin_lu.restype = INT
        self._res = lib.ms_residual_nodes
        self._res.argtypes = [INT] * 5 + [PTR] * 6 + [ctypes.c_double] + [PTR] * 10
        self._res.restype = INT

    def linearise(self, x: np.ndarray, p: np.ndarray, a: np.ndarray, k: float
                  ) -> tuple[np.ndarray, ...]:
        """(R, R_x, R_p, G, (d_m G) p), shapes (M, n), (M, n, n) x 3, (M, r, n)."""
        M, n = np.shape(x)
        mn, mnn, mrn = M * n, M * n * n, M * self.r * n
        with self._arena.lock:
            block, (head, pointers, _) = self._arena.addresses(M, self._layout)
            block[:3 * mn].reshape(3, M, n)[...] = (x, p, a)
            self._lin(*head, float(k), *pointers)
            out = block[3 * mn:4 * mn + 3 * mnn + mrn].copy()
        return (out[:mn].reshape(M, n), *out[mn:mn + 3 * mnn].reshape(3, M, n, n),
                out[mn + 3 * mnn:].reshape(M, self.r, n))

    def linearise_lu(self, y: np.ndarray, k: float, grid: ChebyshevNodes, shift: float
                     ) -> tuple:
        """:meth:`linearise`'s terms at the interior nodes of the Chebyshev grid's curve with
        the interior values ``y`` (its v_t and v_tt by C's gemm: ``chebyshev_nodes``) and the
        grid's Newton matrix of their blocks (:meth:`native.chebyshev.ChebyshevJacobian.__call__`)
        factorised, in one call: (R, (R_x, R_p, G), lu) with lu a :class:`factors.DenseLU`
        that holds Newton's step for R (and |R|_2, |step|_inf).

        Raises
        ------
        numpy.linalg.LinAlgError
            If the matrix is singular or not finite.
        """
        n = self.n
        mn = len(y)
        M = mn // n
        out, lu = _fused_lu(self, self._lin_lu, y, k, grid, shift, mn + 3 * mn * n)
        return out[:mn].reshape(M, n), out[mn:].reshape(3, M, n, n), lu  # R, R_x, R_p, G

    def residual_nodes(self, y: np.ndarray, k: float, grid: ChebyshevNodes) -> np.ndarray:
        """R = G a + b alone, shape (M, n), at the interior nodes of the Chebyshev grid's
        curve with interior values ``y`` (as :meth:`linearise_lu` forms them), in one call
        with the sums of its R (numpy's einsum rounds differently: the last bits)."""
        n = self.n
        mn = len(y)
        with self._arena.lock:
            block, (head, pointers, curve) = self._arena.addresses(mn // n, self._layout)
            block[:mn] = y
            x, p, a, R, _, _, G, _, work = pointers
            self._res(*head, float(k), x, p, a, R, G, work, grid.jacobian.rows, grid.ends,
                      curve, blas("dgemm"))
            return block[3 * mn:4 * mn].reshape(mn // n, n).copy()

    def _layout(self, M: int, at: int) -> tuple[tuple, tuple, int]:
        """ms_linearise's arguments before k (the sizes, the gathers) and after it (x, p, a,
        R, R_x, R_p, G, (d_m G) p, the scratch in the block at ``at``), and the curve's
        address (linearise_lu's)."""
        n = self.n
        mn, mnn, mrn = M * n, M * n * n, M * self.r * n
        return ((M, n, self.r, self.nu, self.ne, *self._addresses),
                (at, at + 8 * mn, at + 16 * mn, at + 24 * mn, at + 32 * mn,
                 at + 8 * (4 * mn + mnn), at + 8 * (4 * mn + 2 * mnn),
                 at + 8 * (4 * mn + 3 * mnn), at + 8 * (4 * mn + 3 * mnn + mrn)),
                at + 8 * (4 * mn + 3 * mnn + mrn + self._work))

    def split(self, x: np.ndarray, p: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
        M, n = np.shape(x)
        mn, mnn = M * n, M * n * n
        with self._arena.lock:  # layout: x, p | G, b | scratch
            block, at = self._arena.block(M)
            block[:2 * mn].reshape(2, M, n)[...] = (x, p)
            self._split(M, n, self.r, self.nu, self.ne, *self._addresses[:5], float(k), at,
                        at + 8 * mn, at + 16 * mn, at + 8 * (2 * mn + mnn),
                        at + 8 * (3 * mn + mnn))
            out = block[2 * mn:3 * mn + mnn].copy()
        return out[:mnn].reshape(M, n, n), out[mnn:].reshape(M, n)


class NativeProjector:
    """The geodesic terms of the projector form G = I + (k - 1) Q straight from the
    covectors' jet (:func:`model.projector.geodesic_terms`, whose sums the C driver repeats point
    by point), from the compiled table of the model's ``native_covectors``."""

    #: Whether it has the fused Chebyshev Newton step (:meth:`linearise_lu`).
    fused = True

    def __init__(self, lib: ctypes.CDLL, n: int, m: int, active: np.ndarray, nu: int,
                 gathers: tuple[np.ndarray, ...]) -> None:
        self.n, self.m, self.r, self.nu = n, m, len(active), nu
        self.active = np.asarray(active, dtype=np.intp)  # the states F_c depends on
        self._keep = (np.ascontiguousarray(active, dtype=np.int64),
                      *(np.ascontiguousarray(g, dtype=np.int64) for g in gathers))
        self._addresses = tuple(a.ctypes.data for a in self._keep)
        r, nm, n2 = self.r, n * m, n * n
        work = (nu + 4 * nm + 2 * r * nm + r * r * nm + 2 * m * m + 2 * n2 + 5 * m + 7 * n
                + 5 * r * n + 4 * r * m + r * r)  # the C driver's scratch
        # layout: x, p, a | G, R (or b), Rx, Rp, (d_r G) p (the outputs, contiguous) | scratch
        # | the curve (linearise_lu's v_t and v_tt)
        self._arena = Arena(lambda M: 4 * M * n + 3 * M * n2 + M * r * n + work
                            + (M + 2) * n)
        self._work = work
        self._lus = _LUArena(n)
        self._call = lib.ms_projector
        self._call.argtypes = ([INT] * 5 + [PTR] * 4 + [ctypes.c_double, INT]
                               + [PTR] * 9)
        self._call.restype = INT
        self._call_lu = lib.ms_projector_lu
        self._call_lu.argtypes = ([INT] * 5 + [PTR] * 4 + [ctypes.c_double] + [PTR] * 11
                                  + [ctypes.c_double] + [PTR] * 11)
        self._call_lu.restype = INT
        # the projected system: x, u | P, f, f_x (the outputs, contiguous) | scratch
        scratch = nu + nm + r * nm + 2 * m * m + nm + m + n + m + n
        self._system = Arena(lambda M: 3 * M * n + 2 * M * n2 + scratch)
        self._projected = lib.ms_projected
        self._projected.argtypes = [INT] * 5 + [PTR] * 3 + [INT] + [PTR] * 6
        self._projected.restype = INT

    def projected(self, x: np.ndarray, u: np.ndarray, first: bool
                  ) -> tuple[np.ndarray, ...]:
        """(P, P u) and with ``first`` also d(P u)/dx, shapes (M, n, n), (M, n), (M, n, n),
        of the projected control system (:func:`model.projector.projected_velocity`)."""
        M, n = np.shape(x)
        mn, mnn = M * n, M * n * n
        with self._system.lock:
            block, at = self._system.block(M)
            block[:2 * mn].reshape(2, M, n)[...] = (x, u)
            self._projected(M, n, self.m, self.r, self.nu, *self._addresses[:3], int(first),
                            at, at + 8 * mn, at + 16 * mn, at + 8 * (2 * mn + mnn),
                            at + 8 * (3 * mn + mnn), at + 8 * (3 * mn + 2 * mnn))
            out = block[2 * mn:3 * mn + (2 * mnn if first else mnn)].copy()
        return projected_outputs(out, M, n, first)

    def linearise_lu(self, y: np.ndarray, k: float, grid: ChebyshevNodes, shift: float
                     ) -> tuple:
        """:meth:`terms` with ``a`` at the interior nodes of the Chebyshev grid's curve with
        the interior values ``y`` and the grid's Newton matrix factorised, in one call:
        (R, (R_x, R_p, G), lu) (:meth:`NativeTerms.linearise_lu`)."""
        n, mn = self.n, len(y)
        out, lu = _fused_lu(self, self._call_lu, y, k, grid, shift,
                            mn + 3 * mn * n + mn * self.r)
        G, R, Rx, Rp, _ = projector_outputs(out, mn // n, n, self.r, True)
        return R, (Rx, Rp, G), lu

    def _layout(self, M: int, at: int) -> tuple[tuple, tuple, int]:
        """ms_projector_lu's arguments before k (the sizes, the gathers) and after it (x, p,
        a, G, R, R_x, R_p, (d_r G) p, the scratch in the block at ``at``), and the curve's
        address (linearise_lu's)."""
        n = self.n
        mn, mnn = M * n, M * n * n
        outputs = 4 * mn + 3 * mnn + M * self.r * n
        return ((M, n, self.m, self.r, self.nu, *self._addresses),
                (at, at + 8 * mn, at + 16 * mn, at + 24 * mn, at + 8 * (3 * mn + mnn),
                 at + 8 * (4 * mn + mnn), at + 8 * (4 * mn + 2 * mnn),
                 at + 8 * (4 * mn + 3 * mnn), at + 8 * outputs),
                at + 8 * (outputs + self._work))

    def terms(self, x: np.ndarray, p: np.ndarray, a: np.ndarray | None, k: float
              ) -> tuple[np.ndarray, ...]:
        """(G, b) without ``a``; (G, R, R_x, R_p, (d_r G) p) with it (as
        :func:`model.projector.geodesic_terms` with ``velocity_derivative``)."""
        second = a is not None
        M, n = np.shape(x)
        mn, mnn, r = M * n, M * n * n, self.r
        with self._arena.lock:
            block, at = self._arena.block(M)
            block[:3 * mn].reshape(3, M, n)[...] = (x, p, a if second else p)
            G, bR = at + 24 * mn, at + 8 * (3 * mn + mnn)
            Rx, Rp = at + 8 * (4 * mn + mnn), at + 8 * (4 * mn + 2 * mnn)
            cU = at + 8 * (4 * mn + 3 * mnn)
            self._call(M, n, self.m, r, self.nu, *self._addresses, float(k), int(second), at,
                       at + 8 * mn, at + 16 * mn, G, bR, Rx, Rp, cU,
                       at + 8 * (4 * mn + 3 * mnn + M * r * n))
            out = block[3 * mn:(4 * mn + 3 * mnn + M * r * n) if second else 4 * mn + mnn
                        ].copy()
        return projector_outputs(out, M, n, r, second)


def projector_outputs(out: np.ndarray, M: int, n: int, r: int, second: bool
                      ) -> tuple[np.ndarray, ...]:
    """The projector terms a C driver wrote in one piece, as arrays: (G, b), or with
    ``second`` (G, R, R_x, R_p, (d_r G) p), shapes (M, n, n), (M, n), ..., (M, r, n)."""
    mn, mnn = M * n, M * n * n
    G, bR = out[:mnn].reshape(M, n, n), out[mnn:mnn + mn].reshape(M, n)
    if not second:
        return G, bR
    rest = out[mnn + mn:]
    return (G, bR, rest[:mnn].reshape(M, n, n), rest[mnn:2 * mnn].reshape(M, n, n),
            rest[2 * mnn:].reshape(M, r, n))


def projected_outputs(out: np.ndarray, M: int, n: int, first: bool) -> tuple[np.ndarray, ...]:
    """The projected system a C driver wrote in one piece: (P, P u[, d(P u)/dx])."""
    mn, mnn = M * n, M * n * n
    P, f = out[:mnn].reshape(M, n, n), out[mnn:mnn + mn].reshape(M, n)
    return (P, f, out[mnn + mn:].reshape(M, n, n)) if first else (P, f)


