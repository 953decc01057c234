"""Triangle meshes in the world (issue 31, deliverable 3): a mesh obstacle kept out by a cover
of spheres.

::

    obstacles:
      - {type: mesh, file: shelf.stl, center: [0.6, 0, 0], orientation: [0, 0, 0, 1],
         scale: 1.0, margin: 0.0}

and a MoveIt PlanningScene's ``meshes`` (``vertices: [{x, y, z}]``, ``triangles:
[{vertex_indices: [i, j, k]}]``) at their ``mesh_poses`` (:mod:`spec.scene`), which reach here
as the same item with ``vertices`` and ``triangles`` instead of ``file``.

The mesh (STL or OBJ read by trimesh, the ``meshes`` extra; or the scene's triangles), scaled,
turned and placed, is cut into triangles of edges at most p / 2 (trimesh's
``subdivide_to_size``) and each cube of the grid of pitch p that holds one of their vertices
gets the sphere about its centre of radius (sqrt 3 + 1) p / 2, rounded up to a millimetre:
every point of a triangle lies within p / 2 of one of its vertices, and that vertex within
sqrt 3 p / 2 of its cube's centre, so the union of the spheres covers the surface; each
centre is within sqrt 3 p / 2 of the surface, so the cover reaches at most
(2 sqrt 3 + 1) p / 2 + 1 mm past it (4.5 cm at p = 2 cm).  The pitch is :data:`PITCH` (more
where the cut would exceed :data:`meshclearance.MAX_FINE` triangles), doubled until at most
:data:`MAX_SPHERES` cubes are left (fewer where a problem's meshes would have more than
:data:`spec.limits.MAX_COVER_SPHERES` in all: :class:`MeshBudget`, which also bounds their
triangles, :data:`MAX_TRIANGLES_IN_ALL`).  The obstacle is then
those spheres, each kept from the same frames (or the robot's collision spheres) as a sphere of
the file would be: the planner's and the sketch's checks are the cover's, a lower bound of the
mesh's own (they keep up to the cover's reach farther than they must), and so is the
superellipse form's barrier; the distance form's barrier (``metric.barrier.form: distance``)
takes the mesh itself in its cover's stead (:mod:`meshdistance`).  ``msketch check`` and
the result file list the spheres.  The delivered path's clearance (``errors/min_clearance``,
``collides``) is measured against the mesh's own triangles instead (:mod:`meshclearance`:
exact, its inside included where the mesh is closed), and a start or a goal inside a closed
mesh is refused.

A mesh file is named relative to the file that names it, inside its folder or one the user
allowed (``--allow-outside``), a regular file of at most :data:`meshspheres.MESH_BYTES`, of
suffix ``.stl`` or ``.obj``; a URI is refused; an inline mesh has at most
:data:`MAX_VERTICES` vertices and :data:`MAX_TRIANGLES` triangles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio import meshspheres
from motionsketch_cli.backends.pinocchio.meshclearance import (
    WorldMesh,
    bounded_edge,
    by_mesh,
    ends_inside,
)
from motionsketch_cli.errors import shorten
from motionsketch_cli.spec import poses
from motionsketch_cli.spec.limits import MAX_COVER_SPHERES
from motionsketch_cli.spec.yaml import Fields

#: The cover's finest pitch (m), and the most spheres one mesh gets (the pitch doubles until
#: its cubes are at most this many).
PITCH, MAX_SPHERES = 0.02, 256
#: The largest inline mesh of a scene, and the most triangles of all a problem's meshes (a
#: mesh's distance table holds 240 bytes a triangle: :mod:`meshdistance`).
MAX_VERTICES, MAX_TRIANGLES, MAX_TRIANGLES_IN_ALL = 100_000, 200_000, 1_000_000
#: The keys of a mesh obstacle.
KEYS = ("type", "file", "vertices", "triangles", "center", "orientation", "scale", "margin",
        "frames", "allowed_links")


@dataclass
class MeshBudget:
    """What a problem's meshes may spend: ``spheres`` a cover, and ``triangles`` left of
    :data:`MAX_TRIANGLES_IN_ALL` (:meth:`take`)."""

    spheres: int
    triangles: int = MAX_TRIANGLES_IN_ALL

    @classmethod
    def of(cls, items: list) -> MeshBudget:
        """The budget of the meshes among the obstacles' ``items``: :data:`MAX_SPHERES` a
        cover, less where more than :data:`spec.limits.MAX_COVER_SPHERES` would be spent on
        all of them (each sphere is an obstacle per radius of the robot's spheres in the
        result file)."""
        meshes = sum(1 for item in items if isinstance(item, dict) and item.get("type") == "mesh")
        return cls(max(1, min(MAX_SPHERES, MAX_COVER_SPHERES // max(meshes, 1))))

    def take(self, fields: Fields, path: str, count: int) -> None:
        """Spend ``count`` triangles of the mesh at ``path``; the located error where the
        problem's meshes would hold more than :data:`MAX_TRIANGLES_IN_ALL`."""
        if count > self.triangles:
            raise fields.error(path, f"the problem's meshes hold more than "
                               f"{MAX_TRIANGLES_IN_ALL} triangles in all: simplify them")
        self.triangles -= count


