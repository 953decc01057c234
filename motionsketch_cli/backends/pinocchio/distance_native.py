"""The exact-distance barrier of a robot among world shapes (``metric.barrier.form:
distance``) in C (``distance_native.c``): the numbers of :func:`distance_barrier.
distance_barrier`, with the numpy function serving where no compiler is found.

beta(q) = 1 + sum_(o, f) c / g_o(p_f(q))^p + sum_(a, b) c / g_ab(q)^p, g_o the shape's
barrier function by exact distance (:mod:`spec.distance`), g_ab = s |p_a - p_b|^2 - 1 a self
pair's (:func:`selfcollision.pair_barrier`), and its first and second derivatives in the
joints by the chain rule through the frames' point Jacobians and second derivatives
(:mod:`pointjets`),

    dbeta = sum_f J_f^T phi'_f,
    ddbeta = sum_f (J_f^T phi''_f J_f + phi'_f . H_f) + sum_(a, b) (4 s^2 w2 u u^T
             + 2 s w1 dJ^T dJ),

phi'_f, phi''_f the terms' first and second derivatives in the frame's position summed per
frame (:mod:`distance_barrier`), dJ = J_a - J_b, u = dJ^T (p_a - p_b), w1 = -p c / g^(p+1),
w2 = p (p + 1) c / g^(p+2).  The C code does its own forward kinematics from the reduced
model's numbers (:func:`checker.joint_numbers`, ``checker.c``'s), J_f,i = w_i x (p_f - o_i)
for a revolute joint i (w_i for a prismatic one) and H_f[i, k] = w_i x J_f,k for i a
revolute joint that moves k: no Pinocchio call.  ``value`` gives beta alone (a line
search's), without the jets.  NaN where a frame is inside a shape or a pair inside its
reach (g <= 0), or q is not finite.

The self pairs' second derivatives are summed per group of pairs (the pairs of two joints)
through their moments rather than pair by pair (``distance_native.c``'s header).  On the
Panda with VAMP's 59 spheres, 366 self pairs and an MBM scene (box_panda 0001: 7 shapes kept
from the spheres by radius, 413 terms), a shared 2-core VM: 100 configurations in 4.1 ms
against 79 ms in numpy (19x), 64 in 2.7 ms against 56 ms (21x); ``value`` 0.95 ms for 100
(80x).
"""

from __future__ import annotations

import ctypes
import functools
import math
import threading
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio import reach as cutoff
from motionsketch_cli.backends.pinocchio.checker import (
    BOX,
    CAPSULE,
    CYLINDER,
    MOTION3_C,
    PLACEMENTS_C,
    SPHERE,
    TURNED_BOX,
)
from motionsketch_cli.backends.pinocchio.distance_barrier import distance_barrier
from motionsketch_cli.backends.pinocchio.jointtree import joint_numbers
from motionsketch_cli.backends.pinocchio.meshdistance import MeshEntry, split_meshes
from motionsketch_cli.backends.pinocchio.selfcollision import SelfPairs
from motionsketch_cli.native.lib import PTR, library, source
from motionsketch_cli.native.split import split
from motionsketch_cli.spec.distance import batches
from motionsketch_cli.spec.obstacles import FrameObstacle
from motionsketch_cli.threads import native_threads

DISTANCE_C = Path(__file__).resolve().parent / "distance_native.c"
MESH_C = Path(__file__).resolve().parent / "meshdistance.c"
#: ``distance_native.c``'s kind of a triangle mesh (:mod:`meshdistance`).
MESH = 5
#: The most joint coordinates the C code takes (its per-pair scratch).
MAX_COORDINATES = 64
#: The integer powers p computed by products (else ``pow``).
INTEGER_POWERS = range(1, 17)
#: A call with at least this many points is split among :func:`threads.native_threads`
#: threads (250 points of a MotionBenchMaker scene: 13.5 -> 7.6 ms on 2 cores, the same
#: numbers to the bit).
SPLIT = 64


#: The numbers per shape in ``distance_native.c``'s ``param``.
NUMBERS = 17


@functools.cache
def distance_source() -> str:
    """The C text of the distance barrier's library."""
    return (source("header.h") + MOTION3_C.read_text(encoding="utf-8")
            + PLACEMENTS_C.read_text(encoding="utf-8")
            + MESH_C.read_text(encoding="utf-8") + DISTANCE_C.read_text(encoding="utf-8"))


