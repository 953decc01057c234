"""The replay of a system with drift's controls in C (``c/replay.c``): the loop of
:func:`controls.follow.replay` over the knot intervals and substeps, each RK4 stage one call
of a generated velocity table, instead of numpy's fixed cost per stage (four small calls of
the generated drift and frame, 25-35 us each: 0.1-0.7 s of a drift problem's solve, most
of it, issue 34).  The same operations in the same order: the same numbers to rounding.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from motionsketch_cli.native.lib import INT, PTR, library, source
from motionsketch_cli.native.terms import MAX_TABLE

DOUBLE = ctypes.c_double


class NativeReplay:
    """RK4 of xdot = scale (f0(x) + B(x) u) at several levels of substeps
    (:meth:`replay`), from a compiled velocity table."""

    def __init__(self, lib: ctypes.CDLL, n: int, p: int, nu: int, gf: np.ndarray,
                 gB: np.ndarray, scale: float = 1.0) -> None:
        self.lib, self.n, self.p, self.nu, self.scale = lib, n, p, nu, float(scale)
        self._gf = np.ascontiguousarray(gf, dtype=np.int64).reshape(n)
        self._gB = np.ascontiguousarray(gB, dtype=np.int64).reshape(n * p)
        self._call = lib.ms_replay
        self._call.argtypes = [INT] * 5 + [DOUBLE] + [PTR] * 9
        self._call.restype = INT

    def scaled(self, factor: float) -> NativeReplay:
        """The same system with its velocity times ``factor`` (a horizon's)."""
        return NativeReplay(self.lib, self.n, self.p, self.nu, self._gf, self._gB,
                            self.scale * factor)

    def replay(self, h: np.ndarray, U: np.ndarray, S: int, stride: np.ndarray,
               start: np.ndarray) -> tuple[np.ndarray, bool]:
        """(x (L, J + 1, n), whether the finest level stayed finite): :func:`replay`'s loop
        for the knot intervals ``h`` (J,), the controls ``U`` at the stage times
        (2 S J + 1, p), the finest substeps ``S`` and each level's stride (L,)."""
        h = np.ascontiguousarray(h, dtype=float)
        U = np.ascontiguousarray(U, dtype=float).reshape(2 * S * len(h) + 1, self.p)
        stride = np.ascontiguousarray(stride, dtype=np.intc)
        start = np.ascontiguousarray(start, dtype=float)
        J, L, n = len(h), len(stride), self.n
        x = np.empty((L, J + 1, n))
        tab = np.empty(self.nu)
        work = np.empty(L * n + 5 * n)
        finite = self._call(J, n, self.p, L, S, self.scale, h.ctypes.data, U.ctypes.data,
                            stride.ctypes.data, start.ctypes.data, self._gf.ctypes.data,
                            self._gB.ctypes.data, tab.ctypes.data, work.ctypes.data,
                            x.ctypes.data)
        return x, bool(finite)


def velocity_replay(table: str, nu: int, gf: np.ndarray, gB: np.ndarray, n: int, p: int,
                    folder: Path | None) -> NativeReplay | None:
    """The replay of a generated velocity ``table`` (``native_velocity``), or None: a table
    too large, no compiler, a failed build (the numpy path serves)."""
    if len(table) > MAX_TABLE:
        return None
    lib = library(source("header.h") + table + "\n" + source("replay.c"), folder)
    return None if lib is None else NativeReplay(lib, n, p, nu, gf, gB)
