"""A robot's projector-form terms and projected system in C (:mod:`native`'s drivers fed by
the joints' twists instead of a generated table).

Per configuration Pinocchio gives each task frame's placement and LOCAL_WORLD_ALIGNED
Jacobian (:meth:`backends.pinocchio.kinematics.Kinematics.placements`); the C code forms the tasks'
gradients F_c and their first derivatives from the twists (the formulas of
:func:`backends.pinocchio.twists.projected_jet`), and the second derivatives only contracted
along p and P p (those of :class:`backends.pinocchio.twists.ThirdAlong`), then runs the projector
form's per-point sums shared with the symbolic problems (``native/c/projector_core.c``).  On the
Panda's 16 nodes one linearisation took 1.0-1.3 ms in numpy (about 60 array operations for the
jets and as many for the terms); see ``scripts/bench.py`` for what a solve takes now.  The same
numbers as the numpy path to rounding (``tests/test_robots.py``).
"""

from __future__ import annotations

import ctypes
import functools
import threading
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.native.lib import INT, PTR, Arena, library, source
from motionsketch_cli.native.terms import projected_outputs, projector_outputs
from motionsketch_cli.spec.obstacles import BOX_POWER

#: The robot's C sources: the per-point sums shared with the symbolic problems, then its own.
SOURCES = ("header.h", "projector_core.c")
ROBOT_C = Path(__file__).resolve().parent / "robot.c"


