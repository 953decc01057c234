"""A fast collision check of a robot's configurations, for a sampling planner's validity
checker (OMPL's RRT-Connect calls it once per edge): the robot's frames (its collision
spheres' centres) against the world's shapes and its sphere pairs against each other, in C
(``checker.c``) with a numpy path that gives the same numbers where no compiler is found.

The clearance of a configuration q is

    c(q) = min( min_{o, f in o} d_o(p_f(q)),  min_{(a, b)} |p_a(q) - p_b(q)| - r_a - r_b ),

d_o the exact signed distance to obstacle o's shape inflated by its margin
(:meth:`spec.obstacles.Obstacle.distance`: a body obstacle's margin already holds its
spheres' radius, :func:`collision.body_obstacles`), p_f the frames' world positions and the
pairs those of :class:`selfcollision.SelfPairs`; +inf where there is nothing to check, NaN
where q is not finite.  A configuration is valid where c(q) > margin.

The C code does its own forward kinematics from the reduced model's numbers (the joints'
placements, types and axes: revolute and prismatic, aligned or not), so a check costs no
Pinocchio call, and skips the groups of distances (a shape and the spheres of one joint, the
pairs of two joints) whose lower bound cannot change the answer (``checker.c``'s header).
On the Panda with its 59 spheres, 378 self pairs and 20 world shapes kept from its body
(``scripts/bench_checker.py``, a shared 2-core VM): 1.7 us a configuration for ``valid``,
3.3 us for the exact ``clearance``, 2 us a sample for ``motion`` (one call per segment),
against 240-340 us in numpy.  Joint limits are not checked (the planner samples within
them).
"""

from __future__ import annotations

import ctypes
import functools
import math
import threading
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio.jointtree import joint_numbers
from motionsketch_cli.native.lib import PTR, library, source
from motionsketch_cli.native.split import split
from motionsketch_cli.spec.obstacles import FrameObstacle, min_clearance
from motionsketch_cli.threads import native_threads

CHECKER_C = Path(__file__).resolve().parent / "checker.c"
#: The joints' placements in C, shared with the distance barrier's (``distance_native.c``).
PLACEMENTS_C = Path(__file__).resolve().parent / "placements.c"
#: Its 3 x 3 products, shared with the articulated-body algorithm's (``aba.c``).
MOTION3_C = Path(__file__).resolve().parent / "motion3.c"
#: The most intervals a motion is cut into (2^30; ``checker.c``'s MOTION_SAMPLES).
MOTION_SAMPLES = 2**30
#: The largest batch copied through the checker's own memory (no array allocated).
SMALL = 64
#: A batch of at least this many configurations is split among the native threads
#: (:mod:`native.split`; a dense path's 4000 on a bookshelf: 6.5 -> 4 ms on 2 cores).
SPLIT = 512
#: The shapes' kinds in ``checker.c``, and kappa: the shape grown by m lies within kappa m of
#: it (every shape is grown by the ball of radius m: its distance less m, rounded edges).
SPHERE, BOX, TURNED_BOX, CYLINDER, CAPSULE = range(5)
KAPPA = (1.0, 1.0, 1.0, 1.0, 1.0)


@functools.cache
def checker_source() -> str:
    """The C text of the checker's library."""
    return (source("header.h") + MOTION3_C.read_text(encoding="utf-8")
            + PLACEMENTS_C.read_text(encoding="utf-8")
            + CHECKER_C.read_text(encoding="utf-8"))


def motion_samples(a: np.ndarray, b: np.ndarray, step: float) -> int:
    """M, the number of intervals of a motion's samples: max(1, ceil(|b - a|_2 / step)), the
    samples a + (i / M) (b - a), i = 0 .. M, at most ``step`` apart in the 2-norm (and so in
    the max-norm); the sum of squares in C's order.  Raises ValueError beyond
    :data:`MOTION_SAMPLES` (a step far too small for the segment)."""
    d2 = 0.0
    for delta in (np.asarray(b, dtype=float) - np.asarray(a, dtype=float)).tolist():
        d2 += delta * delta
    pieces = math.sqrt(d2) / step
    if not math.isfinite(pieces):
        raise ValueError("a motion's ends must be finite")
    count = math.ceil(pieces)
    if count > MOTION_SAMPLES:
        raise ValueError(f"`step` {step:g} cuts the segment into {count} pieces; at most "
                         f"{MOTION_SAMPLES}: take a larger step")
    return max(count, 1)