def distance_shapes(shapes: list[Any]) -> list[tuple[int, np.ndarray]]:
    """(kind, the :data:`NUMBERS` numbers of ``distance_native.c``) of each world shape, as
    :func:`spec.distance.batches` gives them to numpy, gathered by kind in one call (a box's
    and a cylinder's margin last, subtracted from their distance).  Raises ValueError for a
    shape not in 3 coordinates."""
    out: list[tuple[int, np.ndarray]] = [(0, np.zeros(0))] * len(shapes)
    for b in batches([(shape, j) for j, shape in enumerate(shapes)]):
        if b.middle.shape[1:] != (3,):
            raise ValueError(f"the distance barrier in C knows no {b.kind} in "
                             f"{b.middle.shape[-1]} coordinates")
        w = np.zeros((len(b.frame), NUMBERS))
        if b.margin is not None:
            w[:, 16] = b.margin
        w[:, :3] = b.middle
        if b.kind == "sphere":
            w[:, 3] = b.radial**2
            kinds = np.full(len(w), SPHERE)
        elif b.kind == "box":
            w[:, 3:12], w[:, 12:15], w[:, 15] = b.rotation.reshape(-1, 9), b.half, b.ell
            kinds = np.array([BOX if shapes[j].rotation is None else TURNED_BOX
                              for j in b.frame])
        else:
            w[:, 3:6], w[:, 8] = b.axis, b.ell
            if b.kind == "cylinder":
                w[:, 6], w[:, 7] = b.radial, b.axial
                kinds = np.full(len(w), CYLINDER)
            else:
                w[:, 6], w[:, 7] = b.half, b.radial
                kinds = np.full(len(w), CAPSULE)
        for j, kind, numbers in zip(b.frame.tolist(), kinds.tolist(), w, strict=True):
            out[j] = (int(kind), numbers)
    return out


def mesh_shape(entry: MeshEntry, offset: int) -> tuple[int, np.ndarray]:
    """(:data:`MESH`, the numbers of ``distance_native.c``) of a mesh's entry whose table
    starts at ``offset`` in the meshes' array."""
    table = entry.table
    w = np.zeros(NUMBERS)
    w[:3], w[3:8] = table.centre, (offset, table.leaves, len(table.triangles), table.closed,
                                   table.radius)
    w[15], w[16] = entry.length, entry.margin
    return MESH, w


def reach_numbers(kind: int, w: np.ndarray) -> tuple[float, float]:
    """(l, the radius of a ball about w[:3] holding the shape grown by its margin) of a shape
    of :func:`distance_shapes`' numbers: a term's length (:mod:`reach`) and its bound."""
    if kind == SPHERE:
        return math.sqrt(w[3]), math.sqrt(w[3])
    if kind in (BOX, TURNED_BOX):
        return float(w[15]), float(np.linalg.norm(w[12:15])) + float(w[16])
    if kind == CYLINDER:
        return float(w[8]), math.hypot(w[6], w[7]) + float(w[16])
    if kind == MESH:
        return float(w[15]), float(w[7]) + float(w[16])
    return float(w[8]), float(w[6] + w[7]) + float(w[16])


