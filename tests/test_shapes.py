"""World shapes with poses (issue 31, deliverable 3): the turned box, the cylinder and the
capsule, their exact distances against facts known without their code, their barriers'
jets against differences, their parse errors as one-line messages, their round trip
through a result file and the figures, ``scene: FILE`` in both of its forms (the problem
file's and MoveIt's PlanningScene), and the robot's barrier falling back to numpy where its
C code does not know a shape.  The registry-wide checks are tests/contract/test_obstacles.py's.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from motionsketch_cli.cli.app import app
from motionsketch_cli.load import load_problem, problem_from_text
from motionsketch_cli.spec import poses
from motionsketch_cli.spec.obstacles import Box, Capsule, Cylinder, Obstacle
from motionsketch_cli.spec.scene import SCENE_SUFFIX

from .conftest import PROBLEMS
from .helpers import differences

XYZ = {"coords": (0, 1, 2), "coord_names": ("x", "y", "z")}
rng = np.random.default_rng(31)


def quaternion_about(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.array([*(np.sin(angle / 2) * axis), np.cos(angle / 2)])


Q = quaternion_about([1, 2, -0.5], 0.9)
R = poses.rotation(Q)


def check_jet(shape, y):
    g, grad, hess = shape.jet(y)
    np.testing.assert_allclose(g, np.asarray(shape.g(list(y.T))), rtol=1e-12, atol=1e-12)
    for exact, f in ((grad, lambda z: shape.jet(z)[0]), (hess, lambda z: shape.jet(z)[1])):
        expected = differences(f, y)
        assert np.abs(exact - expected).max() <= 1e-6 * np.abs(expected).max()


# -- the rotation -----------------------------------------------------------------------

def test_rotation_of_a_quaternion():
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R @ [1, 2, -0.5], [1, 2, -0.5], atol=1e-15)  # its axis stays
    # 90 degrees about z takes x to y (qw last, ROS's order)
    np.testing.assert_allclose(poses.rotation([0, 0, np.sqrt(0.5), np.sqrt(0.5)]) @ [1, 0, 0],
                               [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(poses.rotation(poses.quaternion(R)), R, atol=1e-15)
    P = poses.rotation(quaternion_about([0, 1, 1], 0.3))
    np.testing.assert_allclose(poses.rotation(poses.product(poses.quaternion(P), Q)), P @ R,
                               atol=1e-15)
    assert poses.unit_error(Q) is None and "norm 1.01" in poses.unit_error(Q * 1.01)


# -- the turned box ---------------------------------------------------------------------

def turned_box(margin=0.0, q=Q):
    center, size = np.array([0.3, -0.2, 0.5]), np.array([0.4, 0.2, 0.6])
    return Box(**XYZ, margin=margin, lower=center - size / 2, upper=center + size / 2,
               orientation=np.asarray(q, float))


def test_turned_box_distance_at_known_points():
    box = turned_box()
    c = np.array([0.3, -0.2, 0.5])  # half-widths (0.2, 0.1, 0.3)

    def world(z):  # box coordinates -> world
        return c + R @ np.asarray(z, float)

    cases = [
        ([0, 0, 0], -0.1),                      # the centre: the nearest face is y's
        ([0.2, 0, 0], 0.0), ([0, -0.1, 0.1], 0.0), ([0.2, 0.1, 0.3], 0.0),  # face, edge, corner
        ([0.25, 0, 0], 0.05), ([0, 0, -0.42], 0.12),                         # off faces
        ([0.23, 0.14, 0], 0.05),                # off an edge: hypot(0.03, 0.04)
        ([0.22, -0.12, 0.31], 0.03),            # off a corner: |(0.02, 0.02, 0.01)|
        ([0.15, 0.0, 0.0], -0.05), ([0.1, 0.08, 0.2], -0.02),               # inside
    ]
    for z, expected in cases:
        assert float(box.distance(world(z))) == pytest.approx(expected, abs=1e-14), z
    # the margin inflates the half-widths
    assert float(turned_box(0.01).distance(world([0.25, 0, 0]))) == pytest.approx(0.04)


def test_turned_box_is_the_aligned_box_with_its_points_turned():
    box = turned_box(margin=0.02)
    aligned = Box(**XYZ, margin=0.02, lower=np.array([-0.2, -0.1, -0.3]),
                  upper=np.array([0.2, 0.1, 0.3]))
    z = rng.uniform(-0.6, 0.6, (500, 3))
    y = np.array([0.3, -0.2, 0.5]) + z @ R.T
    np.testing.assert_allclose(box.distance(y), aligned.distance(z), atol=1e-14)
    g, grad, hess = box.jet(y)
    g0, grad0, hess0 = aligned.jet(z)
    np.testing.assert_allclose(g, g0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(grad, grad0 @ R.T, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(hess, R @ hess0 @ R.T, rtol=1e-10, atol=1e-10)


def test_the_identity_orientation_is_the_aligned_box_to_the_bit():
    text = ("obstacles:\n  - {type: box, coords: [x, y, z], lower: [0, 0, 0], "
            "upper: [0.5, 0.2, 0.4], margin: 0.02%s}\n")
    from motionsketch_cli.spec import sections
    from motionsketch_cli.spec.yaml import Fields, read_yaml

    def parse(extra):
        data, lines = read_yaml(text % extra, "<t>")
        return sections.obstacles(Fields(data, lines, "<t>"), ("x", "y", "z"), {})[0]

    plain, same = parse(""), parse(", orientation: [0, 0, 0, 1]")
    assert plain.orientation is None and same.orientation is None and plain == same
    y = rng.uniform(-0.5, 1.0, (50, 3))
    for a, b in zip(plain.jet(y), Box(**XYZ, margin=0.02, lower=np.zeros(3),
                                      upper=np.array([0.5, 0.2, 0.4])).jet(y), strict=True):
        np.testing.assert_array_equal(a, b)
    # today's superellipse, written out
    z = (y - [0.25, 0.1, 0.2]) / ([0.25, 0.1, 0.2] + np.array(0.02))
    np.testing.assert_allclose(plain.jet(y)[0], (z**8).sum(axis=-1) / 3 - 1, rtol=1e-13)


# -- the cylinder -----------------------------------------------------------------------

def cylinder(margin=0.0):
    return Cylinder(**XYZ, margin=margin, center=np.array([0.1, 0.2, -0.3]), radius=0.2,
                    length=0.8, orientation=Q)


def test_cylinder_distance_at_known_points():
    cyl = cylinder()
    c, e = np.array([0.1, 0.2, -0.3]), R[:, 2]
    u, v = R[:, 0], R[:, 1]

    def at(t, rho, phi=0.7):
        return c + t * e + rho * (np.cos(phi) * u + np.sin(phi) * v)

    cases = [(0, 0, -0.2), (0.1, 0.05, -0.15), (0.35, 0.1, -0.05),         # inside
             (0, 0.2, 0.0), (0.4, 0.1, 0.0), (-0.4, 0.2, 0.0),             # side, cap, rim
             (0, 0.5, 0.3), (0.7, 0.1, 0.3), (-0.43, 0.24, 0.05)]          # off side, cap, rim
    for t, rho, expected in cases:
        for phi in (0.0, 0.7, 4.0):  # round about its axis
            assert float(cyl.distance(at(t, rho, phi))) == pytest.approx(expected, abs=1e-14)
    assert float(cylinder(0.05).distance(at(0.7, 0.1))) == pytest.approx(0.25)
    # the axis is the turned z (MoveIt's): the default orientation stands it along z
    upright = dataclasses.replace(cyl, orientation=np.array(poses.IDENTITY))
    assert float(upright.distance(c + [0, 0, 0.6])) == pytest.approx(0.2)
    assert float(upright.distance(c + [0.5, 0, 0])) == pytest.approx(0.3)


def test_cylinder_barrier_contains_it_and_passes_its_rims():
    cyl = cylinder(margin=0.01)
    y = cyl.center + rng.uniform(-0.8, 0.8, (4000, 3))
    g, d = cyl.jet(y)[0], cyl.distance(y)
    assert (g[d < 0] < 0).all() and (d[g > 0] > 0).all()
    rim = np.vstack(cyl.rims())
    np.testing.assert_allclose(cyl.jet(rim)[0], 0.0, atol=1e-12)
    check_jet(cyl, y[:40])


# -- the capsule ------------------------------------------------------------------------

def test_capsule_distance_at_known_points():
    a, b = np.array([0.0, 0.1, 0.2]), np.array([0.6, 0.1, 0.2 + 0.8])  # length 1
    cap = Capsule(**XYZ, a=a, b=b, radius=0.1)
    e = (b - a) / 1.0
    n = np.cross(e, [0, 1, 0])
    n /= np.linalg.norm(n)
    cases = [((a + b) / 2, -0.1), (a + 0.3 * e + 0.04 * n, -0.06),
             (a + 0.5 * e + 0.1 * n, 0.0), (b + 0.1 * e, 0.0), (a - 0.1 * n, 0.0),
             (b + 0.4 * e, 0.3), (a + 0.5 * e + 0.45 * n, 0.35),
             (a - 0.3 * e + 0.4 * n, 0.4)]   # beyond the end: |(-0.3, 0.4)| - 0.1
    for y, expected in cases:
        assert float(cap.distance(y)) == pytest.approx(expected, abs=1e-14)
    g, d = cap.jet(points := a + rng.uniform(-0.6, 1.4, (4000, 3)))[0], cap.distance(points)
    assert (g[d < 0] < 0).all() and (d[g > 0] > 0).all()
    check_jet(cap, points[:40])
    # the pose form: centre, length along the turned z
    q = json.dumps(poses.quaternion(_turning([0, 0, 1], e)).tolist())
    posed = problem_obstacle("{type: capsule, center: [0.3, 0.1, 0.6], length: 1, "
                             f"radius: 0.1, orientation: {q}}}")
    np.testing.assert_allclose(posed.a, a, atol=1e-12)
    np.testing.assert_allclose(posed.b, b, atol=1e-12)


def _turning(u, v):
    """A rotation taking the unit u to the unit v."""
    u, v = np.asarray(u, float), np.asarray(v, float)
    axis = np.cross(u, v)
    s, c = np.linalg.norm(axis), u @ v
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + K + K @ K * (1 - c) / s**2


def test_a_capsule_in_the_plane_is_a_stadium():
    cap = Capsule(coords=(0, 1), coord_names=("x", "y"), margin=0.05, a=np.zeros(2),
                  b=np.array([1.0, 0.0]), radius=0.2)
    assert float(cap.distance(np.array([0.5, 0.25]))) == pytest.approx(0.0)
    assert float(cap.distance(np.array([1.5, 0.0]))) == pytest.approx(0.25)
    check_jet(cap, rng.uniform(-0.5, 1.5, (40, 2)))


# -- the problem file: parse errors, one line with the field and its line ---------------

ARM = """\
name: shapes
state: [x, y, z]
vector_fields:
  a: [1, 0, 0]
  b: [0, 1, 0]
  c: [0, 0, 1]