def motion_order(M: int) -> np.ndarray:
    """The order in which a motion's samples 0 .. M are checked (``checker.c``): the ends,
    then bisection: with P the least power of two >= M, j in van der Corput's order of
    1 .. P - 1 (P/2; P/4, 3P/4; P/8, ...), the sample i = round(j M / P) (half up) at its
    least j: the middle first, then the quarters, ... (a collision is found after a few
    checks, not M / 2), each sample once."""
    P = 1
    while P < M:
        P *= 2
    j = [k for h in (P >> e for e in range(1, P.bit_length())) for k in range(h, P, 2 * h)]
    j = np.array(j, dtype=np.int64)
    i = (2 * j * M + P) // (2 * P)
    first = (2 * (j - 1) * M + P) // (2 * P) != i
    return np.concatenate([[0, M], i[first]]).astype(np.int64)


def shape_numbers(shape: Any) -> tuple[int, np.ndarray]:
    """(kind, the 16 numbers of ``checker.c``) of a world shape, not inflated (its margin
    goes with each of its frames).  Raises ValueError for a shape the C code does not know
    (not in 3 coordinates, or of another kind)."""
    w = np.zeros(16)
    kind = shape.kind
    if kind == "sphere" and len(shape.center) == 3:
        w[:3], w[3] = shape.center, shape.radius
        return SPHERE, w
    if kind == "box" and len(shape.lower) == 3:
        if shape.rotation is None:
            w[:3], w[3:6] = shape.lower, shape.upper
            return BOX, w
        w[:3], w[3:12] = (shape.lower + shape.upper) / 2, np.ravel(shape.rotation)
        w[12:15] = (shape.upper - shape.lower) / 2
        return TURNED_BOX, w
    if kind == "cylinder":
        w[:3], w[3:6], w[6], w[7] = shape.center, shape.axis, shape.radius, shape.length / 2
        return CYLINDER, w
    if kind == "capsule" and len(shape.a) == 3:
        w[:3], w[3:6], w[6], w[7] = shape.middle, shape.axis, shape.half, shape.radius
        return CAPSULE, w
    raise ValueError(f"the checker knows no {kind} in {len(shape.coords)} coordinates")


def shape_ball(kind: int, w: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre, radius) of a ball holding the shape of ``kind`` and numbers ``w`` (not
    inflated): a group's first bound."""
    if kind == SPHERE:
        return w[:3], float(w[3])
    if kind == BOX:
        return (w[:3] + w[3:6]) / 2, float(np.linalg.norm(w[3:6] - w[:3])) / 2
    if kind == TURNED_BOX:
        return w[:3], float(np.linalg.norm(w[12:15]))
    if kind == CYLINDER:
        return w[:3], float(np.hypot(w[6], w[7]))
    return w[:3], float(w[6] + w[7])