class NativeRobot:
    """The projector form's terms (:meth:`terms`, as :class:`native.terms.NativeProjector`'s), the
    projected system (:meth:`projected`) and the obstacle barrier (:meth:`barrier`) of a
    robot's tasks, in C.  The frames' placements of the last configurations asked for are
    kept: the barrier at the points just linearised costs no Pinocchio call."""

    #: Whether it has no fused Chebyshev Newton step (its terms need Pinocchio's placements first).
    fused = False

    def __init__(self, lib: ctypes.CDLL, kinematics: Any, frame_names: tuple[str, ...],
                 groups: list, obstacles: tuple = (), barrier: tuple[float, float] = (0, 0),
                 self_pairs: bool = False) -> None:
        # the tasks' frames first, then the obstacles' others
        self.kinematics = kinematics
        self.frame_names = tuple(dict.fromkeys((*frame_names, *(
            f for o in obstacles for f in o.frames))))
        n = self.n = len(kinematics.joint_names)
        self.active = np.arange(n)
        m = self.m = sum(len(g.which) for g in groups)
        frame, moves = np.zeros(m, dtype=np.int64), np.zeros(m)
        e, axis = np.zeros((m, 3)), np.zeros((m, 3))
        for group in groups:
            frame[group.which] = self.frame_names.index(group.frame)
            moves[group.which], e[group.which], axis[group.which] = (group.moves, group.e,
                                                                     group.axis)
        self._keep = (self.active.astype(np.int64), frame, moves, np.ascontiguousarray(e),
                      np.ascontiguousarray(axis))
        self._addresses = tuple(a.ctypes.data for a in self._keep)
        F = len(self.frame_names)
        size = lib.ms_robot_scratch
        size.argtypes, size.restype = [INT] * 3, ctypes.c_int64
        work = int(size(n, m, F))
        # layout: p, a | G, R (or b), Rx, Rp, (d_r G) p (the outputs, contiguous) | scratch
        self._arena = Arena(lambda M: 2 * M * n + 3 * M * n * n + M * n * n + M * n + work)
        self._call = lib.ms_robot_terms
        self._call.argtypes = [INT] * 4 + [PTR] * 5 + [ctypes.c_double, INT] + [PTR] * 10
        self._call.restype = INT
        # the projected system: u | P, f, f_x (the outputs, contiguous) | scratch
        self._system = Arena(lambda M: M * n + 2 * M * n * n + M * n + work)
        self._projected = lib.ms_robot_projected
        self._projected.argtypes = [INT] * 4 + [PTR] * 5 + [INT] + [PTR] * 7
        self._projected.restype = INT
        # the barrier: per obstacle and frame its kind and parameters; only where the C
        # code knows every shape and there are no self-collision pairs, which it cannot do
        # (else the model's numpy barrier serves, has_barrier False)
        pairs = [(o, f) for o in obstacles for f in o.frames]
        known = all(native_shape(o.shape) for o in obstacles)
        params = np.zeros((len(pairs), 6))
        for row, (o, _) in zip(params, pairs, strict=True):
            shape = o.shape
            if not known:
                break
            if shape.kind == "box":
                row[:3] = (shape.lower + shape.upper) / 2
                row[3:] = 1.0 / ((shape.upper - shape.lower) / 2 + shape.margin)
            else:
                row[:3], row[3] = shape.center, 1.0 / (shape.radius + shape.margin) ** 2
        self.has_barrier = bool(pairs) and barrier[0] > 0 and known and not self_pairs
        self._pairs = (np.array([self.frame_names.index(f) for _, f in pairs], dtype=np.int64),
                       np.array([o.type == "box" for o, _ in pairs], dtype=np.int64), params)
        self._pair_addresses = tuple(a.ctypes.data for a in self._pairs)
        self._barrier_args = (float(barrier[0]), float(barrier[1]), float(BOX_POWER))
        self._beta = Arena(lambda M: M + 2 * M * n + M * n * n + 6 * n + n * n)
        self._barrier = lib.ms_robot_barrier
        self._barrier.argtypes = ([INT] * 3 + [PTR] * 3 + [ctypes.c_double] * 3 + [INT]
                                  + [PTR] * 6)
        self._barrier.restype = INT
        self._last: tuple = (None, None)
        self._last_lock = threading.Lock()

    def _placements(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The frames' placements and Jacobians at x (M, n), kept for the next call."""
        x = np.ascontiguousarray(x, dtype=float)
        key = (x.shape, x.tobytes())
        with self._last_lock:
            if self._last[0] == key:
                return self._last[1]
        H, J = self.kinematics.placements(x, self.frame_names)
        found = np.ascontiguousarray(H), np.ascontiguousarray(J)
        with self._last_lock:
            self._last = (key, found)
        return found

    def barrier(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(beta, dbeta, ddbeta) at x (M, n), as :func:`kinematic.barrier`'s."""
        H, J = self._placements(x)
        M, n = np.shape(x)
        with self._beta.lock:
            block, at = self._beta.block(M)
            db, ddb = at + 8 * M, at + 8 * (M + M * n)
            self._barrier(M, n, len(self._pairs[0]), *self._pair_addresses,
                          *self._barrier_args, len(self.frame_names), H.ctypes.data,
                          J.ctypes.data, at, db, ddb, at + 8 * (M + M * n + M * n * n))
            out = block[:M + M * n + M * n * n].copy()
        return out[:M], out[M:M + M * n].reshape(M, n), out[M + M * n:].reshape(M, n, n)

    def terms(self, x: np.ndarray, p: np.ndarray, a: np.ndarray | None, k: float
              ) -> tuple[np.ndarray, ...]:
        """(G, b) without ``a``; (G, R, R_x, R_p, (d_r G) p) with it."""
        H, J = self._placements(x)
        second = a is not None
        M, n = np.shape(x)
        mn, mnn = M * n, M * n * n
        with self._arena.lock:
            block, at = self._arena.block(M)
            block[:2 * mn].reshape(2, M, n)[...] = (p, a if second else p)
            G, bR = at + 16 * mn, at + 8 * (2 * mn + mnn)
            Rx, Rp, cU = (at + 8 * (3 * mn + mnn), at + 8 * (3 * mn + 2 * mnn),
                          at + 8 * (3 * mn + 3 * mnn))
            self._call(M, n, self.m, len(self.frame_names), *self._addresses, float(k),
                       int(second), H.ctypes.data, J.ctypes.data, at, at + 8 * mn, G, bR, Rx,
                       Rp, cU, at + 8 * (3 * mn + 4 * mnn))
            out = block[2 * mn:(3 * mn + 4 * mnn) if second else 3 * mn + mnn].copy()
        return projector_outputs(out, M, n, n, second)

    def projected(self, x: np.ndarray, u: np.ndarray, first: bool) -> tuple[np.ndarray, ...]:
        """(P, P u) and with ``first`` also d(P u)/dx (:meth:`native.NativeProjector.
        projected`)."""
        H, J = self._placements(x)
        M, n = np.shape(x)
        mn, mnn = M * n, M * n * n
        with self._system.lock:
            block, at = self._system.block(M)
            block[:mn].reshape(M, n)[...] = u
            self._projected(M, n, self.m, len(self.frame_names), *self._addresses,
                            int(first), H.ctypes.data, J.ctypes.data, at, at + 8 * mn,
                            at + 8 * (mn + mnn), at + 8 * (2 * mn + mnn),
                            at + 8 * (2 * mn + 2 * mnn))
            out = block[mn:2 * mn + (2 * mnn if first else mnn)].copy()
        return projected_outputs(out, M, n, first)


def native_shape(shape: Any) -> bool:
    """Whether ``robot.c``'s barrier knows the shape: a sphere, or an axis-aligned box (kind
    0 and 1 of ``ms_robot_barrier``, their Hessians diagonal).  A turned box, a cylinder or a
    capsule is not: a robot with one takes its barrier from numpy (:func:`kinematic.barrier`)
    rather than wrong numbers from C."""
    return shape.kind == "sphere" or (shape.kind == "box" and shape.orientation is None)


@functools.cache
def robot_source() -> str:
    """The C text of a robot's library (no generated table: its data are arguments)."""
    return source(*SOURCES) + ROBOT_C.read_text(encoding="utf-8")


def native_robot(model: Any, folder: Path | None) -> NativeRobot | None:
    """The robot model's native code built in ``folder`` (:func:`native.lib.library`), or
    None (no library, no tasks)."""
    if not model.equations:
        return None
    lib = library(robot_source(), folder)
    return None if lib is None else NativeRobot(
        lib, model.kinematics, model.frame_names, model.task_groups, model.obstacles,
        model.barrier_parameters, model.self_pairs is not None)