start: {x: -1, y: -1, z: -1}
goal: {x: 1, y: 1, z: 1}
sketch: {x: -1 + 2*t + 0.5*sin(pi*t), y: -1 + 2*t - 0.5*sin(pi*t), z: -1 + 2*t}
solver: {points: 40}
obstacles:
  - %s
"""


def problem_obstacle(item: str) -> Obstacle:
    return problem_from_text(ARM % ("{coords: [x, y, z], " + item[1:]), "shapes.yaml"
                             ).obstacles[0]


def check_one_line(tmp_path, text, field, line, *words, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(text)
    result = CliRunner().invoke(app, ["check", str(path)], catch_exceptions=False)
    assert result.exit_code == 2, result.output
    out = result.output.strip()
    assert len(out.splitlines()) == 1, out
    assert f":{line}:" in out and f"`{field}`" in out, out
    for word in words:
        assert word in out, out
    return out


@pytest.mark.parametrize(("item", "field", "words"), [
    ("{type: box, center: [0, 0, 0], size: [0.2, -0.1, 0.2]}", "obstacles[0].size[1]",
     ("positive",)),
    ("{type: box, center: [0, 0, .nan], size: [0.2, 0.1, 0.2]}", "obstacles[0].center[2]", ()),
    ("{type: box, center: [0, 0, 0], size: [0.2, 0.1, 0.2], orientation: [0, 0, 0.1, 1]}",
     "obstacles[0].orientation", ("unit quaternion", "1.00498756")),
    ("{type: box, center: [0, 0, 0], size: [1, 1, 1], orientation: [0, 0, 0, .nan]}",
     "obstacles[0].orientation[3]", ()),
    ("{type: box, center: [0, 0, 0], size: [1, 1, 1], lower: [0, 0, 0]}", "obstacles[0]",
     ("not both",)),
    ("{type: cylinder, center: [0, 0, 0], radius: -0.1, length: 1}", "obstacles[0].radius",
     ("positive",)),
    ("{type: cylinder, center: [0, 0, 0], radius: 0.1, length: .nan}", "obstacles[0].length",
     ()),
    ("{type: cylinder, center: [0, 0, 0], radius: 0.1, length: 1, orientation: [1, 1, 0, 0]}",
     "obstacles[0].orientation", ("unit quaternion",)),
    ("{type: capsule, a: [0, 0, 0], b: [0, 0, 0], radius: 0.1}", "obstacles[0].b",
     ("sphere",)),
    ("{type: capsule, a: [0, 0, 0], center: [0, 0, 0], length: 1, radius: 0.1}",
     "obstacles[0]", ("not both",)),
])
def test_bad_shapes_are_one_line_errors(tmp_path, item, field, words):
    check_one_line(tmp_path, ARM % ("{coords: [x, y, z], " + item[1:]), field, 12, *words)


def test_a_cylinder_needs_3_coordinates(tmp_path):
    text = ARM.replace("[x, y, z]\n", "[x, y, z]\n", 1) % (
        "{type: cylinder, coords: [x, y], center: [0, 0], radius: 0.1, length: 1}")
    check_one_line(tmp_path, text, "obstacles[0].coords", 12, "3 coordinates")


# -- symbolic problems: the new shapes in the barrier's sympy expression -----------------

@pytest.mark.parametrize("item", [
    "{type: box, center: [0, 0, 0], size: [0.4, 0.3, 0.5], orientation: "
    + json.dumps(Q.tolist()) + "}",
    "{type: cylinder, center: [0, 0, 0], radius: 0.2, length: 0.6, orientation: "
    + json.dumps(Q.tolist()) + "}",
    "{type: capsule, a: [-0.1, 0, 0], b: [0.1, 0.1, 0], radius: 0.2}",
])
def test_symbolic_barrier_of_the_new_shapes(item):
    from motionsketch_cli.load import compile_problem

    problem = problem_from_text(ARM % ("{coords: [x, y, z], " + item[1:]), "shapes.yaml")
    model = compile_problem(problem)
    assert model.has_barrier
    x = problem.sketch(np.linspace(0.1, 0.9, 5))
    b = model.barrier(x)[0]
    g = problem.obstacles[0].jet(x)[0]
    np.testing.assert_allclose(b, 1 + 1 / g**2, rtol=1e-10)


# -- the result file and the figures ----------------------------------------------------

def test_round_trip_of_the_new_shapes_through_to_dict():
    for shape in (turned_box(0.01), cylinder(0.02),
                  Capsule(**XYZ, a=np.zeros(3), b=np.ones(3), radius=0.1)):
        values = json.loads(json.dumps({k: v.tolist() if isinstance(v, np.ndarray) else v
                                        for k, v in shape.to_dict().items()}))
        again = Obstacle.from_dict(values, ("x", "y", "z"))
        assert again == shape and hash(again) == hash(shape)
        assert again != dataclasses.replace(shape, margin=shape.margin + 0.1)


@pytest.mark.slow
def test_panda_scene_writes_reads_and_draws_its_shapes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    result = runner.invoke(app, ["solve", str(PROBLEMS / "panda_scene.yaml")],
                           catch_exceptions=False)
    assert result.exit_code == 0, result.output
    from motionsketch_cli.io.store import read_result

    stored = read_result(tmp_path / "results" / "panda_scene.h5")
    shapes = [o.shape for o in load_problem(PROBLEMS / "panda_scene.yaml").obstacles]
    assert list(stored.workspace_obstacles) == shapes
    assert [o.type for o in shapes] == ["box", "cylinder"] and shapes[0].orientation is not None
    result = runner.invoke(app, ["plot", "results/panda_scene.h5", "-o", "fig.png"],
                           catch_exceptions=False)
    assert result.exit_code == 0 and (tmp_path / "fig.png").stat().st_size > 10_000


# -- scene: FILE ------------------------------------------------------------------------

def copy_scene(tmp_path, scene_text=None, problem_text=None):
    """panda_scene's two files in tmp_path, optionally edited."""
    problem = problem_text or (PROBLEMS / "panda_scene.yaml").read_text()
    (tmp_path / "panda_scene.yaml").write_text(problem)
    scene = scene_text or (PROBLEMS / f"panda_scene{SCENE_SUFFIX}").read_text()
    (tmp_path / f"panda_scene{SCENE_SUFFIX}").write_text(scene)
    return tmp_path / "panda_scene.yaml"