def cover(vertices: np.ndarray, faces: np.ndarray, most: int = MAX_SPHERES
          ) -> tuple[np.ndarray, float]:
    """(the spheres' centres (S, 3), their radius) covering the triangles ``faces`` (T, 3) of
    ``vertices`` (V, 3) with at most ``most`` spheres (the module docstring)."""
    from trimesh import remesh

    pitch = 2 * bounded_edge(vertices, faces, PITCH / 2)
    extent = float(np.ptp(vertices, axis=0).max())
    while True:
        fine, _ = remesh.subdivide_to_size(vertices, faces, max_edge=pitch / 2, max_iter=40)
        cells = np.unique(np.floor(fine / pitch).astype(np.int64), axis=0)
        if len(cells) <= most or pitch > 2 * extent:
            break
        pitch *= 2
    radius = math.ceil((math.sqrt(3.0) + 1.0) * pitch / 2 * 1000.0) / 1000.0
    return (cells + 0.5) * pitch, radius


def mesh_cover(fields: Fields, path: str, item: dict, budget: MeshBudget
               ) -> tuple[np.ndarray, float, WorldMesh]:
    """The cover (:func:`cover`) of the mesh obstacle ``item`` at ``path`` in the world, and
    the mesh itself (measured exactly by the error table, :mod:`meshclearance`): its
    ``file`` (or inline ``vertices`` and ``triangles``) scaled by ``scale``, turned by
    ``orientation`` and moved to ``center``; located errors otherwise."""
    if not meshspheres.available():
        raise fields.error(f"{path}.type", "a mesh obstacle needs trimesh: pip install "
                           "'motionsketch[meshes]'")
    if ("file" in item) == ("vertices" in item or "triangles" in item):
        raise fields.error(path, "a mesh is a `file`, or `vertices` and `triangles`")
    if "file" in item:
        vertices, faces = _from_file(fields, f"{path}.file", item["file"])
        budget.take(fields, f"{path}.file", len(faces))
    else:
        vertices, faces = _inline(fields, path, item.get("vertices"), item.get("triangles"))
        budget.take(fields, f"{path}.triangles", len(faces))
    scale = _scale(fields, f"{path}.scale", item.get("scale", 1.0))
    center = np.zeros(3)
    if "center" in item:
        center = _triple(fields, f"{path}.center", item["center"])
    R = np.eye(3)
    if "orientation" in item:
        q = np.asarray(_numbers(fields, f"{path}.orientation", item["orientation"], 4))
        why = poses.unit_error(q)
        if why:
            raise fields.error(f"{path}.orientation", why)
        R = poses.rotation(q)
    placed = center + (vertices * scale) @ R.T
    half = float(np.ptp(vertices * scale, axis=0).min() / 2)
    mesh = WorldMesh(path, placed, np.asarray(faces, dtype=np.int64), half)
    return (*cover(placed, faces, budget.spheres), mesh)


