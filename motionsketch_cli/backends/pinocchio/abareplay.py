"""A robot's controls replayed through the articulated-body algorithm (issue 33).

The followed path of torque controls integrates xdot = T (v, aba(q, v, B u)) from the start
(T the horizon, t its fraction): at one point for DOP853's every stage, and by RK4 on the
controls' knots at several levels of substeps (:func:`controls.follow.replay`).  Assembled
from the drift and the frame, each stage costs the mass matrix, its inverse, the drift's
``aba`` and numpy's broadcasting (about 0.1 ms a call: 2.1 s of a two-link pendulum's 6.4 s
solve); here one ``aba`` on the point's own vectors (2 us) and a few small sums.  The same
quantity as :meth:`DynamicsModel.forward`, to rounding (the acceleration is aba's under the
torques B u instead of aba(q, v, 0) + M^-1 B u).

The replay's loop runs in C where native code is allowed and every joint is revolute or
prismatic (``aba.c``: Featherstone's algorithm on the model's joint placements and inertias,
its RK4 loop beside it; the same accelerations as Pinocchio's ``aba`` to rounding, tested):
on PHLAME's five-link chain at 51200 knots (levels 1, 2, 4) 2.65 s, against 9.07 s in
Python's loop (the accelerations alone: 1.3 us a point, Pinocchio's batched ``aba`` 1.2).
Elsewhere Pinocchio's ``aba`` a stage from Python.

:class:`ABAReplay` has the interface of :class:`native.replay.NativeReplay` (``velocity``,
``scaled``, ``replay``), so that :class:`systems.Affine` and :func:`controls.follow.replay`
take it where a symbolic system takes its compiled table.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio.checker import MOTION3_C
from motionsketch_cli.backends.pinocchio.jointtree import joint_numbers
from motionsketch_cli.native.lib import PTR, library, source

ABA_C = Path(__file__).resolve().parent / "aba.c"


@functools.cache
def aba_source() -> str:
    """The C text of the articulated-body library."""
    return (source("header.h") + MOTION3_C.read_text(encoding="utf-8")
            + ABA_C.read_text(encoding="utf-8"))


class _Model(ctypes.Structure):
    """``aba.c``'s aba_model."""

    _fields_ = [("J", ctypes.c_int64), ("parent", PTR), ("kind", PTR), ("axis", PTR),
                ("R", PTR), ("t", PTR), ("I", PTR), ("armature", PTR), ("gravity", PTR)]


def spatial_inertia(mass: float, lever: np.ndarray, rotational: np.ndarray) -> np.ndarray:
    """The 6 x 6 spatial inertia about a body's frame origin, (angular, linear) order:
    [Ic + m [c]x [c]x^T, m [c]x; m [c]x^T, m 1] (the mass m, the centre of mass c and the
    rotational inertia Ic about it)."""
    c = np.asarray(lever, dtype=float)
    cx = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    out = np.zeros((6, 6))
    out[:3, :3] = np.asarray(rotational, dtype=float) + mass * cx @ cx.T
    out[:3, 3:], out[3:, :3], out[3:, 3:] = mass * cx, mass * cx.T, mass * np.eye(3)
    return out


