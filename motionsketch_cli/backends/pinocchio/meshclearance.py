"""The exact clearance of a robot from a triangle mesh in the world (issue 31, deliverables 3
and 7): the independent check of a delivered path, where the planner and the sketch's checks
keep the robot from the mesh's cover of spheres (:mod:`worldmesh`), a lower bound of this, and
the distance form's barrier from the mesh by its own nearest points (:mod:`meshdistance`, in
C: not by this module's code).

A point p (a collision sphere's centre, or a frame's origin) kept from the mesh by m (its
sphere's radius and the obstacle's margin: the cover's obstacles' margin) has the clearance

    c(p) = d(p) - m   outside,        c(p) = -(d(p) + m)   inside a closed mesh,

d(p) the distance from p to the nearest point of the triangles, measured by coal (the
maintained FCL fork, which Pinocchio depends on): a sphere of radius :data:`POINT` against the
mesh's bounding-volume hierarchy, that radius added back (``tests/test_mesh_clearance.py``:
within 1e-12 of the distance to every triangle in closed form).  Along a path of many points
(a followed path's dense grid times the robot's spheres: about 240,000 on a Panda) d is
bounded first by the nearest vertex of the mesh cut into triangles of edges at most
:data:`EDGE` (trimesh's ``subdivide_to_size``; scipy's cKDTree): each point of a triangle lies
within h = (its longest edge) / sqrt 3 of one of its vertices, so

    dV(p) - h <= d(p) <= dV(p),

and coal measures only the points whose lower bound is below the least upper bound (and
those inside): the least clearance, exactly, at a few points.

The inside of a closed mesh (every edge shared by two faces, trimesh's ``is_watertight``) is
where the generalized winding number w(p) = sum over its triangles of their solid angle at p
/ 4 pi (van Oosterom and Strackee's formula) is +-1 rather than 0.  A point moving along a
track of samples can change sides only on a segment that meets the surface, and the segment
from p_i to p_i+1 cannot meet it where dV(p_i) - h > |p_i+1 - p_i|: w is evaluated at each
track's first point and after each segment that might cross, and carried along the others.
An open mesh (a surface, a shelf's boards) has no inside: there c = d - m.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio import meshdistance

#: The radius (m) of the sphere coal measures a point by (added back to its distance).
POINT = 1e-12
#: The longest edge (m) of the subdivided mesh whose vertices bound the distance; doubled until
#: it has at most :data:`MAX_VERTICES` vertices.
EDGE, MAX_VERTICES = 0.02, 2_000_000
#: The most (points x triangles) of one block of the winding numbers' arrays.
BLOCK = 2_000_000
#: The most triangles a mesh is cut into (:func:`fine_triangles`): the edge asked for is
#: doubled first until the cut stays below it (a 20 m board cut to 1 cm edges would be
#: 8 million triangles, and took 3.7 GB before this bound).
MAX_FINE = 2_000_000


def fine_triangles(vertices: np.ndarray, faces: np.ndarray, edge: float) -> float:
    """How many triangles trimesh's ``subdivide_to_size`` cuts ``faces`` into for edges of
    at most ``edge``: each triangle into 4 per halving of its longest edge."""
    tri = np.asarray(vertices, dtype=float)[np.asarray(faces)]
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1).max(axis=1)
    halvings = np.ceil(np.log2(np.maximum(longest / edge, 1.0)))
    return float(np.sum(4.0 ** np.minimum(halvings, 60.0)))


def bounded_edge(vertices: np.ndarray, faces: np.ndarray, edge: float) -> float:
    """``edge``, doubled until the mesh cut to it has at most :data:`MAX_FINE` triangles."""
    while fine_triangles(vertices, faces, edge) > MAX_FINE:
        edge *= 2
    return edge


@dataclass(frozen=True, eq=False)
class WorldMesh:
    """A triangle mesh in world coordinates: ``vertices`` (V, 3) and ``faces`` (T, 3), and
    the field ``path`` it was given at (for messages and the error table's pair)."""

    path: str
    vertices: np.ndarray
    faces: np.ndarray
    #: The least half-extent of its bounding box in its own axes (the barrier's length,
    #: :mod:`meshdistance`); None: in the world's.
    half: float | None = None

    @functools.cached_property
    def closed(self) -> bool:
        """Whether the mesh bounds a solid (watertight, after merging its shared vertices)."""
        import trimesh

        return bool(trimesh.Trimesh(self.vertices, self.faces, process=True).is_watertight)

    @functools.cached_property
    def table(self) -> Any:
        """Its :class:`meshdistance.MeshTable` (the distance form's barrier), built once."""
        return meshdistance.build(self.vertices, self.faces, self.closed, self.half)

    @functools.cached_property
    def _triangles(self) -> np.ndarray:
        return self.vertices[self.faces]

    @functools.cached_property
    def _hierarchy(self) -> Any:
        import coal

        bvh = coal.BVHModelOBBRSS()
        bvh.beginModel(len(self.faces), len(self.vertices))
        bvh.addVertices(np.ascontiguousarray(self.vertices, dtype=float))
        bvh.addTriangles(np.ascontiguousarray(self.faces, dtype=np.int64))
        bvh.endModel()
        return bvh

    @functools.cached_property
    def _bound(self) -> tuple[Any, float]:
        """(the cKDTree of the subdivided mesh's vertices, h: the module docstring)."""
        from scipy.spatial import cKDTree
        from trimesh import remesh

        edge = bounded_edge(self.vertices, self.faces, EDGE)
        while True:
            fine, faces = remesh.subdivide_to_size(self.vertices, self.faces, max_edge=edge,
                                                   max_iter=60)
            if len(fine) <= MAX_VERTICES:
                break
            edge *= 2
        sides = np.linalg.norm(fine[faces] - np.roll(fine[faces], 1, axis=1), axis=-1)
        return cKDTree(fine), float(sides.max()) / math.sqrt(3.0) * (1 + 1e-9)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """d(p) (the module docstring) at ``points`` (P, 3), by coal."""
        import coal

        sphere, at, still = coal.Sphere(POINT), coal.Transform3s(), coal.Transform3s()
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        out = np.empty(len(points))
        for i, p in enumerate(np.asarray(points, dtype=float)):
            at.setTranslation(p)
            result.clear()
            out[i] = max(coal.distance(sphere, at, self._hierarchy, still, request, result)
                         + POINT, 0.0)
        return out

    def winding(self, points: np.ndarray) -> np.ndarray:
        """The generalized winding number at ``points`` (P, 3): +-1 inside a closed mesh,
        0 outside (van Oosterom and Strackee: tan(Omega / 2) = a . (b x c) / (|a||b||c| +
        (a . b)|c| + (b . c)|a| + (c . a)|b|), a, b, c the corners less p)."""
        tri = self._triangles
        out = np.empty(len(points))
        step = max(1, BLOCK // max(len(tri), 1))
        for lo in range(0, len(points), step):
            rel = tri[None] - np.asarray(points[lo:lo + step], dtype=float)[:, None, None]
            a, b, c = rel[..., 0, :], rel[..., 1, :], rel[..., 2, :]
            la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
            top = np.einsum("...i,...i->...", a, np.cross(b, c))
            below = (la * lb * lc + np.einsum("...i,...i->...", a, b) * lc
                     + np.einsum("...i,...i->...", b, c) * la
                     + np.einsum("...i,...i->...", c, a) * lb)
            out[lo:lo + step] = 2.0 * np.arctan2(top, below).sum(axis=-1) / (4.0 * math.pi)
        return out

    @functools.cached_property
    def _box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def lower(self, points: np.ndarray, upto: np.ndarray | float) -> np.ndarray:
        """l at ``points`` (..., 3) such that d <= t implies l <= t for every t <= ``upto``
        (broadcast with them): the distance to the mesh's bounding box, and where that is
        below ``upto``, the larger dV - h (the module docstring) by the tree's query bounded
        there (inf beyond its bound, where d > upto)."""
        low, high = self._box
        out = np.linalg.norm(np.maximum(np.maximum(low - points, points - high), 0.0), axis=-1)
        upto = np.broadcast_to(upto, out.shape)
        near = out < upto
        if near.any():
            tree, h = self._bound
            found = tree.query(points[near], distance_upper_bound=float(upto[near].max()) + h)[0]
            out[near] = np.maximum(out[near], found - h)  # inf beyond the bound: > upto
        return out

    def inside(self, tracks: np.ndarray) -> np.ndarray:
        """Which points of the ``tracks`` (F, N, 3) (each a point's samples in order) are
        inside the mesh (all False for an open mesh), by the winding number at the points
        after which a side may change (the module docstring)."""
        F, N = tracks.shape[:2]
        if not self.closed:
            return np.zeros((F, N), dtype=bool)
        step = np.linalg.norm(np.diff(tracks, axis=1), axis=-1)
        free = self.lower(tracks[:, :-1], step) > step
        need = np.concatenate([np.ones((F, 1), dtype=bool), ~free], axis=1)
        status = np.zeros((F, N), dtype=bool)
        status[need] = np.abs(self.winding(tracks[need])) > 0.5
        last = np.maximum.accumulate(np.where(need, np.arange(N), 0), axis=1)
        return np.take_along_axis(status, last, axis=1)

    def clearance(self, tracks: np.ndarray, keep: np.ndarray) -> tuple[float, int, int]:
        """(the least c(p) over the ``tracks`` (F, N, 3) of points kept by ``keep`` (F,),
        the track and the sample where it is): exact, by the bounds of the module docstring
        (the bounding box's first: the point nearest it measured gives a first least)."""
        inside = self.inside(tracks)
        low, high = self._box
        box = np.linalg.norm(np.maximum(np.maximum(low - tracks, tracks - high), 0.0), axis=-1)
        outside = np.where(inside, np.inf, box - keep[:, None])
        f0, i0 = np.unravel_index(np.argmin(outside), outside.shape)
        least = np.inf
        if np.isfinite(outside[f0, i0]):
            least = float(self.distance(tracks[f0, i0][None])[0] - keep[f0])
        near = outside <= least
        d = self.lower(tracks, np.where(near, least + keep[:, None], 0.0)) - keep[:, None]
        candidates = inside | (near & (d <= least))
        f, i = np.nonzero(candidates)
        exact = self.distance(tracks[f, i])
        c = np.where(inside[f, i], -(exact + keep[f]), exact - keep[f])
        if not len(c):
            return least, int(f0), int(i0)
        j = int(np.argmin(c))
        return float(c[j]), int(f[j]), int(i[j])


def mesh_clearance(mesh: WorldMesh, covers: Sequence[Any], x: np.ndarray
                   ) -> tuple[float, str]:
    """(the least exact clearance along joint values x (N, n) from ``mesh`` of the points its
    ``covers`` (the :class:`spec.obstacles.FrameObstacle` spheres of its cover) keep away,
    and its pair ``FRAME – PATH``); NaN where x is not finite."""
    x = np.asarray(x, dtype=float)
    if not np.isfinite(x).all():
        return float("nan"), ""
    groups = _kept(covers)
    names = [f for o in groups for f in o.frames]
    keep = np.array([o.margin for o in groups for _ in o.frames])
    tracks = np.concatenate([o.positions(x).reshape(len(o.frames), len(x), 3)
                             for o in groups])
    value, f, _ = mesh.clearance(tracks, keep)
    return value, f"{names[f]} – {mesh.path}"


def ends_inside(mesh: WorldMesh, covers: Sequence[Any], x: np.ndarray) -> str | None:
    """The first frame that ``covers`` keep from ``mesh`` found inside it at any of the
    configurations x (B, n) (each alone), or None."""
    if not mesh.closed:
        return None
    for o in _kept(covers):
        points = o.positions(np.asarray(x, dtype=float)).reshape(-1, 3)
        hit = np.abs(mesh.winding(points)) > 0.5
        if hit.any():
            return o.frames[int(np.argmax(hit)) // len(x)]
    return None


def _kept(covers: Sequence[Any]) -> list[Any]:
    """One of the ``covers`` per set of frames and margin (a body's radius): the points they
    keep from the mesh, and by how much."""
    return list({(o.frames, o.margin): o for o in covers}.values())


def by_mesh(obstacles: Sequence[Any]) -> list[tuple[WorldMesh, list]]:
    """The meshes whose covers are among ``obstacles`` (:class:`spec.obstacles.FrameObstacle`
    with ``covers``), each with its cover's obstacles."""
    meshes: dict[int, tuple[WorldMesh, list]] = {}
    for o in obstacles:
        if o.covers is not None:
            meshes.setdefault(id(o.covers), (o.covers, []))[1].append(o)
    return list(meshes.values())


def exact_clearance(obstacles: Sequence[Any], x: np.ndarray) -> tuple[float, str]:
    """(the least exact clearance along x (N, n) from the meshes covered among ``obstacles``,
    its pair): the model's ``exact_clearance`` (:mod:`model.base`); +inf and "" without one."""
    found = [mesh_clearance(mesh, covers, x) for mesh, covers in by_mesh(obstacles)]
    if any(math.isnan(value) for value, _ in found):
        return float("nan"), ""
    return min(found, default=(math.inf, ""))
