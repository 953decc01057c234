"""A triangle mesh in the exact-distance barrier (:mod:`backends.pinocchio.meshdistance`,
``meshdistance.c``): the distance of a point from the mesh itself, not from its cover of
spheres.

Checked against independent facts: a turned box given as a mesh has the box's closed-form
distance, gradient and Hessian (:mod:`spec.distance`) and its inside; the nearest point is
the one of every triangle measured alone (a torus: not convex), its gradient and Hessian the
central differences of the distance; inside a closed mesh is where the generalized winding
number says; the C barrier is numpy's (with and without a reach, NaN where numpy has NaN, its
value to the bit) and its derivatives the differences of its value; a Panda passing a post
given as a mesh follows the path it follows past the same post given as a box, to the
solver's tolerance; a result with a mesh's covers for every sphere radius reads back.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")
trimesh = pytest.importorskip("trimesh")

from motionsketch_cli import problem_from_text  # noqa: E402
from motionsketch_cli.backends.pinocchio import meshdistance  # noqa: E402
from motionsketch_cli.backends.pinocchio.distance_barrier import distance_barrier  # noqa: E402
from motionsketch_cli.backends.pinocchio.distance_native import (  # noqa: E402
    MESH,
    NativeDistanceBarrier,
    distance_numbers,
)
from motionsketch_cli.backends.pinocchio.meshclearance import WorldMesh  # noqa: E402
from motionsketch_cli.backends.pinocchio.worldmesh import MAX_SPHERES, MeshBudget  # noqa: E402
from motionsketch_cli.spec.distance import distance_jet  # noqa: E402
from motionsketch_cli.spec.limits import MAX_COVER_SPHERES  # noqa: E402
from motionsketch_cli.spec.obstacles import Box  # noqa: E402

from .helpers import cli  # noqa: E402

XYZ = {"coords": (0, 1, 2), "coord_names": ("x", "y", "z")}
HALF = np.array([0.03, 0.05, 0.4])
MIDDLE = np.array([0.5, 0.0, 0.4])
#: C against numpy: the same formulas summed in another order, relative to each entry's size.
TOL = 1e-12


def turned_box() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, faces, R) of the box of half-widths HALF about MIDDLE turned by R."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec([0.3, -0.5, 0.7]).as_matrix()
    box = trimesh.creation.box(extents=2 * HALF)
    return np.asarray(box.vertices) @ R.T + MIDDLE, np.asarray(box.faces), R


def test_a_turned_box_given_as_a_mesh_has_the_box_distance_and_inside():
    from scipy.spatial.transform import Rotation

    vertices, faces, R = turned_box()
    table = meshdistance.build(vertices, faces, closed=True)
    y = np.random.default_rng(1).normal(size=(3000, 3)) * 0.25 + MIDDLE
    dist, u, hess, inside = meshdistance.mesh_jet(table, y)
    z = (y - MIDDLE) @ R
    truly_inside = (np.abs(z) < HALF).all(axis=1)
    assert truly_inside.any() and (inside == truly_inside).all()
    box = Box(**XYZ, margin=0.0, lower=MIDDLE - HALF, upper=MIDDLE + HALF,
              orientation=Rotation.from_matrix(R).as_quat())
    d, grad, H = distance_jet(box, y)
    out = ~truly_inside
    assert np.abs(dist[out] - d[out]).max() < 1e-14
    assert np.abs(u[out] - grad[out]).max() < 1e-12
    assert (np.abs(hess[out] - H[out]).max(axis=(1, 2)) * d[out]).max() < 1e-12  # ~ 1 / d


def _torus() -> trimesh.Trimesh:
    return trimesh.creation.torus(major_radius=0.2, minor_radius=0.06, major_sections=24,
                                  minor_sections=12)


def test_the_nearest_point_is_every_triangles_least_and_the_inside_the_winding_numbers():
    torus = _torus()
    table = meshdistance.build(torus.vertices, torus.faces, closed=True)
    assert table.closed and table.leaves >= len(torus.faces) // meshdistance.LEAF
    y = np.random.default_rng(2).uniform(-0.32, 0.32, size=(1500, 3)) * [1, 1, 0.4]
    dist, _, _, inside = meshdistance.mesh_jet(table, y)
    tri = table.triangles[:, :9].reshape(-1, 3, 3)
    c, _ = meshdistance.nearest_points(tri[None], y[:, None])
    brute = np.sqrt(((y[:, None] - c) ** 2).sum(axis=-1).min(axis=1))
    assert np.abs(dist - brute).max() < 1e-14
    mesh = WorldMesh("torus", np.asarray(torus.vertices), np.asarray(torus.faces))
    winding = np.abs(mesh.winding(y)) > 0.5
    assert winding.sum() > 50 and (inside == winding).all()


def test_the_gradient_and_hessian_are_the_distances_differences():
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.15)
    table = meshdistance.build(ball.vertices, ball.faces, closed=True)
    rng = np.random.default_rng(3)
    direction = rng.normal(size=(400, 3))
    y = direction / np.linalg.norm(direction, axis=1, keepdims=True) * rng.uniform(
        0.17, 0.4, size=(400, 1))  # outside a convex mesh: no medial axis there
    dist, u, hess, inside = meshdistance.mesh_jet(table, y)
    assert not inside.any()
    h = 1e-6
    eye = np.eye(3)
    fd = np.stack([(meshdistance.mesh_jet(table, y + h * eye[k])[0]
                    - meshdistance.mesh_jet(table, y - h * eye[k])[0]) / (2 * h)
                   for k in range(3)], axis=-1)
    assert np.abs(fd - u).max() < 1e-7
    fd2 = np.stack([(meshdistance.mesh_jet(table, y + h * eye[k])[1]
                     - meshdistance.mesh_jet(table, y - h * eye[k])[1]) / (2 * h)
                    for k in range(3)], axis=-1)
    # away from where the nearest point changes region (the Hessian jumps there)
    smooth = np.abs(fd2 - fd2.swapaxes(1, 2)).max(axis=(1, 2)) < 1e-4
    assert smooth.mean() > 0.9
    assert np.abs(fd2[smooth] - hess[smooth]).max() < 1e-5


PANDA = """name: mesh_barrier
robot: {{model: panda, locked: {{panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}}}}
start: [-1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
goal: [1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
obstacles:
{obstacles}
metric: {{barrier: {{form: distance{reach}}}}}
sketch: {{planner: none}}
solver: {{method: steady}}
"""


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("meshes")
    trimesh.creation.box(extents=(0.06, 0.06, 0.8)).export(folder / "post.stl")
    trimesh.creation.icosphere(subdivisions=2, radius=0.12).export(folder / "ball.stl")
    square = [[-0.3, -0.2, 0.0], [0.3, -0.2, 0.0], [0.3, 0.2, 0.0], [-0.3, 0.2, 0.0]]
    board = trimesh.Trimesh(square, [[0, 1, 2], [0, 2, 3]])  # open: a surface, no inside
    board.export(folder / "board.stl")
    return folder


def _problem(folder, obstacles, reach=""):
    text = PANDA.format(obstacles="\n".join(f"  - {o}" for o in obstacles), reach=reach)
    (folder / "p.yaml").write_text(text)
    return problem_from_text(text, str(folder / "p.yaml"))


@pytest.mark.parametrize("reach", ["", ", reach: 0.1"])
def test_the_c_barrier_is_numpys_and_its_derivatives_its_differences(meshes, reach):
    problem = _problem(meshes, ["{type: mesh, file: post.stl, center: [0.6, 0.0, 0.4]}",
                                "{type: mesh, file: ball.stl, center: [0.3, 0.0, 1.0]}",
                                "{type: mesh, file: board.stl, center: [0.2, 0.5, 0.3]}"],
                       reach)
    kin, pairs = problem.system.kinematics, problem.system.self_pairs
    r = problem.system.barrier_reach
    fast = NativeDistanceBarrier(problem.obstacles, 1.0, 2.0, kin, pairs, reach=r)
    if not fast.native:
        pytest.skip("no C compiler: the numpy path serves")
    kinds = distance_numbers(problem.obstacles, 1.0, 2.0, kin, pairs, r)[0]
    assert (kinds == MESH).any()
    slow = distance_barrier(problem.obstacles, 1.0, 2.0, kin, pairs, r)
    x = problem.start + np.random.default_rng(4).normal(size=(60, 7)) * 0.6
    a, b = fast(x), slow(x)
    ok = np.isfinite(a[0])
    assert 20 < ok.sum() < len(x)  # some configurations collide
    assert (np.isnan(a[0]) == np.isnan(b[0])).all()
    for mine, theirs in zip(a, b, strict=True):
        mine, theirs = mine[ok].reshape(ok.sum(), -1), theirs[ok].reshape(ok.sum(), -1)
        size = np.maximum(np.abs(theirs).max(axis=1, keepdims=True), 1e-300)
        assert (np.abs(mine - theirs) / size).max() < TOL
    value = fast.value(x)
    assert np.array_equal(np.isnan(value), ~ok) and np.array_equal(value[ok], a[0][ok])
    h, eye = 1e-6, np.eye(7)
    xi = x[ok][:10]
    _, db, ddb = fast(xi)
    fd = np.stack([(fast.value(xi + h * eye[k]) - fast.value(xi - h * eye[k])) / (2 * h)
                   for k in range(7)], axis=-1)
    assert np.abs(fd - db).max() <= 1e-6 * np.abs(db).max()
    fd2 = np.stack([(fast(xi + h * eye[k])[1] - fast(xi - h * eye[k])[1]) / (2 * h)
                    for k in range(7)], axis=-1)
    assert np.abs(fd2 - ddb).max() <= 1e-6 * np.abs(ddb).max()


def test_a_post_given_as_a_mesh_is_passed_as_the_same_post_given_as_a_box(meshes):
    from motionsketch_cli import solve
    from motionsketch_cli.status import Status

    solutions = [solve(_problem(meshes, [obstacle], ", reach: 0.1")) for obstacle in (
        "{type: mesh, file: post.stl, center: [0.6, 0.0, 0.4]}",
        "{type: box, center: [0.6, 0.0, 0.4], size: [0.06, 0.06, 0.8]}")]
    mesh, box = solutions
    assert mesh.status is Status.FINISHED and box.status is Status.FINISHED, mesh.message
    # the barrier binds: the path bends away from the straight line's energy
    assert box.delivered.errors.energy > 1.005 * 5.76
    # the same barrier function, the same path, to the solver's tolerance
    assert np.abs(mesh.delivered.followed - box.delivered.followed).max() < 1e-7
    assert abs(mesh.delivered.errors.energy - box.delivered.errors.energy) < 1e-8
    assert abs(mesh.delivered.errors.min_clearance - box.delivered.errors.min_clearance) < 1e-6


def test_the_covers_share_a_budget_and_a_result_with_them_reads_back(meshes, tmp_path, capsys):
    assert MeshBudget.of([{"type": "mesh"}] * 3).spheres == MAX_SPHERES
    assert MeshBudget.of([{"type": "mesh"}] * 40).spheres == MAX_COVER_SPHERES // 40
    assert MeshBudget.of([{"type": "box"}] * 40).spheres == MAX_SPHERES
    problem = _problem(meshes, ["{type: mesh, file: ball.stl, center: [0.3, 0.0, 1.0]}"])
    covers = sum(1 for o in problem.obstacles if o.covers is not None)
    radii = len({s.radius for s in problem.system.body.spheres})
    assert covers > 100 * radii / 2  # more groups than the obstacles of a problem alone
    out = tmp_path / "ball.h5"
    code, _, err = cli(capsys, "solve", meshes / "p.yaml", "-o", out, "-q")
    assert code == 0, err
    code, text, err = cli(capsys, "report", out)
    assert code == 0 and "min clearance" in text, err


def test_a_mesh_is_cut_within_bounds_and_a_problems_meshes_within_a_budget():
    from trimesh import remesh

    from motionsketch_cli.backends.pinocchio.meshclearance import MAX_FINE, fine_triangles
    from motionsketch_cli.backends.pinocchio.worldmesh import MAX_TRIANGLES_IN_ALL, PITCH, cover
    from motionsketch_cli.errors import ProblemError
    from motionsketch_cli.spec.yaml import Fields

    ball = trimesh.creation.icosphere(subdivisions=1, radius=0.3)
    V, F = np.asarray(ball.vertices), np.asarray(ball.faces)
    for edge in (0.2, 0.05, 0.02):  # the estimate is trimesh's own count
        fine, faces = remesh.subdivide_to_size(V, F, max_edge=edge, max_iter=40)
        assert fine_triangles(V, F, edge) == len(faces)
    # a 20 m board of two triangles: cut to 1 cm it would be 8 million (3.7 GB); the pitch
    # grows first, and the cover still holds it
    board = np.array([[-10, -10, -1], [10, -10, -1], [10, 10, -1], [-10, 10, -1]], dtype=float)
    corners = np.array([[0, 1, 2], [0, 2, 3]])
    centres, radius = cover(board, corners)
    pitch = 2 * (radius - 1e-3) / (np.sqrt(3) + 1)
    assert pitch > PITCH and fine_triangles(board, corners, PITCH / 2) > MAX_FINE
    assert len(centres) <= MAX_SPHERES
    samples = np.random.default_rng(5).uniform(-10, 10, size=(2000, 3)) * [1, 1, 0] + [0, 0, -1]
    gaps = np.linalg.norm(samples[:, None] - centres[None], axis=-1).min(axis=1)
    assert gaps.max() <= radius
    budget = MeshBudget(spheres=8, triangles=MAX_TRIANGLES_IN_ALL)
    fields = Fields({"obstacles": [{}, {}]}, {"obstacles[1].file": 7}, "scene.yaml")
    budget.take(fields, "obstacles[0].file", MAX_TRIANGLES_IN_ALL - 10)
    with pytest.raises(ProblemError, match=r"scene.yaml:7: `obstacles\[1\].file`.*1000000"):
        budget.take(fields, "obstacles[1].file", 11)