def test_the_moveit_scene_is_the_obstacles_written_out(tmp_path):
    moveit = load_problem(PROBLEMS / "panda_scene.yaml").obstacles
    box, post = (o.shape for o in moveit)
    assert all(o.frames == ("panda_hand_tcp",) for o in moveit)
    np.testing.assert_allclose((box.lower + box.upper) / 2, [0.385, 0.12, 0.487])
    np.testing.assert_allclose(box.upper - box.lower, [0.06, 0.08, 0.1])
    assert (post.radius, post.length) == (0.015, 0.3)  # [height, radius]
    q = json.dumps(box.orientation.tolist())
    ours = ("frames: [panda_hand_tcp]\nobstacles:\n"
            f"  - {{type: box, center: [0.385, 0.12, 0.487], size: [0.06, 0.08, 0.1], "
            f"orientation: {q}}}\n"
            "  - {type: cylinder, center: [0.296, 0.25, 0.45], radius: 0.015, length: 0.3}\n")
    path = copy_scene(tmp_path, scene_text=ours)
    same = load_problem(path).obstacles
    assert [o.shape for o in same] == [o.shape for o in moveit]
    # the problem's own obstacles come first, the scene's after them
    text = path.read_text() + ("obstacles:\n  - {type: sphere, center: [0.2, 0.5, 0.49], "
                               "radius: 0.01, frames: [panda_hand_tcp]}\n")
    path.write_text(text)
    merged = load_problem(path).obstacles
    assert [o.type for o in merged] == ["sphere", "box", "cylinder"]


