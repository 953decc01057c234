"""The exact clearance of a robot from a world mesh (issue 31, deliverables 3 and 7;
:mod:`backends.pinocchio.meshclearance`): the independent check of a delivered path, where
the barrier keeps the robot from the mesh's cover of spheres.

Checked against independent facts: the distance to every triangle in closed form (Ericson's
regions, written here), the inside of analytic solids (a sphere's, a box's), the least
clearance over tracks by brute force, a box given as a mesh measured as the box itself by the
native checker, and a start inside a closed mesh refused with its located line.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("coal")
trimesh = pytest.importorskip("trimesh")

from motionsketch_cli import load_problem  # noqa: E402
from motionsketch_cli.backends.pinocchio.meshclearance import WorldMesh  # noqa: E402
from motionsketch_cli.errors import ProblemError  # noqa: E402

from .helpers import assert_one_line, cli  # noqa: E402
from .test_world_mesh import POST  # noqa: E402


def _triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """The distance from p to the triangle abc by its Voronoi regions (Ericson, Real-Time
    Collision Detection, 5.1.5), in plain arithmetic."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return float(np.linalg.norm(p - a))
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return float(np.linalg.norm(p - b))
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return float(np.linalg.norm(p - (a + d1 / (d1 - d3) * ab)))
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return float(np.linalg.norm(p - c))
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return float(np.linalg.norm(p - (a + d2 / (d2 - d6) * ac)))
    va = d3 * d6 - d5 * d4
    if va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return float(np.linalg.norm(p - (b + w * (c - b))))
    denom = 1.0 / (va + vb + vc)
    return float(np.linalg.norm(p - (a + ab * vb * denom + ac * vc * denom)))


def _brute(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    tri = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    return np.array([min(_triangle_distance(p, *t) for t in tri) for p in points])


def _world(mesh: trimesh.Trimesh, path: str = "obstacles[0]") -> WorldMesh:
    return WorldMesh(path, np.asarray(mesh.vertices, dtype=float),
                     np.asarray(mesh.faces, dtype=np.int64))


def _board() -> trimesh.Trimesh:  # an open surface: a bent sheet
    grid = trimesh.creation.box(extents=(0.6, 0.4, 0.01))
    top = grid.faces[grid.face_normals[:, 2] > 0.5]
    sheet = trimesh.Trimesh(grid.vertices, top, process=True)
    sheet = sheet.subdivide().subdivide()
    v = np.array(sheet.vertices)
    v[:, 2] += 0.1 * np.sin(4 * v[:, 0])
    return trimesh.Trimesh(v, sheet.faces, process=False)


@pytest.mark.parametrize("make", ["icosphere", "board"])
def test_the_distance_is_the_nearest_triangle_in_closed_form(make):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.2) if make == "icosphere" \
        else _board()
    points = np.random.default_rng(3).uniform(-0.5, 0.5, (150, 3))
    world = _world(mesh)
    assert np.abs(world.distance(points) - _brute(mesh, points)).max() < 1e-9
    assert world.closed is (make == "icosphere")


def test_the_inside_of_closed_meshes_is_their_solid():
    ball = _world(trimesh.creation.icosphere(subdivisions=3, radius=0.3))
    points = np.random.default_rng(4).uniform(-0.5, 0.5, (400, 3))
    r = np.linalg.norm(points, axis=1)
    clear = np.abs(r - 0.3) > 0.01  # the icosphere's facets lie within 4 mm of the sphere
    w = ball.winding(points)
    assert np.allclose(np.abs(w[clear]), (r[clear] < 0.3).astype(float), atol=1e-9)
    # a track of samples through a box: inside exactly where the box holds it
    box = _world(trimesh.creation.box(extents=(0.2, 0.2, 0.2)))
    s = np.linspace(-0.5, 0.5, 401)
    tracks = np.stack([np.c_[s, 0.03 * np.ones_like(s), 0.02 * np.ones_like(s)],
                       np.c_[0.05 * s, 0.05 * s, 0.05 * s],  # inside throughout
                       np.c_[s, np.full_like(s, 0.4), s]])  # outside throughout
    truth = (np.abs(tracks) < 0.1).all(axis=-1)
    assert (box.inside(tracks) == truth).all()
    assert truth[1].all() and not truth[2].any() and truth[0].any()
    assert not _world(_board()).inside(tracks).any()  # a surface has no inside


@pytest.mark.parametrize("make", ["box", "board"])
def test_the_least_clearance_over_tracks_is_the_brute_forces(make):
    mesh = trimesh.creation.box(extents=(0.3, 0.2, 0.25)) if make == "box" else _board()
    world = _world(mesh)
    rng = np.random.default_rng(5)
    s = np.linspace(0, 1, 60)[:, None]
    ends = rng.uniform(-0.4, 0.4, (6, 2, 3))
    tracks = ends[:, :1] + s[None] * (ends[:, 1:] - ends[:, :1])  # (6, 60, 3)
    keep = rng.uniform(0.0, 0.05, 6)
    d = _brute(mesh, tracks.reshape(-1, 3)).reshape(6, 60)
    inside = (np.abs(tracks) < np.asarray(mesh.extents) / 2).all(axis=-1) if make == "box" \
        else np.zeros((6, 60), dtype=bool)
    truth = np.where(inside, -(d + keep[:, None]), d - keep[:, None])
    value, f, i = world.clearance(tracks, keep)
    assert abs(value - truth.min()) < 1e-9
    assert truth[f, i] == pytest.approx(value, abs=1e-9)
    # and far off, without a point near it, it is still exact
    far = tracks + np.array([3.0, 0.0, 0.0])
    truth = _brute(mesh, far.reshape(-1, 3)).reshape(6, 60) - keep[:, None]
    assert abs(world.clearance(far, keep)[0] - truth.min()) < 1e-9