def distance_numbers(obstacles: tuple[FrameObstacle, ...], c: float, power: float,
                     kinematics: Any, pairs: SelfPairs | None, reach: float | None = None,
                     meshes: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(I, D), the int64 and double arrays of ``distance_native.c``'s header: the reduced
    model's joints and what moves each, the frames (those of :func:`distance_barrier`, in
    its order), the terms per frame, the shapes, the pairs with their joints' columns, the
    terms' cuts and the shapes' bounds of a ``reach`` (:mod:`reach`; inf without one), the
    meshes' tables (with ``meshes``, each mesh in its cover's stead: :mod:`meshdistance`).
    Raises ValueError for a joint, a frame or a shape the C code does not know."""
    obstacles, entries = split_meshes(obstacles, meshes)
    model = kinematics.model
    parent, idx_q, kind, axis, R, t = joint_numbers(model)
    n, J = int(model.nq), len(parent)
    if n > MAX_COORDINATES:
        raise ValueError(f"the distance barrier in C takes at most {MAX_COORDINATES} joints")
    frames = tuple(dict.fromkeys((*(f for o in (*obstacles, *entries) for f in o.frames),
                                  *(pairs.frames if pairs is not None else ()))))
    ids = kinematics.frame_ids(frames)
    if any(i >= model.nframes for i in ids):
        raise ValueError("a frame the barrier is asked for is not in the model")
    joint = np.array([int(model.frames[i].parentJoint) for i in ids], dtype=np.int64)
    local = np.array([model.frames[i].placement.translation for i in ids]).reshape(-1, 3)
    at = {name: k for k, name in enumerate(frames)}
    support = []  # per joint: the joints that move it, root first
    for j in range(J):
        path, i = [], j
        while i > 0:
            path.append(i)
            i = int(parent[i])
        columns = [int(idx_q[i]) for i in path[::-1]]
        if columns != sorted(set(columns)):
            raise ValueError("the C code takes the coordinates increasing along a chain")
        support.append(path[::-1])
    sstart = np.cumsum([0, *map(len, support)])
    numbers = distance_shapes([o.shape for o in obstacles])
    tables: dict[int, tuple[int, np.ndarray]] = {}  # per mesh: its offset, its table
    for entry in entries:
        if id(entry.mesh) not in tables:
            flat = entry.table.flat()
            tables[id(entry.mesh)] = (sum(len(t) for _, t in tables.values()), flat)
        numbers.append(mesh_shape(entry, tables[id(entry.mesh)][0]))
    kept = (*obstacles, *entries)
    entries = sorted((at[f], s) for s, o in enumerate(kept) for f in o.frames)
    fstart = np.searchsorted([f for f, _ in entries], np.arange(len(frames) + 1))
    if pairs is not None:
        index = np.array([at[f] for f in pairs.frames], dtype=np.int64).reshape(-1)
        a, b = index[pairs.a], index[pairs.b]
        ell = np.asarray(pairs.reach, dtype=float).reshape(-1)
        s = 1.0 / ell**2  # selfcollision.pair_barrier's
    else:
        a, b, s, ell = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    # the pairs by their frames' joints, and per group the joints of one frame alone
    groups: dict[tuple[int, int], list[int]] = {}
    for k, (fa, fb) in enumerate(zip(a.tolist(), b.tolist(), strict=True)):
        groups.setdefault((int(joint[fa]), int(joint[fb])), []).append(k)
    order = np.array([k for ks in groups.values() for k in ks], dtype=np.int64)
    a, b, s, ell = a[order], b[order], s[order], ell[order]
    pstart = np.cumsum([0, *map(len, groups.values())])
    exclusive = []  # per group: (coordinate, joint, 0 for a's, 1 for b's)
    for ja, jb in groups:
        sa, sb = set(support[ja]), set(support[jb])
        exclusive.append(sorted([(int(idx_q[i]), i, 0) for i in sa - sb]
                                + [(int(idx_q[i]), i, 1) for i in sb - sa]))
    xstart = np.cumsum([0, *map(len, exclusive)])
    xs = [x for e in exclusive for x in e]
    ipow = int(power) if float(power) in INTEGER_POWERS else 0
    sizes = [n, J, len(frames), len(numbers), len(entries), len(a), len(groups), len(xs),
             ipow]
    ints = [sizes, parent, idx_q, kind, joint, sstart, [i for p in support for i in p],
            fstart, [e for _, e in entries], [k for k, _ in numbers], a, b, pstart,
            [ja for ja, _ in groups], [jb for _, jb in groups], xstart, [j for _, j, _ in xs],
            [side for *_, side in xs]]
    lengths = np.array([reach_numbers(k, w) for k, w in numbers]).reshape(-1, 2)
    bound = (np.full(len(numbers), np.inf) if reach is None
             else (lengths[:, 1] + reach) ** 2)
    reals = [axis, R, t, local, [w for _, w in numbers], s,
             [float(c), float(power), 0.0 if reach is None else float(reach)],
             cutoff.cut(lengths[:, 0], reach), cutoff.cut(ell, reach), bound,
             *(t for _, t in tables.values())]
    return (np.concatenate([np.asarray(v, dtype=np.int64).ravel() for v in ints]),
            np.concatenate([np.asarray(v, dtype=float).ravel() for v in reals]))


class NativeDistanceBarrier:
    """x (..., n) -> (beta, dbeta, ddbeta) of the exact-distance barrier (see the module
    docstring), the numbers of :func:`distance_barrier.distance_barrier` built from the same
    inputs; :meth:`value` gives beta alone.

    Parameters
    ----------
    obstacles : tuple of FrameObstacle
        The world's shapes, each kept from some of the model's frames.
    c, power : float
        The barrier's strength and power (``metric.barrier``).
    kinematics : backends.pinocchio.kinematics.Kinematics
        The reduced model (its joints revolute or prismatic).
    pairs : SelfPairs or None
        The self-collision pairs kept apart.
    folder : Path or None
        Where the library is built (:func:`native.lib.library`; None: a temporary folder).
    native : bool
        Whether to use the C code (False: the numpy function; also where no compiler is
        found, or the model has a joint or a shape the C code does not know).
    reach : float or None
        The barrier's reach (``metric.barrier.reach``, :mod:`reach`), or None.
    meshes : bool
        Whether a mesh enters by its distance (:mod:`meshdistance`; the distance form's),
        else by its cover's spheres.
    """

    def __init__(self, obstacles: tuple[FrameObstacle, ...], c: float, power: float,
                 kinematics: Any, pairs: SelfPairs | None = None, folder: Path | None = None,
                 native: bool = True, reach: float | None = None, meshes: bool = True
                 ) -> None:
        self.obstacles = tuple(obstacles)
        self.pairs = pairs if pairs is not None and len(pairs) else None
        self.n = int(kinematics.model.nq)
        self._inputs = (c, power, kinematics, reach, meshes)
        self._lib = None
        if native:
            try:
                self._numbers = distance_numbers(self.obstacles, c, power, kinematics,
                                                 self.pairs, reach, meshes)
            except ValueError:
                self._numbers = None
            if self._numbers is not None:
                self._lib = library(distance_source(), folder)
        if self._lib is not None:
            self._bind(self._lib)

    def _bind(self, lib: ctypes.CDLL) -> None:
        I, D = self._numbers
        scratch = lib.ms_distance_scratch
        scratch.argtypes, scratch.restype = [PTR], ctypes.c_int64
        self._jets = lib.ms_distance_jets
        self._jets.argtypes = [PTR, PTR, ctypes.c_int64] + [PTR] * 5
        self._jets.restype = ctypes.c_int
        self._values = lib.ms_distance_values
        self._values.argtypes = [PTR, PTR, ctypes.c_int64, PTR, PTR, PTR]
        self._values.restype = ctypes.c_int
        # the scratch allocated once per thread a call is split among and its address taken
        # once, under a lock: one call at a time per object (a model may serve several)
        size = max(int(scratch(I.ctypes.data)), 1)
        self._works = [np.empty(size) for _ in range(native_threads())]
        self._at = (I.ctypes.data, D.ctypes.data)
        self._work_at = [work.ctypes.data for work in self._works]
        self._lock = threading.Lock()

    @functools.cached_property
    def _numpy(self) -> Any:
        """The numpy function of the same numbers, built where it serves (its shapes' batches
        and point jets: 10 ms on a MotionBenchMaker bookshelf)."""
        c, power, kinematics, reach, meshes = self._inputs
        return distance_barrier(self.obstacles, c, power, kinematics, self.pairs, reach,
                                meshes)

    @property
    def native(self) -> bool:
        """Whether the C library serves (False: the numpy function)."""
        return self._lib is not None

    def _batch(self, x: np.ndarray) -> tuple[tuple[int, ...], np.ndarray]:
        x = np.asarray(x, dtype=float)
        if x.ndim < 1 or x.shape[-1] != self.n:
            raise ValueError(f"`x` must have shape (..., {self.n}), got {x.shape}")
        return x.shape[:-1], np.ascontiguousarray(x.reshape(-1, self.n))

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(beta (...), dbeta (..., n), ddbeta (..., n, n)) at joint values x (..., n)."""
        if not self.native:
            return self._numpy(x)
        batch, X = self._batch(x)
        n, B = self.n, len(X)
        beta, db, ddb = np.empty(B), np.empty((B, n)), np.empty((B, n, n))

        def part(lo: int, hi: int, work: int) -> None:
            self._jets(*self._at, hi - lo, X[lo:].ctypes.data, beta[lo:].ctypes.data,
                       db[lo:].ctypes.data, ddb[lo:].ctypes.data, work)

        with self._lock:
            split(B, self._work_at, part, SPLIT)
        return beta.reshape(batch), db.reshape(batch + (n,)), ddb.reshape(batch + (n, n))

    def value(self, x: np.ndarray) -> np.ndarray:
        """beta (...) alone at joint values x (..., n): no derivatives (a line search's)."""
        if not self.native:
            return self._numpy(x)[0]
        batch, X = self._batch(x)
        beta = np.empty(len(X))

        def part(lo: int, hi: int, work: int) -> None:
            self._values(*self._at, hi - lo, X[lo:].ctypes.data, beta[lo:].ctypes.data, work)

        with self._lock:
            split(len(X), self._work_at, part, SPLIT)
        return beta.reshape(batch)