def test_a_scene_in_a_fixed_robot_frame_is_placed_in_the_world(tmp_path):
    # panda_link0 is the world here; panda_link1 turns with joint 1 (refused); hand's frame
    # unknown to the robot (refused)
    scene = (PROBLEMS / f"panda_scene{SCENE_SUFFIX}").read_text()
    for frame, ok in (("world", True), ("", True), ("panda_link0", True),
                      ("panda_link1", False), ("gripper_cam", False)):
        path = copy_scene(tmp_path, scene_text=scene.replace("frame_id: panda_link0",
                                                             f"frame_id: '{frame}'"))
        if ok:
            assert load_problem(path).obstacles[0].shape == \
                load_problem(PROBLEMS / "panda_scene.yaml").obstacles[0].shape
        else:
            out = check_one_line(tmp_path, path.read_text(),
                                 "world.collision_objects[0].header.frame_id", 11,
                                 "moves with the joints" if frame == "panda_link1"
                                 else "which the robot lacks", name="panda_scene.yaml")
            assert SCENE_SUFFIX in out  # located in the scene file


@pytest.mark.parametrize(("old", "new", "field", "words"), [
    ("primitives:\n        - {type: box,", "meshes: [{vertices: [], triangles: []}]\n"
     "      mesh_poses: [{position: {x: 0, y: 0, z: 0}, orientation: {x: 0, y: 0, z: 0, w: 1}}]"
     "\n      primitives:\n        - {type: box,",
     "world.collision_objects[0].meshes[0].vertices", ("4 to 100000 vertices",)),
    ("primitives:\n        - {type: box,", "meshes: [{vertices: []}]\n      primitives:\n"
     "        - {type: box,", "world.collision_objects[0]", ("as many `mesh_poses`",)),
    ("primitives:\n        - {type: box,", "planes: [{coef: [0, 0, 1, 0]}]\n      primitives:\n"
     "        - {type: box,", "world.collision_objects[0].planes", ("not supported yet",)),
    ("{type: box, dimensions: [0.06, 0.08, 0.1]}", "{type: cone, dimensions: [0.1, 0.1]}",
     "world.collision_objects[0].primitives[0].type", ("cone", "not supported yet")),
    ("dimensions: [0.3, 0.015]", "dimensions: [0.015]",
     "world.collision_objects[1].primitives[0].dimensions", ("[height, radius]",)),
    ("dimensions: [0.06, 0.08, 0.1]", "dimensions: [0.06, -0.08, 0.1]",
     "world.collision_objects[0].primitives[0].dimensions[1]", ("positive",)),
    ("dimensions: [0.06, 0.08, 0.1]", "dimensions: [0.06, .nan, 0.1]",
     "world.collision_objects[0].primitives[0].dimensions[1]", ()),
    ("w: 0.9512512", "w: 0.99",
     "world.collision_objects[0].primitive_poses[0].orientation", ("unit quaternion",)),
    ("frames: [panda_hand_tcp]", "frames: [panda_toe]", "frames[0]", ("not a frame",)),
    # no frames: the scene is kept from the Panda's collision spheres, and its goal puts the
    # hand's spheres into the post
    ("frames: [panda_hand_tcp]\n", "", "world.collision_objects[1].primitives[0]",
     ("`goal` lies inside", "panda_hand/sphere")),
])
def test_bad_scenes_are_one_line_errors_in_the_scene_file(tmp_path, old, new, field, words):
    scene = (PROBLEMS / f"panda_scene{SCENE_SUFFIX}").read_text()
    assert old in scene
    edited = scene.replace(old, new, 1)
    copy_scene(tmp_path, scene_text=edited)
    result = CliRunner().invoke(app, ["check", str(tmp_path / "panda_scene.yaml")],
                                catch_exceptions=False)
    out = result.output.strip()
    assert result.exit_code == 2 and len(out.splitlines()) == 1, out
    assert f"panda_scene{SCENE_SUFFIX}:" in out and f"`{field}`" in out, out
    assert re.search(r"\.scene\.yaml:\d+:", out), out  # with its line in the scene file
    for word in words:
        assert word in out, out


