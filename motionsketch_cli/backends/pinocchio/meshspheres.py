"""Collision spheres fitted to a URDF's collision meshes (issue 31, deliverable 2c): STL and
OBJ files read by trimesh (the ``meshes`` extra), cached by the mesh's digest.

A mesh (its vertices, scaled by the element's ``scale``) is cut along its principal axis (the
largest singular vector of its centred vertices) into k slices of equal length,
k = ceil(L / min(2 w, sqrt(8 w tol))) at most :data:`MAX_PER_MESH`, L its extent along the
axis, w the largest distance of a vertex from the axis and tol :data:`TOLERANCE` (a slice of
a cylinder of radius w and length s gets a sphere of radius sqrt(w^2 + s^2 / 4), about
s^2 / (8 w) beyond it: the slices are short enough for the cover to reach at most about tol
past a cylindrical link; each slice's points — the vertices and :data:`SAMPLES` points
drawn uniformly on the surface (seed 0) that fall in it, and those of the neighbouring
slices within a quarter of min(w, s) of its ends — get the sphere about the centre of their
bounding box (in the axis' frame) through the farthest of them, grown by :data:`GROW` and
rounded up to a multiple of :data:`RADIUS_STEP` (a body's obstacles are one per radius).
Every vertex and every sample lies in a sphere (``tests/test_mesh_spheres.py``), so the
union covers the mesh to within the samples' spacing.  The spheres (in the mesh's frame)
are kept in the cache folder's ``spheres/`` under the SHA-256 of the mesh's bytes, its
scale and these numbers: a second problem with the same mesh reads them back.  They are also
kept under the file's identity (its real path, device, inode, size, modification and change
times): a file seen before is not read again (a Kinova Gen3's eight meshes, 4.5 MB, took 10
ms a load to read and hash).

A mesh's file is the element's ``filename`` relative to the URDF's folder (``package://``
and ``file://`` URIs are refused), inside the problem file's folder or one the user allowed,
a regular file of at most :data:`MESH_BYTES`, of suffix ``.stl`` or ``.obj``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from motionsketch_cli.files import cached_json, inside, keep_json, read_regular, regular_stat

#: The largest mesh file read.
MESH_BYTES = 64 * 2**20
#: The most spheres one mesh gets, the surface samples, and the radius' growth ...
MAX_PER_MESH, SAMPLES, GROW = 16, 2000, 1.02
#: ... then rounded up to a multiple of this (m): a body's obstacles are one per radius.
RADIUS_STEP = 0.0025
#: How far past a cylindrical link its spheres may reach, about (m): the slices' length.
TOLERANCE = 0.004
#: A file changed less than this long (ns) before it is read is not kept under its identity:
#: a rewrite within the file system clock's tick could keep its times (git's "racy" entries).
RACY_NS = 1_000_000_000
#: The mesh suffixes read.
SUFFIXES = (".stl", ".obj")
#: The fit's version (in the cache's key: a change of the numbers above changes it).
VERSION = f"2:{MAX_PER_MESH}:{SAMPLES}:{GROW}:{RADIUS_STEP}:{TOLERANCE}"


class MeshError(ValueError):
    """A mesh that cannot be used (one line)."""


def available() -> bool:
    """Whether trimesh is installed."""
    return importlib.util.find_spec("trimesh") is not None


def fit(points: np.ndarray, vertices: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """Spheres (centre, radius) covering ``points`` (the vertices and surface samples),
    sliced along the principal axis of ``vertices`` (the module docstring)."""
    centre = vertices.mean(axis=0)
    _, _, vt = np.linalg.svd(vertices - centre, full_matrices=False)
    axis = vt[0]  # vt's rows: the principal axis, then the other two
    t = (points - centre) @ axis
    radial = np.linalg.norm((points - centre) - t[:, None] * axis, axis=1)
    lo, hi = float(t.min()), float(t.max())
    w = max(float(radial.max()), 1e-9)
    length = min(2 * w, math.sqrt(8 * w * TOLERANCE))
    k = int(min(MAX_PER_MESH, max(1, math.ceil((hi - lo) / length))))
    edges = np.linspace(lo, hi, k + 1)
    local = (points - centre) @ vt.T
    out = []
    for i in range(k):
        pad = min(w, length) / 4
        mine = (t >= edges[i] - pad) & (t <= edges[i + 1] + pad)
        if not mine.any():
            continue
        box = local[mine]
        middle = (box.min(axis=0) + box.max(axis=0)) / 2
        radius = float(np.linalg.norm(box - middle, axis=1).max()) * GROW
        out.append((centre + middle @ vt, RADIUS_STEP * math.ceil(radius / RADIUS_STEP)))
    return out


def read_mesh(data: bytes, suffix: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), faces (T, 3)) of a mesh file's ``data`` (``suffix`` .stl or .obj)."""
    import io

    import trimesh

    try:
        mesh = trimesh.load(io.BytesIO(data), file_type=suffix.lstrip("."), force="mesh",
                            process=False)
    except Exception as exc:  # noqa: BLE001 -- trimesh's errors for bad files vary
        raise MeshError(f"cannot be read as a {suffix.lstrip('.').upper()} mesh "
                        f"({type(exc).__name__})") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=float)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    if len(vertices) < 4 or not np.isfinite(vertices).all() or len(faces) == 0:
        raise MeshError("holds no finite surface (fewer than 4 vertices or no face)")
    return vertices, faces


