"""A control system's velocity and the replay of its controls in C (``c/replay.c``), from a
generated velocity table (f0 and the fields B): the loop of :func:`controls.follow.replay`
over the knot intervals and substeps, each RK4 stage one call of the table, instead of
numpy's fixed cost per stage (four small calls of the generated drift and frame, 25-35 us
each: 0.1-0.7 s of a drift problem's solve, most of it, issue 34), and the velocity at one
point (every stage of a followed path's DOP853).  The same operations in the same order:
the same numbers to rounding.
"""

from __future__ import annotations

import ctypes
import threading
from pathlib import Path

import numpy as np

from motionsketch_cli.native.lib import INT, PTR
from motionsketch_cli.native.terms import table_library

DOUBLE = ctypes.c_double


class NativeReplay:
    """xdot = scale (f0(x) + B(x) u) at a point (:meth:`velocity`) and its RK4 at several
    levels of substeps (:meth:`replay`), from a compiled velocity table (f0 = 0 without
    drift)."""

    def __init__(self, lib: ctypes.CDLL, n: int, p: int, nu: int, gf: np.ndarray,
                 gB: np.ndarray, scale: float = 1.0) -> None:
        self.lib, self.n, self.p, self.nu, self.scale = lib, n, p, nu, float(scale)
        self._gf = np.ascontiguousarray(gf, dtype=np.int64).reshape(n)
        self._gB = np.ascontiguousarray(gB, dtype=np.int64).reshape(n * p)
        self._call = lib.ms_replay
        self._call.argtypes = [INT] * 5 + [DOUBLE] + [PTR] * 9
        self._call.restype = INT
        self._at = lib.ms_velocity_at
        self._at.argtypes = [INT, INT, DOUBLE] + [PTR] * 6
        self._at.restype = None
        self._x, self._u, self._out = np.empty(n), np.empty(p), np.empty(n)
        self._tab = np.empty(nu)
        self._points = tuple(a.ctypes.data for a in (self._x, self._u, self._gf, self._gB,
                                                     self._tab, self._out))
        self._lock = threading.Lock()  # (the C call releases the GIL: one point at a time)

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """xdot = scale (f0(x) + B(x) u) at one point x (n,), u (p,): one C call where the
        generated numpy code makes two of the drift and the frame (25-35 us); the point's
        buffers made once (their addresses too: numpy's ``ctypes`` is 1 us an access)."""
        with self._lock:
            self._x[:] = x
            self._u[:] = u
            self._at(self.n, self.p, self.scale, *self._points)
            return self._out.copy()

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


#: The driver of a velocity table's library (after the header and the table).
DRIVER = ("replay.c",)


def velocity_replay(table: str, nu: int, gf: np.ndarray, gB: np.ndarray, n: int, p: int,
                    folder: Path | None) -> NativeReplay | None:
    """The velocity and replay of a generated velocity ``table`` (``native_velocity``), or
    None (:func:`native.terms.table_library`: the numpy path serves)."""
    lib = table_library(table, DRIVER, folder)
    return None if lib is None else NativeReplay(lib, n, p, nu, gf, gB)