def joint_centres(J: int, joint: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Per joint the middle of its frames' bounding box (local coordinates; 0 without one),
    (J, 3): the groups' bounds are taken at these points."""
    centres = np.zeros((J, 3))
    for j in np.unique(joint):
        points = local[joint == j]
        centres[j] = (points.min(axis=0) + points.max(axis=0)) / 2
    return centres


def world_groups(obstacles: tuple[FrameObstacle, ...], at: dict[str, int],
                 joint: np.ndarray, local: np.ndarray, centres: np.ndarray
                 ) -> tuple[list, ...]:
    """The world part of the header: the distinct shapes (obstacles that differ in their
    margin alone are one shape: a body's per radius) with their bounding balls, their
    entries (frame, margin) grouped by shape and joint, each group's reach
    (``checker.c``), and each entry's owner (the obstacle's index, the frame)."""
    shapes: dict[tuple, int] = {}
    kinds, params, balls = [], [], []
    groups: dict[tuple[int, int], int] = {}  # (shape, joint) -> its group, in order found
    group, frame, margin, owner = [], [], [], []  # per entry, in the order found
    for index, o in enumerate(obstacles):
        kind, w = shape_numbers(o.shape)
        s = shapes.setdefault((kind, tuple(w.tolist())), len(shapes))
        if s == len(kinds):
            kinds.append(kind)
            params.append(w)
            balls.append(shape_ball(kind, w))
        for f in o.frames:
            k = at[f]
            group.append(groups.setdefault((s, int(joint[k])), len(groups)))
            frame.append(k)
            margin.append(float(o.margin))
            owner.append((index, f))
    # the entries grouped by shape and joint, each group's in the order found
    order = np.argsort(np.asarray(group, dtype=np.int64), kind="stable")
    f = np.asarray(frame, dtype=np.int64)[order]
    m = np.asarray(margin, dtype=float)[order]
    owner = [owner[i] for i in order.tolist()]
    shape = [s for s, _ in groups]
    gjoint = [j for _, j in groups]
    counts = np.bincount(np.asarray(group, dtype=np.int64), minlength=len(groups))
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64).tolist()
    # a shrunk shape (m < 0, not made by the project) is never skipped
    kappa = np.asarray([KAPPA[kinds[s]] for s in shape], dtype=float)
    grown = np.where(m >= 0, np.repeat(kappa, counts) * m, np.inf)
    far = np.linalg.norm(local[f] - centres[np.repeat(np.asarray(gjoint, dtype=np.int64),
                                                      counts)], axis=1) + grown
    reach = (np.maximum.reduceat(far, start[:-1]).tolist() if len(far) else [])
    frame, margin = f.tolist(), m.tolist()
    centre = [c for c, _ in balls]
    radius = [r for _, r in balls]
    return kinds, params, centre, radius, shape, gjoint, start, frame, margin, reach, owner


def pair_groups(pairs: Any, at: dict[str, int], joint: np.ndarray, local: np.ndarray,
                centres: np.ndarray) -> tuple[list, ...]:
    """The self part of the header: the pairs grouped by their joints, each group's reach
    (``checker.c``)."""
    if pairs is None:
        return [], [], [0], [], [], [], [], []
    index = np.array([at[f] for f in pairs.frames], dtype=np.int64).reshape(-1)
    a, b, radii = index[pairs.a], index[pairs.b], np.asarray(pairs.radii, dtype=float)
    groups: dict[tuple[int, int], list[int]] = {}
    for k, (fa, fb) in enumerate(zip(a.tolist(), b.tolist(), strict=True)):
        groups.setdefault((int(joint[fa]), int(joint[fb])), []).append(k)
    ja, jb, start, ka, kb, kr, reach, order = [], [], [0], [], [], [], [], []
    for (i, j), ks in groups.items():
        order += ks
        fa, fb, r = a[ks], b[ks], radii[ks]
        ja.append(i)
        jb.append(j)
        start.append(start[-1] + len(ks))
        ka += fa.tolist()
        kb += fb.tolist()
        kr += r.tolist()
        reach.append(float((np.linalg.norm(local[fa] - centres[i], axis=1)
                            + np.linalg.norm(local[fb] - centres[j], axis=1) + r).max()))
    return ja, jb, start, ka, kb, kr, reach, order


