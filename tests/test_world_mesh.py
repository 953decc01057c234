"""Triangle meshes in the world (issue 31, deliverable 3; :mod:`backends.pinocchio.worldmesh`):
a mesh obstacle, from an STL/OBJ file or a MoveIt scene's inline triangles, kept out by a cover
of spheres.

Checked against independent facts: the cover holds every vertex and surface sample of the mesh
and reaches no farther than its bound; a box given as a mesh is kept clear of by the delivered
path when measured to the exact box, and so does the tool's own measure of the mesh; bad
meshes are one located line each.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")
trimesh = pytest.importorskip("trimesh")

from motionsketch_cli import load_problem, problem_from_text  # noqa: E402
from motionsketch_cli.backends.pinocchio.worldmesh import MAX_SPHERES, cover  # noqa: E402
from motionsketch_cli.errors import ProblemError  # noqa: E402

from .helpers import assert_one_line, cli  # noqa: E402


def _covered(points: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    gaps = np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=-1) - radius
    return gaps.min(axis=1)


@pytest.mark.parametrize("make", ["box", "icosphere", "board"])
def test_the_cover_holds_the_whole_surface_within_its_reach(make):
    mesh = {"box": lambda: trimesh.creation.box(extents=(0.06, 0.06, 0.8)),
            "icosphere": lambda: trimesh.creation.icosphere(radius=0.15),
            "board": lambda: trimesh.creation.box(extents=(1.2, 0.8, 0.02))}[make]()
    centres, radius = cover(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    assert 1 <= len(centres) <= MAX_SPHERES
    samples, _ = trimesh.sample.sample_surface(mesh, 20000, seed=1)
    points = np.vstack([mesh.vertices, samples])
    assert _covered(points, centres, radius).max() <= 0  # every point in some sphere
    # and no sphere reaches farther than the bound from the surface: its centre within
    # sqrt 3 p / 2 of it, p the pitch (radius = (sqrt 3 + 1) p / 2, rounded up to 1 mm)
    pitch = 2 * (radius - 1e-3) / (np.sqrt(3) + 1)
    if make == "icosphere":  # to the dense samples (about 4 mm apart)
        distance = -_covered(centres, samples, 0.0)
        slack = 5e-3
    else:  # to the box's faces, exactly
        half = np.asarray(mesh.extents) / 2
        q = np.abs(centres - np.asarray(mesh.bounds).mean(axis=0)) - half
        distance = np.abs(np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1),
                                                                               0))
        slack = 1e-9
    assert np.abs(distance).max() <= np.sqrt(3) / 2 * pitch + slack


POST = """name: panda_post_mesh
robot: {{model: panda, locked: {{panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}}}}
start: [-1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
goal: [1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
obstacles:
  - {{type: mesh, {mesh}}}
metric: {{barrier: {{form: distance}}}}
"""


@pytest.fixture(scope="module")
def post_stl(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mesh")
    trimesh.creation.box(extents=(0.06, 0.06, 0.8)).export(folder / "post.stl")
    return folder


def test_a_post_given_as_a_mesh_is_kept_clear_of(post_stl):
    pytest.importorskip("ompl")
    from motionsketch_cli import solve
    from motionsketch_cli.backends.pinocchio.checker import Checker
    from motionsketch_cli.spec.obstacles import Box, FrameObstacle
    from motionsketch_cli.status import Status

    path = post_stl / "post.yaml"
    path.write_text(POST.format(mesh="file: post.stl, center: [0.5, 0.0, 0.4]"))
    problem = load_problem(path)
    assert problem.system.plan is not None  # the straight sweep meets the post's cover
    solution = solve(problem)
    assert solution.status is Status.FINISHED, solution.message
    # the delivered path against the exact box the mesh is, apart from the tool's own numbers
    box = Box(coords=(0, 1, 2), coord_names=("x", "y", "z"), margin=0.0,
              lower=np.array([0.47, -0.03, 0.0]), upper=np.array([0.53, 0.03, 0.8]))
    body = problem.system.body
    exact = tuple(FrameObstacle(box.__class__(**{**box.__dict__, "margin": r}),
                                frames=tuple(f for f, s in zip(body.frames, body.spheres,
                                                               strict=True) if s.radius == r),
                                positions=None)
                  for r in sorted({s.radius for s in body.spheres}))
    x = solution.delivered.followed
    s = np.linspace(0, 1, 17)[:-1, None, None]
    dense = (x[:-1] + s * (x[1:] - x[:-1])).reshape(-1, x.shape[1])
    truth = Checker(problem.system.kinematics, exact, None).clearance(dense).min()
    assert truth > 0
    # measured by the tool against the mesh itself (STL's float32 vertices: 1e-6)
    assert abs(truth - solution.model.exact_clearance(dense)[0]) < 1e-6
    assert solution.delivered.errors.min_clearance <= truth + 1e-3  # another dense grid


def test_a_moveit_scene_mesh_becomes_a_mesh_obstacle(tmp_path, capsys):
    box = trimesh.creation.box(extents=(0.06, 0.06, 0.8))
    vertices = ", ".join(f"{{x: {x:.3f}, y: {y:.3f}, z: {z:.3f}}}" for x, y, z in box.vertices)
    triangles = ", ".join(f"{{vertex_indices: [{a}, {b}, {c}]}}" for a, b, c in box.faces)
    (tmp_path / "post.scene.yaml").write_text(f"""world:
  collision_objects:
    - id: post
      header: {{frame_id: world}}
      meshes: [{{vertices: [{vertices}], triangles: [{triangles}]}}]
      mesh_poses:
        - {{position: {{x: 0.5, y: 0.0, z: 0.4}}, orientation: {{x: 0, y: 0, z: 0, w: 1}}}}
""")
    text = POST.replace("obstacles:\n  - {{type: mesh, {mesh}}}\n", "scene: post.scene.yaml\n")
    (tmp_path / "post.yaml").write_text(text.format())
    problem = load_problem(tmp_path / "post.yaml")
    from_file = tmp_path / "file"
    from_file.mkdir()
    box.export(from_file / "post.stl")
    (from_file / "post.yaml").write_text(POST.format(mesh="file: post.stl, center: [0.5, 0.0, "
                                                          "0.4]"))
    same = load_problem(from_file / "post.yaml")
    # a cover of the post at its pose either way (cells on the grid's boundaries may differ)
    samples, _ = trimesh.sample.sample_surface(box, 5000, seed=2)
    samples = samples + [0.5, 0.0, 0.4]
    for loaded in (problem, same):
        spheres = {(tuple(o.shape.center), o.shape.radius) for o in loaded.obstacles
                   if o.shape.margin == min(p.shape.margin for p in loaded.obstacles)}
        centres = np.array([c for c, _ in spheres])
        assert _covered(samples, centres, next(iter(spheres))[1]).max() <= 0
    assert abs(len(problem.obstacles) - len(same.obstacles)) <= 0.1 * len(same.obstacles)
    code, out, _ = cli(capsys, "check", tmp_path / "post.yaml")
    assert code == 0 and "sphere" in out
    # the cover's hundreds of spheres: the first and the last listed, the rest counted
    n = len(problem.obstacles)
    assert f"... {n - 40} more" in out and f"[{n - 1}]" in out and f"[{n - 6}]" not in out


@pytest.mark.parametrize("mesh, field, words", [
    ("file: ../post.stl", "obstacles[0].file", ("outside the problem file's folder",)),
    ("file: 'https://example.org/post.stl'", "obstacles[0].file", ("a URI is not read",)),
    ("file: post.ply", "obstacles[0].file", ("only STL and OBJ",)),
    ("file: junk.stl", "obstacles[0].file", ("mesh `junk.stl`",)),
    ("file: absent.stl", "obstacles[0].file", ("cannot read",)),
    ("file: post.stl, vertices: [[0, 0, 0]]", "obstacles[0]", ("a `file`, or `vertices`",)),
    ("vertices: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, .nan]], triangles: [[0, 1, 2]]",
     "obstacles[0].vertices[3][2]", ()),
    ("vertices: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], triangles: [[0, 1, 7]]",
     "obstacles[0].triangles[0]", ("three vertex indices",)),
    ("file: post.stl, orientation: [0, 0, 0, 2]", "obstacles[0].orientation",
     ("unit quaternion",)),
    ("file: post.stl, scale: -1", "obstacles[0].scale", ()),
    ("file: post.stl, colour: red", "obstacles[0].colour", ()),
])
def test_a_bad_mesh_is_one_located_line(tmp_path, capsys, mesh, field, words):
    trimesh.creation.box(extents=(0.06, 0.06, 0.8)).export(tmp_path / "post.stl")
    (tmp_path / "post.ply").write_bytes(b"ply\n")
    (tmp_path / "junk.stl").write_bytes(b"\x00" * 300)
    folder = tmp_path / "p"
    folder.mkdir()
    for name in ("post.stl", "post.ply", "junk.stl"):
        (folder / name).write_bytes((tmp_path / name).read_bytes())
    path = folder / "bad.yaml"
    path.write_text(POST.format(mesh=mesh))
    with pytest.raises(ProblemError):
        problem_from_text(path.read_text(), str(path))
    code, out, err = cli(capsys, "check", path)
    assert code == 2
    assert_one_line(out, err, "bad.yaml", f"`{field}`", *words)