def _from_file(fields: Fields, path: str, name: Any) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(name, str) or not name:
        raise fields.error(path, "expected a mesh file's name")
    try:
        where, data = fields.file_bytes(name, path, meshspheres.MESH_BYTES)
        if where.suffix.lower() not in meshspheres.SUFFIXES:
            raise meshspheres.MeshError("only STL and OBJ meshes are read")
        vertices, faces = meshspheres.read_mesh(data, where.suffix.lower())
    except meshspheres.MeshError as exc:
        raise fields.error(path, f"mesh `{shorten(name)}` {exc}") from None
    return vertices, faces


def _inline(fields: Fields, path: str, vertices: Any, triangles: Any
            ) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(vertices, list) or not 4 <= len(vertices) <= MAX_VERTICES:
        raise fields.error(f"{path}.vertices", f"expected 4 to {MAX_VERTICES} vertices")
    if not isinstance(triangles, list) or not 1 <= len(triangles) <= MAX_TRIANGLES:
        raise fields.error(f"{path}.triangles", f"expected 1 to {MAX_TRIANGLES} triangles")
    points = np.array([_point(fields, f"{path}.vertices[{i}]", v)
                       for i, v in enumerate(vertices)])
    faces = np.zeros((len(triangles), 3), dtype=np.int64)
    for i, triangle in enumerate(triangles):
        at = f"{path}.triangles[{i}]"
        indices = triangle.get("vertex_indices") if isinstance(triangle, dict) else triangle
        if not (isinstance(indices, list) and len(indices) == 3 and all(
                isinstance(j, int) and not isinstance(j, bool) and 0 <= j < len(points)
                for j in indices)):
            raise fields.error(at, f"expected three vertex indices in [0, {len(points)})")
        faces[i] = indices
    return points, faces


def _point(fields: Fields, path: str, value: Any) -> list[float]:
    if isinstance(value, dict):
        fields.mapping(value, path, ("x", "y", "z"))
        value = [value.get(k, 0.0) for k in "xyz"]
    return _triple(fields, path, value).tolist()


def _triple(fields: Fields, path: str, value: Any) -> np.ndarray:
    return np.asarray(_numbers(fields, path, value, 3))


def _numbers(fields: Fields, path: str, value: Any, size: int) -> list[float]:
    if not isinstance(value, list) or len(value) != size:
        raise fields.error(path, f"expected {size} numbers, got `{shorten(value)}`")
    out = [fields.number(v, f"{path}[{i}]") for i, v in enumerate(value)]
    if not all(abs(v) <= 1e3 for v in out):
        raise fields.error(path, "expected numbers within 1000 m")
    return out


def _scale(fields: Fields, path: str, value: Any) -> np.ndarray:
    scale = (np.full(3, fields.number(value, path, positive=True))
             if not isinstance(value, list) else np.asarray(_numbers(fields, path, value, 3)))
    if not ((scale > 0) & (scale <= 1e3)).all():
        raise fields.error(path, "expected a scale in (0, 1000]")
    return scale


def check_ends_outside(fields: Fields, obstacles: tuple, start: np.ndarray,
                       goal: np.ndarray) -> None:
    """Raises the located error at ``start`` or ``goal`` where a point kept from a closed
    mesh lies inside it (its cover, a surface's, cannot tell: :mod:`meshclearance`)."""
    meshes = by_mesh(obstacles)
    for key, point in (("start", start), ("goal", goal)):
        for mesh, covers in meshes:
            frame = ends_inside(mesh, covers, point[None])
            if frame is not None:
                raise fields.error(key, f"`{key}` puts `{frame}` inside the closed mesh of "
                                   f"`{mesh.path}`: move it")