def test_scene_files_are_read_safely(tmp_path):
    problem = (PROBLEMS / "panda_scene.yaml").read_text()
    outside = tmp_path / "outside"
    outside.mkdir()
    (tmp_path / "elsewhere.scene.yaml").write_text("obstacles: []\n")
    for scene, words in (("../elsewhere.scene.yaml", "outside the problem file's folder"),
                         ("missing.scene.yaml", "cannot read"),
                         ("/dev/zero", "outside")):
        check_one_line(outside, problem.replace("scene: panda_scene.scene.yaml",
                                                f"scene: {scene}"), "scene", 19, words,
                       name="panda_scene.yaml")
    big = "obstacles:\n" + "# padding\n" * 200_000
    (outside / "big.scene.yaml").write_text(big)
    check_one_line(outside, problem.replace("panda_scene.scene.yaml", "big.scene.yaml"),
                   "scene", 19, "larger than", name="panda_scene.yaml")


def test_a_symbolic_problem_refuses_a_moveit_scene_and_reads_its_own_form(tmp_path):
    shutil.copy(PROBLEMS / f"panda_scene{SCENE_SUFFIX}", tmp_path / f"s{SCENE_SUFFIX}")
    text = ARM.replace("obstacles:\n  - %s\n", f"scene: s{SCENE_SUFFIX}\n")
    check_one_line(tmp_path, text, "scene", 11, "only a robot problem")
    (tmp_path / f"s{SCENE_SUFFIX}").write_text(
        "obstacles:\n  - {type: capsule, coords: [x, y, z], a: [-0.2, 0, 0], b: [0.2, 0, 0], "
        "radius: 0.1}\n")
    (tmp_path / "ok.yaml").write_text(text)
    (capsule,) = load_problem(tmp_path / "ok.yaml").obstacles
    assert capsule.type == "capsule" and capsule.radius == 0.1