def mesh_points(data: bytes, suffix: str, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the vertices, the vertices and the surface samples) of a mesh file's ``data``."""
    import trimesh

    vertices, faces = read_mesh(data, suffix)
    vertices = vertices * scale
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    # uniform by area (sample_surface_even rejects some and says so on stdout)
    samples, _ = trimesh.sample.sample_surface(mesh, SAMPLES, seed=0)
    return vertices, np.vstack([vertices, np.asarray(samples, dtype=float)])


def digest(data: bytes, suffix: str, scale: np.ndarray) -> str:
    """The cache's key of a mesh file's bytes, its suffix and scale and the fit's numbers."""
    return hashlib.sha256(data + suffix.encode() + np.asarray(scale, float).tobytes()
                          + VERSION.encode()).hexdigest()


def spheres_of(data: bytes, suffix: str, scale: np.ndarray, cache: Path | None
               ) -> list[tuple[np.ndarray, float]]:
    """The fitted spheres of a mesh file's bytes, from the cache where it has them."""
    key = digest(data, suffix, scale)
    found = _stored(cache, key)
    if found is None:
        vertices, points = mesh_points(data, suffix, scale)
        found = fit(points, vertices)
        keep_json(cache, f"{key}.json", [[c.tolist(), r] for c, r in found])
    return found


def _stored(cache: Path | None, key: str) -> list[tuple[np.ndarray, float]] | None:
    """The spheres the cache keeps under ``key``, or None (absent, damaged, no cache)."""
    raw = cached_json(cache, f"{key}.json", 1 << 20)
    try:
        return None if raw is None else [(np.array(c, dtype=float), float(r)) for c, r in raw]
    except (ValueError, TypeError):
        return None


def _identity(path: Path, info: os.stat_result, suffix: str, scale: np.ndarray) -> str:
    """The index's key of a mesh file by what the system says of it -- its real path, device,
    inode, size and modification and change times (nanoseconds) -- with its suffix, scale
    and the fit's numbers: a file written again changes its change time."""
    who = (f"{os.path.realpath(path)}|{info.st_dev}|{info.st_ino}|{info.st_size}|"
           f"{info.st_mtime_ns}|{info.st_ctime_ns}|{suffix}|"
           f"{np.asarray(scale, float).tobytes().hex()}|{VERSION}")
    return "file-" + hashlib.sha256(who.encode()).hexdigest()


def mesh_loader(urdf_folder: Path, allowed: list[Path], cache: Path | None
                ) -> Callable[[str, np.ndarray], list[tuple[np.ndarray, float]]]:
    """``load(filename, scale)``: the spheres of a URDF mesh element (the module docstring's
    rules; MeshError naming the file otherwise)."""

    def load(filename: str, scale: np.ndarray) -> list[tuple[np.ndarray, float]]:
        if "://" in filename:
            raise MeshError(f"mesh `{filename[:80]}`: a URI is not read; give the file's "
                            "path relative to the URDF")
        path = urdf_folder / filename
        suffix = path.suffix.lower()
        if suffix not in SUFFIXES:
            raise MeshError(f"mesh `{filename[:80]}`: only STL and OBJ meshes are read")
        if not inside(path, allowed):
            raise MeshError(f"mesh `{filename[:80]}` is outside the problem file's folder "
                            "(to allow it, give --allow-outside PATH)")
        try:  # a file seen before (same inode, size and times) is not read again
            info = regular_stat(path, MESH_BYTES)
            identity = _identity(path, info, suffix, scale)
            known = _stored(cache, identity)
            if known is not None:
                return known
            settled = time.time_ns() - info.st_ctime_ns > RACY_NS  # before the bytes are read
            data = read_regular(path, MESH_BYTES)
        except OSError as exc:
            raise MeshError(f"cannot read mesh `{filename[:80]}`: {exc.strerror or exc}"
                            ) from None
        try:
            found = spheres_of(data, suffix, scale, cache)
        except MeshError as exc:
            raise MeshError(f"mesh `{filename[:80]}` {exc}") from None
        if settled:  # else a write within the same tick of the clock could keep its times
            keep_json(cache, f"{identity}.json", [[c.tolist(), r] for c, r in found])
        return found

    return load