def model_numbers(kinematics: Any, obstacles: tuple[FrameObstacle, ...], pairs: Any
                  ) -> tuple[np.ndarray, np.ndarray, list]:
    """(I, D), the int64 and double arrays of ``checker.c``'s header: the reduced model's
    joints, the frames the obstacles and pairs use, the shapes, the pairs and their groups;
    and what each of its E entries and K pairs is, in the C code's order: (obstacle index,
    frame), then the pair's index in ``pairs``.  Raises ValueError for a joint, a frame or a
    shape the C code does not know."""
    model = kinematics.model
    parent, idx_q, kind, axis, R, t = joint_numbers(model)
    frames = tuple(dict.fromkeys((*(f for o in obstacles for f in o.frames),
                                  *(pairs.frames if pairs is not None else ()))))
    ids = kinematics.frame_ids(frames)
    if any(i >= model.nframes for i in ids):
        raise ValueError("a frame the checker is asked for is not in the model")
    joint = np.array([int(model.frames[i].parentJoint) for i in ids], dtype=np.int64)
    local = np.array([model.frames[i].placement.translation for i in ids]).reshape(-1, 3)
    centres = joint_centres(len(parent), joint, local)
    at = {name: k for k, name in enumerate(frames)}
    kinds, params, sc, sr, shape, gjoint, gstart, frame, margin, greach, owner = world_groups(
        obstacles, at, joint, local, centres)
    ja, jb, hstart, a, b, radii, hreach, order = pair_groups(pairs, at, joint, local, centres)
    sizes = [int(model.nq), len(parent), len(frames), len(kinds), len(shape), len(frame),
             len(ja), len(a)]
    ints = [sizes, parent, idx_q, kind, joint, kinds, shape, gjoint, gstart, frame, ja, jb,
            hstart, a, b]
    reals = [axis, R, t, centres, local, params, sc, sr, greach, margin, hreach, radii]
    return (np.concatenate([np.asarray(v, dtype=np.int64).ravel() for v in ints]),
            np.concatenate([np.asarray(v, dtype=float).ravel() for v in reals]),
            owner + order)


#: The checkers :func:`shared` keeps (the last ones built), with what they were built of.
SHARED = 4
_shared: dict[tuple, tuple[Checker, tuple]] = {}


def shared(kinematics: Any, obstacles: tuple[FrameObstacle, ...], pairs: Any,
           folder: Path | None = None, native: bool = True) -> Checker:
    """The :class:`Checker` of these very objects (the same kinematics, obstacles and pairs,
    not equal ones), built once: a problem's sketch check, its planner and its model's
    clearance ask for one each (15 ms to build on a MotionBenchMaker bookshelf).  The last
    :data:`SHARED` are kept, with their inputs (so that an id is never another object's)."""
    obstacles = tuple(obstacles)
    key = (id(kinematics), tuple(map(id, obstacles)), id(pairs), folder, bool(native),
           native_threads())
    found = _shared.get(key)
    if found is None:
        if len(_shared) >= SHARED:
            del _shared[next(iter(_shared))]
        found = _shared[key] = (Checker(kinematics, obstacles, pairs, folder, native),
                                (kinematics, obstacles, pairs))
    return found[0]