# -- the robot's barrier: C where it knows the shapes, numpy otherwise ----------------------

def test_the_robot_barrier_falls_back_to_numpy_for_shapes_c_does_not_know():
    from motionsketch_cli.load import compile_problem
    from motionsketch_cli.spec.settings import native_options

    problem = load_problem(PROBLEMS / "panda_scene.yaml")
    model = compile_problem(problem, native=native_options())
    code = model.native_code
    if code is None:
        pytest.skip("no C compiler")
    assert not code.has_barrier  # a turned box and a cylinder: not robot.c's
    x = problem.sketch(np.linspace(0.1, 0.9, 6))
    for mine, numpy_ in zip(model.barrier(x), model._numpy_barrier(x), strict=True):
        np.testing.assert_array_equal(mine, numpy_)
    # spheres and axis-aligned boxes keep the C barrier, to rounding the numpy one's
    text = (PROBLEMS / "panda_obstacle.yaml").read_text() + (
        "  - {type: box, center: [0.5, 0.15, 0.3], size: [0.05, 0.05, 0.05], "
        "orientation: [0, 0, 0, 1], frames: [panda_hand_tcp]}\n")
    aligned = problem_from_text(text, str(PROBLEMS / "panda_obstacle_box.yaml"))
    model = compile_problem(aligned, native=native_options())
    assert model.native_code.has_barrier
    x = aligned.sketch(np.linspace(0.1, 0.9, 6))
    for mine, numpy_ in zip(model.barrier(x), model._numpy_barrier(x), strict=True):
        np.testing.assert_allclose(mine, numpy_, rtol=1e-12, atol=1e-12)


