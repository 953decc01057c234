"""The Chebyshev grid's dense Jacobian assembled in C (``c/chebyshev.c``), handed the grid's
differentiation matrices: it knows no grid, no model and no cache."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from motionsketch_cli.native.lib import INT, PTR, build_in_background, library, source


class ChebyshevJacobian:
    """The Chebyshev grid's dense Jacobian assembled in C (one call instead of the stacked
    product, the diagonal's gather and their temporaries:
    :meth:`discretise.chebyshev.ChebyshevGrid.factorise`), in column-major order, so that
    LAPACK factorises it in place; from the M interior blocks ``D``, ``D2`` of the
    differentiation matrices, and with ``rows`` (their interior rows whole, stacked: shape
    (2M, M + 2)) the fused calls' v_t and v_tt of a curve (``chebyshev_nodes``)."""

    def __init__(self, lib: ctypes.CDLL, D: np.ndarray, D2: np.ndarray, rows: np.ndarray
                 ) -> None:
        self.M = len(D)
        self._D, self._D2 = np.ascontiguousarray(D), np.ascontiguousarray(D2)
        self._rows = np.ascontiguousarray(rows)
        self.addresses = (self._D.ctypes.data, self._D2.ctypes.data)
        self.rows = self._rows.ctypes.data
        self._call = lib.ms_chebyshev_jacobian
        self._call.argtypes = [INT] * 2 + [PTR] * 5 + [ctypes.c_double, PTR]
        self._call.restype = INT

    def __call__(self, Rx: np.ndarray, Rp: np.ndarray, G: np.ndarray, shift: float
                 ) -> np.ndarray:
        M, n = self.M, Rx.shape[-1]
        blocks = np.empty((3, M, n, n))  # one copy in, one address taken
        blocks[0], blocks[1], blocks[2] = Rx, Rp, G
        at = blocks.ctypes.data
        J = np.empty((M * n, M * n), order="F")
        self._call(M, n, *self.addresses, at, at + 8 * M * n * n, at + 16 * M * n * n,
                   float(shift), J.ctypes.data)
        return J


class ChebyshevNodes:
    """What a fused call needs of a Chebyshev grid
    (:meth:`native.terms.NativeTerms.linearise_lu`): its node count's :class:`ChebyshevJacobian`
    (with the rows of D and D^2) and its ends (the start and the goal, contiguous) at an
    address."""

    def __init__(self, jacobian: ChebyshevJacobian, start: np.ndarray, goal: np.ndarray
                 ) -> None:
        self.jacobian = jacobian
        self._ends = np.concatenate((start, goal), dtype=float)
        self.ends = self._ends.ctypes.data


def build_jacobian_in_background(folder: Path | None) -> None:
    """:func:`chebyshev_jacobian`'s library started in the background
    (:func:`lib.build_in_background`)."""
    build_in_background(source("chebyshev.c"), folder)


def chebyshev_jacobian(D: np.ndarray, D2: np.ndarray, rows: np.ndarray, folder: Path | None
                       ) -> ChebyshevJacobian | None:
    """The C assembly of a Chebyshev grid's Jacobian from its interior differentiation
    matrices ``D``, ``D2`` (and ``rows``: their interior rows whole, stacked), built in
    ``folder`` (:func:`lib.library`), or None (no compiler, a failed build)."""
    lib = library(source("chebyshev.c"), folder)
    return None if lib is None else ChebyshevJacobian(lib, D, D2, rows)