def test_a_delivered_path_is_measured_against_the_mesh_itself(tmp_path):
    pytest.importorskip("ompl")
    from motionsketch_cli import solve
    from motionsketch_cli.backends.pinocchio.checker import Checker
    from motionsketch_cli.spec.obstacles import Box, FrameObstacle
    from motionsketch_cli.status import Status

    trimesh.creation.box(extents=(0.06, 0.06, 0.8)).export(tmp_path / "post.stl")
    path = tmp_path / "post.yaml"
    path.write_text(POST.format(mesh="file: post.stl, center: [0.5, 0.0, 0.4]"))
    problem = load_problem(path)
    solution = solve(problem)
    assert solution.status is Status.FINISHED, solution.message
    errors = solution.delivered.errors
    assert errors.min_clearance > 0
    # the exact box the mesh is, by the native checker's closed forms, at the same points
    box = Box(coords=(0, 1, 2), coord_names=("x", "y", "z"), margin=0.0,
              lower=np.array([0.47, -0.03, 0.0]), upper=np.array([0.53, 0.03, 0.8]))
    body = problem.system.body
    exact = tuple(FrameObstacle(Box(**{**box.__dict__, "margin": r}),
                                frames=tuple(f for f, s in zip(body.frames, body.spheres,
                                                               strict=True) if s.radius == r))
                  for r in sorted({s.radius for s in body.spheres}))
    model = solution.model
    for x in (solution.delivered.followed, solution.delivered.planned):
        truth = Checker(problem.system.kinematics, exact, None).clearance(x).min()
        value, pair = model.exact_clearance(x)
        assert abs(value - truth) < 1e-6  # an STL file holds float32: 0.03 to 7e-10 m
        assert pair.endswith(" – obstacles[0]") and pair.split(" – ")[0] in body.frames
    assert errors.min_clearance <= model.exact_clearance(solution.delivered.followed)[0]
    # the error table's two paths (the native checker's, numpy's) leave the cover to it alike
    from motionsketch_cli.controls.table import clearance

    x = solution.delivered.followed
    native = clearance(model, problem.obstacles, x)
    plain = clearance(dataclasses.replace(model, body_worst=None), problem.obstacles, x)
    assert native[0] == pytest.approx(plain[0], abs=1e-12) and native[1] == plain[1]
    self_gap = model.self_clearance(x)[0].min()
    assert native[0] == pytest.approx(min(self_gap, model.exact_clearance(x)[0]), abs=1e-12)
    # the cover is a lower bound, up to its reach: its radius and sqrt 3 p / 2, p its pitch
    x = solution.delivered.followed
    cover = min(o.clearance(x).min() for o in problem.obstacles)
    radius = problem.obstacles[0].shape.radius
    reach = radius + np.sqrt(3) * (radius / (np.sqrt(3) + 1))
    assert cover <= model.exact_clearance(x)[0] <= cover + reach


def test_check_says_how_a_mesh_is_measured(tmp_path, capsys):
    trimesh.creation.box(extents=(0.06, 0.06, 0.8)).export(tmp_path / "post.stl")
    (tmp_path / "post.yaml").write_text(POST.format(mesh="file: post.stl, center: [0.5, 0, 0.4]"))
    code, out, _ = cli(capsys, "check", tmp_path / "post.yaml")
    assert code == 0
    assert "obstacles[0]: a closed mesh of 12 triangles" in out
    assert "measured against its triangles" in out


def test_a_start_inside_a_closed_mesh_is_refused(tmp_path, capsys):
    free = load_problem_text(tmp_path, "obstacles: []\n")
    hand = free.system.kinematics.positions(free.start[None], ("panda_hand",))[0, 0]
    trimesh.creation.box(extents=(0.3, 0.3, 0.3)).export(tmp_path / "crate.stl")
    center = ", ".join(f"{v:.4f}" for v in hand)
    text = POST.format(mesh=f"file: crate.stl, center: [{center}], frames: [panda_hand]")
    (tmp_path / "crate.yaml").write_text(text)
    with pytest.raises(ProblemError, match="inside the closed mesh"):
        load_problem(tmp_path / "crate.yaml")
    code, out, err = cli(capsys, "check", tmp_path / "crate.yaml")
    assert code == 2
    assert_one_line(out, err, "crate.yaml", "`start`", "panda_hand", "obstacles[0]")


def load_problem_text(folder, obstacles: str):
    text = POST.format(mesh="").replace("obstacles:\n  - {type: mesh, }\n", obstacles)
    (folder / "free.yaml").write_text(text)
    return load_problem(folder / "free.yaml")