def test_a_margin_grows_a_box_and_a_cylinder_by_a_ball():
    # a sphere of radius m about a point clears the shape exactly where the distance to the
    # shape grown by m (its Minkowski sum with the ball: edges and corners rounded) is
    # positive: beyond a corner that is |p - corner| - m, not the sharp box's distance
    m = 0.05
    box = Box(coords=(0, 1, 2), coord_names=("x", "y", "z"), margin=m,
              lower=np.zeros(3), upper=np.ones(3))
    corner = np.ones(3) + 0.03 / np.sqrt(3)  # 3 cm from the corner along its diagonal
    assert box.distance(corner[None])[0] == pytest.approx(0.03 - m, abs=1e-15)
    sharp = poses.box_distance(corner[None], -m * np.ones(3), (1 + m) * np.ones(3))[0]
    assert sharp < box.distance(corner[None])[0]  # the sharp box reaches (sqrt 3 - 1) m past
    turned = dataclasses.replace(box, orientation=np.array([0, 0, np.sin(0.3), np.cos(0.3)]))
    centre = np.full(3, 0.5)
    R = poses.rotation(turned.orientation)
    assert turned.distance((centre + R @ (corner - centre))[None])[0] == \
        pytest.approx(0.03 - m, abs=1e-14)
    cylinder = Cylinder(coords=(0, 1, 2), coord_names=("x", "y", "z"), margin=m,
                        center=np.zeros(3), radius=0.2, length=0.4,
                        orientation=np.array(poses.IDENTITY))
    rim = np.array([0.2 + 0.03 / np.sqrt(2), 0.0, 0.2 + 0.03 / np.sqrt(2)])
    assert cylinder.distance(rim[None])[0] == pytest.approx(0.03 - m, abs=1e-15)
    assert cylinder.distance(np.array([[0.0, 0.0, 0.3]]))[0] == pytest.approx(0.1 - m)