class NativeABA:
    """``aba.c`` for a Pinocchio model whose joints are all revolute or prismatic, one
    degree of freedom each in the order of the configuration (else :meth:`of` gives None)."""

    def __init__(self, lib: ctypes.CDLL, model: Any, numbers: tuple[np.ndarray, ...]) -> None:
        parent, _, kind, axis, R, t = numbers  # :func:`jointtree.joint_numbers`'s
        J = len(parent)
        inertia = np.zeros((J, 6, 6))
        for j in range(1, J):
            body = model.inertias[j]
            inertia[j] = spatial_inertia(float(body.mass), np.asarray(body.lever),
                                         np.asarray(body.inertia))
        armature = np.zeros(J)
        armature[1:] = np.asarray(model.armature, dtype=float)
        self.nv = J - 1
        self._keep = [np.ascontiguousarray(a) for a in (
            parent, kind, axis, R, t, inertia, armature,
            np.asarray(model.gravity.linear, dtype=float))]
        self._model = _Model(J, *(a.ctypes.data for a in self._keep))
        self._scratch = int(lib.ms_aba_scratch(J))  # doubles a call (its own: thread-safe)
        self._aba, self._replay = lib.ms_aba, lib.ms_aba_replay
        self._aba.argtypes = [PTR, ctypes.c_int64, PTR, PTR, PTR, PTR, PTR]
        self._aba.restype = None
        self._replay.argtypes = [PTR, ctypes.c_int64, PTR, PTR, ctypes.c_int64, ctypes.c_int64,
                                 PTR, PTR, ctypes.c_double, PTR, PTR]
        self._replay.restype = ctypes.c_int

    @classmethod
    def of(cls, model: Any, folder: Path | None) -> NativeABA | None:
        """The library for ``model`` built in ``folder`` (:func:`native.lib.library`), or None
        where a joint is of another kind, the configuration is not one value a joint in
        their order, or no compiler builds it."""
        try:
            numbers = joint_numbers(model)
        except ValueError:
            return None
        idx_q = numbers[1]
        J = len(idx_q)
        if (model.nq != J - 1 or model.nv != J - 1
                or not np.array_equal(idx_q[1:], np.arange(J - 1))
                or any(int(model.joints[j].idx_v) != j - 1 for j in range(1, J))):
            return None
        lib = library(aba_source(), folder)
        return None if lib is None else cls(lib, model, numbers)

    def accelerations(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """aba(q, v, tau) at every row of q, v, tau (B, nv)."""
        q, v, tau = (np.ascontiguousarray(a, dtype=float).reshape(-1, self.nv)
                     for a in (q, v, tau))
        out, work = np.empty_like(q), np.empty(self._scratch)
        self._aba(ctypes.addressof(self._model), len(q), q.ctypes.data, v.ctypes.data,
                  tau.ctypes.data, out.ctypes.data, work.ctypes.data)
        return out

    def replay(self, h: np.ndarray, tau: np.ndarray, S: int, stride: np.ndarray,
               start: np.ndarray, scale: float) -> tuple[np.ndarray, bool]:
        """:meth:`ABAReplay.replay`'s loop in C, the torques ``tau`` (2 S J + 1, nv)."""
        h = np.ascontiguousarray(h, dtype=float)
        tau = np.ascontiguousarray(tau, dtype=float)
        stride = np.ascontiguousarray(stride, dtype=np.int64)
        start = np.ascontiguousarray(start, dtype=float)
        x, work = np.empty((len(stride), len(h) + 1, 2 * self.nv)), np.empty(self._scratch)
        finite = self._replay(ctypes.addressof(self._model), len(h), h.ctypes.data,
                              tau.ctypes.data, S, len(stride), stride.ctypes.data,
                              start.ctypes.data, scale, x.ctypes.data, work.ctypes.data)
        return x, bool(finite)


class ABAReplay:
    """xdot = scale (v, aba(q, v, B u)) at a point (:meth:`velocity`) and its RK4 at levels
    of substeps (:meth:`replay`), for a Pinocchio model with the input matrix B (nv, p)."""

    def __init__(self, model: Any, input_matrix: np.ndarray, scale: float = 1.0,
                 native: NativeABA | None = None) -> None:
        import pinocchio as pin

        self.model, self.data = model, model.createData()
        self.B = np.asarray(input_matrix, dtype=float)
        self.nv = int(model.nv)
        self.n, self.p, self.scale = 2 * self.nv, self.B.shape[1], float(scale)
        self._aba = pin.aba
        self.native = native  # the loop in C (:class:`NativeABA`), or None

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """xdot at one point x (n,) under the controls u (p,)."""
        x = np.asarray(x, dtype=float)
        nv = self.nv
        acc = self._aba(self.model, self.data, x[:nv], x[nv:], self.B @ np.asarray(u, float))
        return self.scale * np.concatenate([x[nv:], acc])

    def scaled(self, factor: float) -> ABAReplay:
        """The same system with its velocity times ``factor`` (a horizon's)."""
        replay = ABAReplay.__new__(ABAReplay)
        replay.__dict__.update(self.__dict__, scale=self.scale * factor)
        replay.data = self.model.createData()
        return replay

    def replay(self, h: np.ndarray, U: np.ndarray, S: int, stride: np.ndarray,
               start: np.ndarray) -> tuple[np.ndarray, bool]:
        """(x (L, J + 1, n), whether the finest level stayed finite): RK4 over the knot
        intervals ``h`` (J,) with the controls ``U`` at the stage times (2 S J + 1, p) --
        level l steps ``stride[l]`` finest substeps (of h_j / S) at a time, its stages at
        U[o], U[o + stride], U[o + 2 stride] --, as :func:`controls.follow.replay`'s loop."""
        h = np.asarray(h, dtype=float)
        tau = np.asarray(U, dtype=float).reshape(2 * S * len(h) + 1, self.p) @ self.B.T
        if self.native is not None:
            return self.native.replay(h, tau, S, stride, start, self.scale)
        J, nv, L = len(h), self.nv, len(stride)
        x = np.full((L, J + 1, self.n), np.nan)
        x[:, 0] = start
        aba, model, data, c = self._aba, self.model, self.data, self.scale
        finite = True
        with np.errstate(all="ignore"):
            for level, w in enumerate(int(s) for s in stride):
                q, v = x[level, 0, :nv].copy(), x[level, 0, nv:].copy()
                for j in range(J):
                    H = c * h[j] / S * w  # the step in t, the horizon's factor in it
                    for o in range(2 * S * j, 2 * S * (j + 1), 2 * w):
                        a1 = aba(model, data, q, v, tau[o])
                        q2, v2 = q + 0.5 * H * v, v + 0.5 * H * a1
                        a2 = aba(model, data, q2, v2, tau[o + w])
                        q3, v3 = q + 0.5 * H * v2, v + 0.5 * H * a2
                        a3 = aba(model, data, q3, v3, tau[o + w])
                        q4, v4 = q + H * v3, v + H * a3
                        a4 = aba(model, data, q4, v4, tau[o + 2 * w])
                        q = q + H / 6 * (v + 2 * v2 + 2 * v3 + v4)
                        v = v + H / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
                    x[level, j + 1, :nv], x[level, j + 1, nv:] = q, v
                    if not (np.isfinite(q).all() and np.isfinite(v).all()):
                        if level == L - 1:  # the finest: nothing more to learn, as there
                            finite = False
                            x[:, j + 2:] = np.nan
                        break  # the rest of this level stays NaN
        return x, finite
