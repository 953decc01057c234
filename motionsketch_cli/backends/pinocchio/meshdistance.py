"""A triangle mesh in the exact-distance barrier (``metric.barrier.form: distance``; issue 31,
deliverable 3): the distance of a point from the mesh itself, with its gradient and Hessian,
where the superellipse form keeps the robot from the mesh's cover of spheres
(:mod:`worldmesh`).

A point y (a collision sphere's centre, or a frame's origin) kept from the mesh by m (its
sphere's radius and the obstacle's margin) has the gap d = |y - c| - m, c the nearest point of
the triangles, and the barrier function of every shape of the distance form
(:mod:`spec.distance`),

    g = (1 + d / l)^2 - 1,    l = max(h + m, L_MIN),

h the least half-extent of the mesh's bounding box in its own axes (a box given as a mesh has
the box's l and so the box's barrier, ``tests/test_mesh_distance.py``), :data:`L_MIN` where a
surface is flat.  With u = (y - c) / |y - c|, grad d = u, and by where c lies on its
triangle (Ericson, *Real-Time Collision Detection*, 5.1.5: the face, an edge, a corner),

    hess d = 0 (face),   (I - e e^T - u u^T) / |y - c| (edge e),   (I - u u^T) / |y - c|
    (corner):

d is continuously differentiable off the medial axis, its Hessian piecewise continuous, as
a box's.  Inside a closed mesh (watertight, its faces turned outward by trimesh) g has no
value, as inside any shape: a point is inside where (y - c) . n <= 0, n the angle-weighted
pseudonormal of c's face, edge or corner (Baerentzen and Aanaes 2005: exact for a closed,
consistently oriented mesh).  An open mesh (a surface) has no inside.

The nearest triangle is found through a bounding-volume hierarchy: the triangles sorted by
the Morton code of their centroids, :data:`LEAF` to a leaf, the leaves' boxes merged pairwise
into a complete binary tree (heap order: node i's children 2 i + 1 and 2 i + 2, the P leaves
from P - 1), searched nearest child first and pruned where a box is farther than the best
found (``meshdistance.c``).  With a reach R (:mod:`reach`) the search stops at m + R, beyond
which the term is 0, except inside a closed mesh's bounding box, where the sign needs the
nearest triangle.  :func:`mesh_jet` is the same in numpy (the nearest leaf's box's triangles
first, then those of every leaf whose box is nearer than what they gave, in blocks of points:
the fallback without a compiler, and the reference of the C code's tests).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Triangles per leaf of the hierarchy.
LEAF = 8
#: The least length l of a mesh's barrier function (m): a flat surface kept from a point.
L_MIN = 0.01
#: The numbers per triangle in the table: its corners a, b, c, its face's pseudonormal, its
#: edges' ab, bc, ca and its corners' a, b, c (``meshdistance.c``).
PER_TRIANGLE = 30
#: The most (points x leaves) in one block of :func:`mesh_jet`'s arrays.
BLOCK = 1_000_000
#: Offsets in a triangle's numbers of the pseudonormal of each region of the nearest point
#: (0 the face, 1 2 3 the corners a b c, 4 5 6 the edges ab bc ca).
NORMAL_AT = (9, 21, 24, 27, 12, 15, 18)


@dataclass(frozen=True, eq=False)
class MeshTable:
    """A mesh as ``meshdistance.c`` reads it: ``nodes`` (2 P - 1, 6) the boxes of the
    hierarchy (lower, upper corner), ``triangles`` (T, :data:`PER_TRIANGLE`) in the leaves'
    order, ``closed`` whether it has an inside, ``centre`` and ``radius`` of a ball holding
    it, ``half`` the least half-extent h (the module docstring)."""

    nodes: np.ndarray
    triangles: np.ndarray
    closed: bool
    centre: np.ndarray
    radius: float
    half: float

    @property
    def leaves(self) -> int:
        """P, the tree's leaves (a power of 2)."""
        return (len(self.nodes) + 1) // 2

    def flat(self) -> np.ndarray:
        """The nodes and then the triangles, one array of doubles."""
        return np.concatenate([self.nodes.ravel(), self.triangles.ravel()])

    def length(self, margin: float) -> float:
        """l of a point kept from the mesh by ``margin``."""
        return max(self.half + margin, L_MIN)


