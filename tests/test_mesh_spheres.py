"""Collision spheres fitted to a URDF's meshes (issue 31, deliverable 2c;
``backends/pinocchio/meshspheres.py``).

Independent facts: every vertex and every point of the mesh's surface (sampled here with
another seed) lies in the union of the fitted spheres, the radii are multiples of the step,
a second fit reads the cache, and a hostile mesh element is a located one-line error (a
URI, a path outside the folder, an unknown suffix, a file that is no mesh).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from motionsketch_cli.backends.pinocchio import meshspheres  # noqa: E402
from motionsketch_cli.backends.pinocchio.meshspheres import (  # noqa: E402
    RADIUS_STEP,
    MeshError,
    mesh_loader,
    spheres_of,
)


def _stl(mesh) -> bytes:
    return mesh.export(file_type="stl")


@pytest.mark.parametrize("mesh", [
    trimesh.creation.cylinder(radius=0.04, height=0.3, sections=24),
    trimesh.creation.box(extents=[0.05, 0.2, 0.08]),
    trimesh.creation.capsule(height=0.2, radius=0.03),
    trimesh.creation.icosphere(subdivisions=2, radius=0.05),
], ids=["cylinder", "box", "capsule", "ball"])
def test_the_fitted_spheres_cover_the_mesh(mesh, tmp_path):
    found = spheres_of(_stl(mesh), ".stl", np.ones(3), None)
    assert 1 <= len(found) <= meshspheres.MAX_PER_MESH
    centres = np.array([c for c, _ in found])
    radii = np.array([r for _, r in found])
    assert np.allclose(radii / RADIUS_STEP, np.round(radii / RADIUS_STEP))
    surface, _ = trimesh.sample.sample_surface(mesh, 5000, seed=7)  # other points
    for points in (np.asarray(mesh.vertices), np.asarray(surface)):
        d = np.linalg.norm(points[:, None] - centres[None], axis=2) - radii
        assert (d.min(axis=1) <= 1e-9).all()
    # and not absurdly larger than the mesh: the spheres' extent within twice its own
    extent = np.ptp(mesh.vertices, axis=0).max()
    assert (radii <= extent).all()


@pytest.mark.parametrize("radius, height", [(0.04, 0.3), (0.06, 0.25), (0.02, 0.4)])
def test_a_cylindrical_link_is_covered_tightly(radius, height):
    """The slices are short enough that the spheres reach about TOLERANCE past a cylinder
    (a sphere per slice of length s reaches s^2 / (8 r) past it), plus the radius' growth
    and its rounding up; a link 2 w long or longer gets more than its length / (2 w)."""
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=48)
    found = spheres_of(_stl(mesh), ".stl", np.ones(3), None)
    centres = np.array([c for c, _ in found])
    radii = np.array([r for _, r in found])
    beside = np.hypot(centres[:, 0], centres[:, 1]) + radii - radius  # past the side
    beyond = np.abs(centres[:, 2]) + radii - height / 2  # past a face
    slack = meshspheres.TOLERANCE + meshspheres.RADIUS_STEP + (meshspheres.GROW - 1) * (
        radius + height / 2)
    assert beside.max() <= slack + 1e-9
    assert beyond.max() <= 2 * radius  # the end slices' spheres, over a face
    assert len(found) > height / (2 * radius)


def test_a_scaled_mesh_gets_scaled_spheres_and_the_cache_serves_the_second_fit(tmp_path):
    data = _stl(trimesh.creation.cylinder(radius=0.04, height=0.3, sections=24))
    cache = tmp_path / "spheres"
    first = spheres_of(data, ".stl", np.full(3, 2.0), cache)
    assert len(list(cache.glob("*.json"))) == 1
    again = spheres_of(data, ".stl", np.full(3, 2.0), cache)
    assert [(tuple(c), r) for c, r in first] == [(tuple(c), r) for c, r in again]
    plain = spheres_of(data, ".stl", np.ones(3), cache)
    assert max(r for _, r in first) > 1.5 * max(r for _, r in plain)
    (next(cache.glob("*.json"))).write_text("not json")  # damaged: fitted again
    assert len(spheres_of(data, ".stl", np.full(3, 2.0), cache)) == len(first)


def test_a_mesh_file_seen_before_is_not_read_again_and_a_rewritten_one_is(tmp_path,
                                                                           monkeypatch):
    folder, cache = tmp_path / "robot", tmp_path / "spheres"
    folder.mkdir()
    path = folder / "link.stl"
    path.write_bytes(_stl(trimesh.creation.cylinder(radius=0.04, height=0.3, sections=24)))
    load = mesh_loader(folder, [folder], cache)
    young = load("link.stl", np.ones(3))  # just written: not kept under its identity
    assert len(list(cache.glob("file-*.json"))) == 0
    monkeypatch.setattr(meshspheres, "RACY_NS", 0)  # (the file as if written long ago)
    first = load("link.stl", np.ones(3))
    assert len(list(cache.glob("file-*.json"))) == 1
    assert [(tuple(c), r) for c, r in first] == [(tuple(c), r) for c, r in young]
    reads = []
    real = meshspheres.read_regular
    monkeypatch.setattr(meshspheres, "read_regular", lambda p, *a, **k: (
        reads.append(p), real(p, *a, **k))[1])
    again = load("link.stl", np.ones(3))
    assert [(tuple(c), r) for c, r in first] == [(tuple(c), r) for c, r in again]
    assert path not in reads  # its identity's entry served it
    # written again (another mesh, the same size and modification time): read and fitted anew
    other = _stl(trimesh.creation.cylinder(radius=0.08, height=0.3, sections=24))
    assert len(other) == path.stat().st_size
    times = path.stat()
    path.write_bytes(other)
    os.utime(path, ns=(times.st_atime_ns, times.st_mtime_ns))
    wider = load("link.stl", np.ones(3))
    assert path in reads
    assert max(r for _, r in wider) > 1.5 * max(r for _, r in first)


@pytest.mark.parametrize("name, content, message", [
    ("package://robot/meshes/a.stl", None, "a URI is not read"),
    ("../outside.stl", b"", "outside the problem file's folder"),
    ("a.dae", b"", "only STL and OBJ"),
    ("bad.stl", b"solid nothing\nendsolid\n", "holds no finite surface|cannot be read"),
    ("missing.stl", None, "cannot read mesh"),
])
def test_a_hostile_mesh_element_is_refused_with_its_file(name, content, message, tmp_path):
    folder = tmp_path / "robot"
    folder.mkdir()
    if content is not None:
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(content)
    load = mesh_loader(folder, [folder], None)
    with pytest.raises(MeshError, match=message) as info:
        load(name, np.ones(3))
    assert "\n" not in str(info.value)


pytest.importorskip("pinocchio")

ARM = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="upper">
    <collision><origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/upper.stl" scale="1 1 1"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>
"""


def test_a_urdf_robots_meshes_become_its_collision_spheres(tmp_path, monkeypatch):
    from motionsketch_cli import problem_from_text

    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "upper.stl").write_bytes(
        _stl(trimesh.creation.cylinder(radius=0.03, height=0.3, sections=16)))
    (tmp_path / "arm.urdf").write_text(ARM)
    problem = tmp_path / "p.yaml"
    problem.write_text(
        "robot: {urdf: arm.urdf}\nstart: [0]\ngoal: [1]\n"
        "obstacles: [{type: sphere, center: [0.5, 0.5, 0.25], radius: 0.05}]\n")
    loaded = problem_from_text(problem.read_text(), str(problem))
    body = loaded.system.body
    assert body is not None and "fitted to its meshes" in body.source
    assert {s.link for s in body.spheres} == {"upper"}
    # the spheres sit on the mesh moved by the collision origin: about z = 0.15 in the link
    z = np.array([s.center[2] for s in body.spheres])
    assert 0.0 < z.min() and z.max() < 0.3