class Checker:
    """The collision check of a robot's configurations (see the module docstring).

    Parameters
    ----------
    kinematics : backends.pinocchio.kinematics.Kinematics
        The reduced model (its joints revolute or prismatic).
    obstacles : tuple of FrameObstacle
        The world's shapes, each kept from some of the model's frames.
    pairs : SelfPairs or None
        The sphere pairs kept apart.
    folder : Path or None
        Where the library is built (:func:`native.lib.library`; None: a temporary folder).
    native : bool
        Whether to use the C code (False: numpy, :func:`spec.obstacles.min_clearance` and
        :meth:`SelfPairs.clearance`; also where no compiler is found, or the model has a
        joint or a shape the C code does not know).
    """

    def __init__(self, kinematics: Any, obstacles: tuple[FrameObstacle, ...], pairs: Any,
                 folder: Path | None = None, native: bool = True) -> None:
        self.kinematics, self.obstacles = kinematics, tuple(obstacles)
        self.pairs = pairs if pairs is not None and len(pairs) else None
        self.n = int(kinematics.model.nq)
        self._lib = None
        if native:
            try:
                self._numbers = model_numbers(kinematics, self.obstacles, self.pairs)
            except ValueError:
                self._numbers = None
            if self._numbers is not None:
                self._lib = library(checker_source(), folder)
        if self._lib is not None:
            self._bind(self._lib)

    def _bind(self, lib: ctypes.CDLL) -> None:
        I, D, self._owners = self._numbers
        scratch = lib.ms_checker_scratch
        scratch.argtypes, scratch.restype = [PTR], ctypes.c_int64
        self._clearance = lib.ms_checker_clearance
        self._clearance.argtypes = [PTR, PTR, ctypes.c_int64, PTR, PTR, PTR]
        self._clearance.restype = ctypes.c_int
        self._valid = lib.ms_checker_valid
        self._valid.argtypes = [PTR, PTR, ctypes.c_int64, PTR, ctypes.c_double, PTR, PTR]
        self._valid.restype = ctypes.c_int
        self._motion = lib.ms_checker_motion
        self._motion.argtypes = [PTR, PTR, PTR, PTR, ctypes.c_double, ctypes.c_double, PTR,
                                 PTR]
        self._motion.restype = ctypes.c_int64
        self._worst = lib.ms_checker_worst
        self._worst.argtypes = [PTR, PTR, ctypes.c_int64, PTR, PTR, PTR, PTR]
        self._worst.restype = ctypes.c_int
        # the scratch and a motion's ends, allocated once and their addresses taken once
        # (numpy's .ctypes costs microseconds a use), under a lock: a planner may run
        # several threads; batches of up to SMALL configurations are copied in and out of
        # it too
        n = self.n
        self._work = np.empty(3 * n + SMALL * (n + 1) + int(scratch(I.ctypes.data)))
        self._at = (I.ctypes.data, D.ctypes.data)
        w = self._work.ctypes.data
        self._ends = self._work[:2 * n].reshape(2, n)
        self._small = self._work[3 * n:3 * n + SMALL * n].reshape(SMALL, n)
        self._small_out = self._work[3 * n + SMALL * n:3 * n + SMALL * (n + 1)]
        self._small_at = (w + 8 * 3 * n, w + 8 * (3 * n + SMALL * n))
        self._motion_at = (w, w + 8 * n, w + 16 * n, w + 8 * (3 * n + SMALL * (n + 1)))
        # a large batch's runs on other threads, each with a scratch of its own
        self._extra = [np.empty(int(scratch(I.ctypes.data))) for _ in
                       range(native_threads() - 1)]
        self._scratches = [self._motion_at[3], *(e.ctypes.data for e in self._extra)]
        self._lock = threading.Lock()

    @property
    def native(self) -> bool:
        """Whether the C library serves (False: the numpy path)."""
        return self._lib is not None

    def _batch(self, X: np.ndarray) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n:
            raise ValueError(f"`X` must have shape (B, {self.n}), got {X.shape}")
        return X

    def clearance(self, X: np.ndarray) -> np.ndarray:
        """c(q) (module docstring) at the configurations X, shape (B, n) -> (B,)."""
        X = self._batch(X)
        if not self.native:
            return self._numpy_clearance(X)
        B = len(X)
        with self._lock:
            if B <= SMALL:
                self._small[:B] = X
                self._clearance(*self._at, B, *self._small_at, self._motion_at[3])
                return self._small_out[:B].copy()
            out = np.empty(B)

            def part(lo: int, hi: int, work: int) -> None:
                self._clearance(*self._at, hi - lo, X[lo:].ctypes.data, out[lo:].ctypes.data,
                                work)

            split(B, self._scratches, part, SPLIT)
        return out

    def worst(self, X: np.ndarray) -> tuple[np.ndarray, list[tuple[int, str] | int | None]]:
        """(c(q) at the configurations X (B, n), and what each is the distance of: (the
        obstacle's index, the frame), or a self pair's index in ``pairs``; None where there
        is nothing to check or q is not finite).  The numpy path without the C code."""
        X = self._batch(X)
        if not self.native:
            return self._numpy_worst(X)
        out, which = np.empty(len(X)), np.empty(len(X), dtype=np.int64)

        def part(lo: int, hi: int, work: int) -> None:
            self._worst(*self._at, hi - lo, X[lo:].ctypes.data, out[lo:].ctypes.data,
                        which[lo:].ctypes.data, work)

        with self._lock:
            split(len(X), self._scratches, part, SPLIT)
        return out, [self._owners[i] if i >= 0 else None for i in which.tolist()]

    def _numpy_worst(self, X: np.ndarray) -> tuple[np.ndarray, list]:
        found = [(o.shape.distance(o.positions(X)), [(j, f) for f in o.frames])
                 for j, o in enumerate(self.obstacles)]
        if self.pairs is not None:
            gaps = self.pairs.gaps(self.kinematics.origins(X, self.pairs.frames))
            found.append((gaps, list(range(len(self.pairs)))))
        if not found:
            return np.full(len(X), np.inf), [None] * len(X)
        values = np.concatenate([d.reshape(-1, len(X)) for d, _ in found])
        names = [name for _, listed in found for name in listed]
        best = np.argmin(values, axis=0)
        least = values[best, np.arange(len(X))]
        finite = np.isfinite(X).all(axis=1)
        return (np.where(finite, least, np.nan),
                [names[i] if ok else None for i, ok in zip(best, finite, strict=True)])

    def _numpy_clearance(self, X: np.ndarray) -> np.ndarray:
        world = min_clearance(self.obstacles, X)
        if self.pairs is None:
            return world
        # SelfPairs.clearance makes a whole batch NaN for one configuration not finite
        finite = np.isfinite(X).all(axis=1)
        gaps = np.full(len(X), np.nan)
        gaps[finite] = self.pairs.clearance(self.kinematics, X[finite])[0]
        return np.minimum(world, gaps)

    def valid(self, X: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether c(q) > margin at each configuration of X (B, n), shape (B,) bool (C stops
        each at its first distance <= margin)."""
        X = self._batch(X)
        if not self.native:
            return self._numpy_clearance(X) > margin
        B = len(X)
        with self._lock:
            if B <= SMALL:  # the bytes of out in the doubles of the small batches' out
                self._small[:B] = X
                self._valid(*self._at, B, self._small_at[0], float(margin),
                            self._small_at[1], self._motion_at[3])
                return self._small_out.view(np.uint8)[:B].astype(bool)
            out = np.empty(B, dtype=np.uint8)
            self._valid(*self._at, B, X.ctypes.data, float(margin), out.ctypes.data,
                        self._motion_at[3])
        return out.view(bool)

    def first_invalid(self, a: np.ndarray, b: np.ndarray, step: float, margin: float = 0.0
                      ) -> float | None:
        """The segment a + s (b - a), s in [0, 1], sampled at s = i / M, i = 0 .. M, M =
        :func:`motion_samples` (consecutive samples at most ``step`` apart in the 2-norm,
        both ends included, s = 1 being b itself), checked in :func:`motion_order` in one C
        call that stops at the first invalid sample: its s, or None where all are valid
        (0.0 where an end is not finite)."""
        if not (step > 0 and math.isfinite(step)):
            raise ValueError(f"`step` must be a positive number, got {step}")
        if not self.native:
            return self._numpy_first_invalid(a, b, step, margin)
        with self._lock:
            self._ends[0], self._ends[1] = a, b
            qa, qb, x, work = self._motion_at
            i = self._motion(*self._at, qa, qb, float(step), float(margin), x, work)
            if i > 0:  # its s (and the ValueError of a segment cut too fine)
                M = motion_samples(self._ends[0], self._ends[1], step)
        return None if i < 0 else 0.0 if i == 0 else i / M

    def _numpy_first_invalid(self, a: np.ndarray, b: np.ndarray, step: float,
                             margin: float) -> float | None:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            return 0.0
        M = motion_samples(a, b, step)
        order = motion_order(M)
        X = a + (order / M)[:, None] * (b - a)
        X[order == M] = b
        bad = ~(self._numpy_clearance(X) > margin)
        return float(order[np.argmax(bad)] / M) if bad.any() else None

    def motion(self, a: np.ndarray, b: np.ndarray, step: float, margin: float = 0.0) -> bool:
        """Whether every sample of the segment from a to b is valid (:meth:`first_invalid`):
        one C call, stopped at the first invalid sample."""
        return self.first_invalid(a, b, step, margin) is None