def _spread(x: np.ndarray) -> np.ndarray:
    """The 10 low bits of x spread to every third bit (a Morton code's)."""
    x = (x | (x << 16)) & 0x030000FF
    x = (x | (x << 8)) & 0x0300F00F
    x = (x | (x << 4)) & 0x030C30C3
    return (x | (x << 2)) & 0x09249249


def _unit(v: np.ndarray) -> np.ndarray:
    size = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, size, out=np.zeros_like(v), where=size > 0)


def build(vertices: np.ndarray, faces: np.ndarray, closed: bool, half: float | None = None
          ) -> MeshTable:
    """The :class:`MeshTable` of the triangles ``faces`` (T, 3) of ``vertices`` (V, 3);
    ``closed``: whether it bounds a solid (then its faces are turned outward, trimesh's
    ``fix_normals``).  ``half`` defaults to the least half-extent of its bounding box."""
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64),
                           process=True)
    if closed:
        mesh.fix_normals()
        closed = bool(mesh.is_watertight and mesh.volume > 0)  # a flat one has no inside
    V, Fa = np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)
    low, high = V.min(axis=0), V.max(axis=0)
    extent = float(np.max(high - low))
    cross = np.cross(V[Fa[:, 1]] - V[Fa[:, 0]], V[Fa[:, 2]] - V[Fa[:, 0]])
    Fa = Fa[np.linalg.norm(cross, axis=1) > 1e-12 * max(extent, 1e-9) ** 2]  # no slivers
    tri = V[Fa]  # (T, 3, 3)
    normal = _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    # the edges' pseudonormals: the sum of their two faces' normals
    edges = np.sort(np.stack([Fa[:, [0, 1]], Fa[:, [1, 2]], Fa[:, [2, 0]]], axis=1), axis=-1)
    _, which = np.unique(edges.reshape(-1, 2), axis=0, return_inverse=True)
    which = which.reshape(-1)
    edge_normal = np.zeros((which.max() + 1 if len(which) else 0, 3))
    np.add.at(edge_normal, which, np.repeat(normal, 3, axis=0))
    # the corners' pseudonormals: the faces' normals weighted by their angles there
    angle = np.empty((len(Fa), 3))
    for k in range(3):
        u, v = tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 2) % 3] - tri[:, k]
        angle[:, k] = np.arctan2(np.linalg.norm(np.cross(u, v), axis=1),
                                 (u * v).sum(axis=1))
    corner_normal = np.zeros((len(V), 3))
    np.add.at(corner_normal, Fa.reshape(-1), (angle[..., None] * normal[:, None]).reshape(-1, 3))
    table = np.concatenate([tri.reshape(-1, 9), normal,
                            edge_normal[which].reshape(-1, 9),
                            corner_normal[Fa].reshape(-1, 9)], axis=1)
    # the hierarchy: the triangles in Morton order of their centroids, LEAF to a leaf
    centroid = tri.mean(axis=1)
    span = np.where(high - low > 0, high - low, 1.0)
    cells = np.clip(((centroid - low) / span * 1023).astype(np.int64), 0, 1023)
    order = np.argsort(_spread(cells[:, 0]) | (_spread(cells[:, 1]) << 1)
                       | (_spread(cells[:, 2]) << 2), kind="stable")
    table, tri = table[order], tri[order]
    leaves = max(1, -(-len(tri) // LEAF))
    P = 1 << (leaves - 1).bit_length()
    lower = np.full((P * LEAF, 3), np.inf)
    upper = np.full((P * LEAF, 3), -np.inf)
    lower[:len(tri)], upper[:len(tri)] = tri.min(axis=1), tri.max(axis=1)
    level = np.concatenate([lower.reshape(P, LEAF, 3).min(axis=1),
                            upper.reshape(P, LEAF, 3).max(axis=1)], axis=1)
    nodes = np.empty((2 * P - 1, 6))
    nodes[P - 1:] = level
    while len(level) > 1:
        level = np.concatenate([np.minimum(level[0::2, :3], level[1::2, :3]),
                                np.maximum(level[0::2, 3:], level[1::2, 3:])], axis=1)
        nodes[len(level) - 1:2 * len(level) - 1] = level
    centre = (low + high) / 2
    return MeshTable(nodes=nodes, triangles=np.ascontiguousarray(table), closed=bool(closed),
                     centre=centre, radius=float(np.linalg.norm(V - centre, axis=1).max()),
                     half=float(np.min(high - low) / 2 if half is None else half))


def nearest_points(tri: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(c (..., 3), region (...)): the nearest point of the triangles ``tri`` (..., 3, 3) to
    the points ``y`` (..., 3) (broadcast) and where it lies (:data:`NORMAL_AT`'s regions),
    by Ericson's tests in his order (``meshdistance.c``'s)."""
    a, b, c = (tri[..., k, :] for k in range(3))
    p = y
    ab, ac, ap, bp, cp = b - a, c - a, p - a, p - b, p - c

    def dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return (u * v).sum(axis=-1)

    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), \
        dot(ac, cp)
    vc, vb, va = d1 * d4 - d3 * d2, d5 * d2 - d1 * d6, d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        inv = 1.0 / (va + vb + vc)
    tests = [(d1 <= 0) & (d2 <= 0), (d3 >= 0) & (d4 <= d3),
             (vc <= 0) & (d1 >= 0) & (d3 <= 0), (d6 >= 0) & (d5 <= d6),
             (vb <= 0) & (d2 >= 0) & (d6 <= 0), (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)]
    regions = [1, 2, 4, 3, 6, 5]
    points = [a, b, a + t_ab[..., None] * ab, c, a + t_ac[..., None] * ac,
              b + t_bc[..., None] * (c - b)]
    region = np.zeros(d1.shape, dtype=np.int64)
    near = a + (vb * inv)[..., None] * ab + (vc * inv)[..., None] * ac
    taken = np.zeros(d1.shape, dtype=bool)
    for test, r, point in zip(tests, regions, points, strict=True):
        now = test & ~taken
        region = np.where(now, r, region)
        near = np.where(now[..., None], point, near)
        taken |= now
    return near, region


def _nearest(table: MeshTable, y: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(|y - c|^2, c, region, triangle) of the nearest point c of the mesh to each point y
    (B, 3), in numpy: the triangles of the leaf whose box is nearest first, and then those of
    the leaves whose box is nearer than what they gave."""
    tri = table.triangles[:, :9].reshape(-1, 3, 3)
    T, P = len(tri), table.leaves
    boxes = table.nodes[P - 1:]
    B = len(y)
    dist2, near = np.full(B, np.inf), np.zeros((B, 3))
    region, index = np.zeros(B, dtype=np.int64), np.zeros(B, dtype=np.int64)

    def leaves(points: np.ndarray, leaf: np.ndarray) -> tuple[np.ndarray, ...]:
        """The nearest point of each leaf's triangles to its point (pairs)."""
        which = LEAF * leaf[:, None] + np.arange(LEAF)
        valid = which < T
        which = np.minimum(which, T - 1)
        c, r = nearest_points(tri[which], points[:, None])
        g2 = np.where(valid, ((points[:, None] - c) ** 2).sum(axis=-1), np.inf)
        k = np.argmin(g2, axis=1)
        rows = np.arange(len(k))
        return g2[rows, k], c[rows, k], r[rows, k], which[rows, k]

    step = max(1, BLOCK // P)
    with np.errstate(invalid="ignore"):
        for lo in range(0, B, step):
            part = y[lo:lo + step]
            gap = np.maximum(np.maximum(boxes[None, :, :3] - part[:, None],
                                        part[:, None] - boxes[None, :, 3:]), 0.0)
            box2 = (gap * gap).sum(axis=-1)  # (b, P)
            first = np.argmin(box2, axis=1)
            found = leaves(part, first)
            at, leaf = np.nonzero(box2 < found[0][:, None])
            more = leaves(part[at], leaf)
            found = [np.concatenate([f, m]) for f, m in zip(found, more, strict=True)]
            owner = np.concatenate([np.arange(len(part)), at])
            order = np.lexsort((found[0], owner))  # per point, its nearest first
            best = order[np.r_[True, owner[order][1:] != owner[order][:-1]]]
            to = lo + owner[best]
            dist2[to], near[to], region[to], index[to] = (f[best] for f in found)
    return dist2, near, region, index


def mesh_jet(table: MeshTable, y: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(|y - c| (B,), u (B, 3), hess d (B, 3, 3), inside (B,)) at points y (B, 3): the
    distance from the mesh, its gradient and Hessian (the module docstring) and whether y is
    inside it (numpy)."""
    y = np.asarray(y, dtype=float).reshape(-1, 3)
    tri = table.triangles[:, :9].reshape(-1, 3, 3)
    B = len(y)
    dist2, near, region, index = _nearest(table, y)
    dist = np.sqrt(dist2)
    offset = y - near
    with np.errstate(divide="ignore", invalid="ignore"):
        u = offset / dist[:, None]
        edge_from = np.array([0, 0, 0, 0, 0, 1, 2])  # a corner of the edge: a, b, c
        edge_to = np.array([0, 0, 0, 0, 1, 2, 0])
        corners = tri[index]  # (B, 3, 3)
        rows = np.arange(B)
        e = _unit(corners[rows, edge_to[region]] - corners[rows, edge_from[region]])
        eye = np.eye(3)
        uu = u[:, :, None] * u[:, None, :]
        hess = np.where((region >= 4)[:, None, None], eye - e[:, :, None] * e[:, None, :] - uu,
                        eye - uu) / dist[:, None, None]
    hess = np.where((region == 0)[:, None, None], 0.0, hess)
    inside = np.zeros(B, dtype=bool)
    if table.closed:
        at = np.array(NORMAL_AT)[region]
        n = table.triangles[index[:, None], at[:, None] + np.arange(3)]
        inside = ~((offset * n).sum(axis=1) > 0)
    return dist, u, hess, inside


@dataclass(frozen=True, eq=False)
class MeshEntry:
    """A mesh kept from the points of some ``frames`` by ``margin`` (the obstacles of its
    cover that keep those frames, one entry in their stead)."""

    mesh: Any  # meshclearance.WorldMesh
    frames: tuple[str, ...]
    margin: float

    @property
    def table(self) -> MeshTable:
        """The mesh's table (built once, kept with the mesh)."""
        return self.mesh.table

    @property
    def length(self) -> float:
        return self.table.length(self.margin)


def split_meshes(obstacles: Sequence[Any], meshes: bool = True
                 ) -> tuple[tuple[Any, ...], tuple[MeshEntry, ...]]:
    """(the obstacles that are no mesh's cover, the meshes' entries in their covers' stead)
    of a robot's :class:`spec.obstacles.FrameObstacle` ``obstacles``; with ``meshes`` False
    (the superellipse form) the covers stay and no entry is made."""
    if not meshes:
        return tuple(obstacles), ()
    rest = tuple(o for o in obstacles if o.covers is None)
    entries = {(id(o.covers), o.frames, o.margin): MeshEntry(o.covers, o.frames, o.margin)
               for o in obstacles if o.covers is not None}
    return rest, tuple(entries.values())


def barrier_jet(entry: MeshEntry, y: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(g (...), grad g (..., 3), hess g (..., 3, 3)) of ``entry``'s barrier function at
    points y (..., 3) (the module docstring); g = -1 where it has no value (inside)."""
    shape = np.shape(y)[:-1]
    dist, u, hess, inside = mesh_jet(entry.table, np.reshape(y, (-1, 3)))
    ell = entry.length
    d = dist - entry.margin
    f = 1.0 + d / ell
    g = np.where(inside | ~(d > 0), -1.0, f * f - 1.0)
    dg = (2.0 * f / ell)[:, None] * u
    ddg = (2.0 / ell**2) * u[:, :, None] * u[:, None, :] + (2.0 * f / ell)[:, None, None] * hess
    return g.reshape(shape), dg.reshape(shape + (3,)), ddg.reshape(shape + (3, 3))
