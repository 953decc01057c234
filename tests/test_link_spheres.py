"""A robot's collision model as spheres on its links (issue 31): the spheres files, the
URDF's collision primitives covered by spheres, and the spheres as frames of the model.

Expected values: VAMP's own spherized Panda URDF (tests/data/vamp_panda_spherized.urdf,
KavrakiLab/vamp, Apache-2.0), whose collision spheres Pinocchio places itself
(``buildGeomFromUrdf``), against the shipped spheres file on example-robot-data's Panda;
covers checked by sampling the covered shape.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motionsketch_cli.backends.pinocchio.spheres import (
    LinkSphere,
    SpheresError,
    add_frames,
    cover,
    from_curobo,
    from_urdf,
    shipped,
)
from motionsketch_cli.errors import ProblemError

VAMP = Path(__file__).parent / "data" / "vamp_panda_spherized.urdf"


def test_the_shipped_panda_spheres_are_vamps_59():
    spheres = shipped("panda")
    assert len(spheres) == 59
    assert {s.link for s in spheres} >= {f"panda_link{i}" for i in range(8)} | {"panda_hand"}
    assert shipped("ur5") is None


def test_the_shipped_spheres_sit_where_vamps_urdf_puts_them():
    """At random joint values, every sphere's world centre (a frame added to
    example-robot-data's Panda) is where Pinocchio puts VAMP's collision sphere, to 1e-9,
    fingers included (VAMP fixes them open; the file holds them in panda_hand's frame)."""
    pin = pytest.importorskip("pinocchio")
    erd = pytest.importorskip("example_robot_data")
    model = erd.load("panda").model
    ours = shipped("panda")
    names = add_frames(model, ours)
    data = model.createData()
    vamp = pin.buildModelFromUrdf(str(VAMP))
    geometry = pin.buildGeomFromUrdf(vamp, str(VAMP), pin.GeometryType.COLLISION, None,
                                     str(VAMP.parent))
    vdata, gdata = vamp.createData(), geometry.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = pin.randomConfiguration(vamp)
        qe = np.concatenate([q, rng.uniform(0, 0.04, 2)])  # our fingers anywhere
        pin.framesForwardKinematics(model, data, qe)
        pin.updateGeometryPlacements(vamp, vdata, geometry, gdata, q)
        theirs = sorted((tuple(np.round(g.translation, 9)), round(o.geometry.radius, 9))
                        for g, o in zip(gdata.oMg, geometry.geometryObjects, strict=True))
        mine = sorted((tuple(np.round(data.oMf[model.getFrameId(n)].translation, 9)),
                       round(s.radius, 9)) for n, s in zip(names, ours, strict=True))
        assert len(theirs) == len(mine) == 59
        np.testing.assert_allclose(np.array([p for p, _ in mine]),
                                   np.array([p for p, _ in theirs]), atol=1e-9)
        assert [r for _, r in mine] == [r for _, r in theirs]


def test_curobos_form_and_its_nesting():
    spheres = from_curobo({"robot_cfg": {"kinematics": {"collision_spheres": {
        "link1": [{"center": [0, 0, 0.1], "radius": 0.05},
                  {"center": [0, 0, 0.2], "radius": -1}]}}}})  # -1: a disabled sphere
    assert spheres == [LinkSphere("link1", (0.0, 0.0, 0.1), 0.05)]


@pytest.mark.parametrize("data, message", [
    ({}, "collision_spheres"),
    ({"collision_spheres": {"l": [{"center": [0, 0], "radius": 1}]}}, "3 numbers"),
    ({"collision_spheres": {"l": [{"center": [0, 0, "x"], "radius": 1}]}}, "numbers"),
    ({"collision_spheres": {"l": [{"center": [0, 0, 0], "radius": float("nan")}]}}, "finite"),
    ({"collision_spheres": {"l": [{"center": [0, 0, 0], "radius": 0}]}}, "positive"),
    ({"collision_spheres": {"l": [{"centre": [0, 0, 0], "radius": 1}]}}, "expected"),
    ({"collision_spheres": {"l": {"center": [0, 0, 0]}}}, "list"),
])
def test_a_bad_spheres_file_is_one_message(data, message):
    with pytest.raises(SpheresError, match=message):
        from_curobo(data)


def _inside_union(points: np.ndarray, spheres) -> np.ndarray:
    d = np.min([np.linalg.norm(points - c, axis=1) - r for c, r in spheres], axis=0)
    return d <= 1e-12


@pytest.mark.parametrize("kind, size", [
    ("box", {"size": [0.4, 0.1, 0.06]}), ("box", {"size": [0.05, 0.05, 0.05]}),
    ("cylinder", {"radius": 0.05, "length": 0.3}), ("capsule", {"radius": 0.04, "length": 0.2}),
])
def test_a_cover_contains_its_shape(kind, size):
    """Points sampled in the shape (a rotated, shifted one) are inside the union of its
    spheres; the cover bulges out by at most sqrt(2) - 1 of the cross-section."""
    rng = np.random.default_rng(5)
    angle = 0.7
    R = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0],
                  [0, 0, 1]])
    origin = np.array([0.1, -0.2, 0.3])
    spheres = cover(kind, size, origin, R)
    u = rng.uniform(-1, 1, (4000, 3))
    if kind == "box":
        local = u * np.asarray(size["size"]) / 2
    else:
        r, L = size["radius"], size["length"]
        disc = u[:, :2] / np.maximum(1, np.linalg.norm(u[:, :2], axis=1))[:, None]
        local = np.column_stack([r * disc, u[:, 2] * L / 2])
        if kind == "capsule":  # and its caps: points within r of the axis' ends
            ball = u / np.maximum(1, np.linalg.norm(u, axis=1))[:, None] * r
            local = np.vstack([local, ball + [0, 0, L / 2], ball - [0, 0, L / 2]])
    assert _inside_union(origin + local @ R.T, spheres).all()
    if kind != "box":
        assert all(r <= size["radius"] * np.sqrt(2) + 1e-12 for _, r in spheres)


URDF = """<?xml version="1.0"?>
<robot name="r">
  <link name="base"><collision><origin xyz="0 0 0.1"/><geometry><sphere radius="0.1"/>
  </geometry></collision></link>
  <link name="arm"><collision><origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
    <geometry><cylinder radius="0.05" length="0.4"/></geometry></collision>
    <collision><geometry><mesh filename="arm.stl"/></geometry></collision></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_a_urdfs_collision_primitives_become_spheres_and_meshes_are_counted():
    spheres, meshes = from_urdf(URDF)
    assert meshes == 1
    assert spheres[0] == LinkSphere("base", (0.0, 0.0, 0.1), 0.1)
    arm = [s for s in spheres if s.link == "arm"]
    assert len(arm) == 4  # ceil(0.4 / 0.1)
    # the cylinder's axis is the rotated z: along x, from 0 to 0.4
    xs = sorted(s.center[0] for s in arm)
    np.testing.assert_allclose(xs, [0.05, 0.15, 0.25, 0.35], atol=1e-12)
    assert all(abs(s.center[2]) < 1e-12 for s in arm)


def test_a_sphere_on_a_link_the_robot_lacks_is_refused():
    erd = pytest.importorskip("example_robot_data")
    with pytest.raises(SpheresError, match="no link `nowhere`"):
        add_frames(erd.load("panda").model, [LinkSphere("nowhere", (0, 0, 0), 0.1)])


PANDA_AROUND = """\
name: panda_around
robot:
  model: panda
  locked: {{panda_finger_joint1: 0, panda_finger_joint2: 0}}
start: {{panda_joint1: 0, panda_joint2: -pi/4, panda_joint3: 0, panda_joint4: -3*pi/4,
        panda_joint5: 0, panda_joint6: pi/2, panda_joint7: pi/4}}
goal: {{panda_joint1: 1.2, panda_joint2: 0.3, panda_joint3: -0.5, panda_joint4: -1.8,
       panda_joint5: 0.4, panda_joint6: 2.0, panda_joint7: -0.3}}
metric: {{barrier: {{c: {c}, p: 2}}}}
obstacles:
  - {{type: sphere, center: [{x}, {y}, {z}], radius: 0.05}}
solver: {{points: 60, method: steady}}
"""


def _world_spheres(problem, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every collision sphere's world centre at the joint values q (B, n), by Pinocchio on a
    model of its own (example-robot-data's Panda, the spheres added afresh): (B, S, 3), (S,)."""
    pin = pytest.importorskip("pinocchio")
    erd = pytest.importorskip("example_robot_data")
    model = erd.load("panda").model
    spheres = shipped("panda")
    names = add_frames(model, spheres)
    data = model.createData()
    out = []
    for qi in q:
        pin.framesForwardKinematics(model, data, np.concatenate([qi, [0.0, 0.0]]))
        out.append([data.oMf[model.getFrameId(n)].translation.copy() for n in names])
    return np.array(out), np.array([s.radius for s in spheres])


def test_an_obstacle_without_frames_is_kept_from_every_sphere(tmp_path):
    """A ball of 5 cm 4 cm off the forearm's spheres on the straight joint path: with no
    ``frames`` it is kept from the robot's 59 spheres (the frames of none of them is a
    task frame); its clearance is the least distance of a sphere's surface to it, computed
    here by Pinocchio on a model of our own; the barrier keeps the plan clear, landed."""
    from motionsketch_cli import load_problem, solve

    start = np.array([0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4])
    goal = np.array([1.2, 0.3, -0.5, -1.8, 0.4, 2.0, -0.3])
    mid = 0.5 * (start + goal)
    centres, radii = _world_spheres(None, mid[None])
    forearm = [i for i, s in enumerate(shipped("panda")) if s.link == "panda_link5"][0]
    direction = np.array([0.0, 0.0, 1.0])
    ball = centres[0, forearm] + (radii[forearm] + 0.05 + 0.04) * direction
    path = tmp_path / "around.yaml"
    path.write_text(PANDA_AROUND.format(c=1, x=ball[0], y=ball[1], z=ball[2]))
    problem = load_problem(path)
    frames = [f for o in problem.obstacles for f in o.frames]
    assert len(frames) == 59 and len(set(frames)) == 59
    q = np.array([start, mid, goal])
    centres, radii = _world_spheres(None, q)
    expected = (np.linalg.norm(centres - ball, axis=-1) - radii - 0.05).min(axis=1)
    got = np.min([o.clearance(q) for o in problem.obstacles], axis=0)
    np.testing.assert_allclose(got, expected, atol=1e-9)
    assert expected[1] == pytest.approx(0.04, abs=0.04)  # near the forearm mid-way
    s = solve(problem)
    assert s.status.value == "finished", s.message
    assert s.corrected.errors.min_clearance > 0
    assert s.corrected.errors.final_state_error < 1e-8
    centres, radii = _world_spheres(None, s.corrected.followed)
    true = (np.linalg.norm(centres - ball, axis=-1) - radii - 0.05).min()
    assert s.corrected.errors.min_clearance <= true + 1e-12  # measured densely: no more


def test_a_problem_never_changes_the_shared_robot_model(tmp_path):
    """example-robot-data's models are built once a process: a problem's spheres (frames)
    and limits go into a copy, so a second problem sees the model as shipped."""
    from motionsketch_cli import load_problem
    from motionsketch_cli.backends.pinocchio import kinematics

    shared = kinematics._named_model("panda")
    frames, upper = shared.nframes, shared.upperPositionLimit.copy()
    path = tmp_path / "p.yaml"
    path.write_text(PANDA_AROUND.format(c=1, x=2.0, y=2.0, z=2.0).replace(
        "  model: panda\n", "  model: panda\n  limits: {panda_joint1: [-0.5, 1.5]}\n"))
    for _ in range(2):
        assert len({f for o in load_problem(path).obstacles for f in o.frames}) == 59
    assert shared.nframes == frames
    np.testing.assert_array_equal(shared.upperPositionLimit, upper)


@pytest.mark.slow
def test_a_robot_result_with_more_body_groups_than_problem_obstacles_reads_back(tmp_path,
                                                                               capsys):
    """A robot's obstacle kept from its spheres is stored as one group per sphere radius: a
    scene of 25 objects is some 150 groups, which `report` reads (state-space obstacles stay
    limited to 100), and the closest approach is reported."""
    import h5py

    from motionsketch_cli.cli.app import run
    from motionsketch_cli.spec.limits import MAX_OBSTACLES

    out = tmp_path / "r.h5"
    problem = tmp_path / "p.yaml"
    problem.write_text(PANDA_AROUND.format(c=1, x=2.0, y=2.0, z=2.0))
    assert run(["solve", str(problem), "-q", "-o", str(out)]) == 0
    with h5py.File(out, "r+") as f:
        group = f["obstacles"]
        template = dict(group["0"].attrs)
        for i in range(len(group), MAX_OBSTACLES + 50):
            group.create_group(str(i)).attrs.update(template)
        assert len(group) > MAX_OBSTACLES
    capsys.readouterr()
    assert run(["report", str(out)]) == 0
    assert "closest approach of the delivered path: panda_" in capsys.readouterr().out


# ---- links allowed to touch an obstacle (MoveIt's link-object entries) ----------------------
#: The Panda at PANDA_AROUND's start with a ball through its base (panda_link0, fixed to
#: the world: no motion moves it off), the rest of the arm clear of it.
BASE_BALL = PANDA_AROUND.format(c=1, x=-0.05, y=0.0, z=0.05).replace(
    "radius: 0.05}", "radius: 0.05{allowed}}")


def test_a_link_allowed_to_touch_an_obstacle_is_not_kept_from_it(tmp_path):
    """A ball through the Panda's fixed base: refused as the start's collision, unless
    ``allowed_links: [panda_link0]``, which keeps it from every sphere but the base's (and
    from all of them where only another link is allowed)."""
    from motionsketch_cli import load_problem

    path = tmp_path / "p.yaml"
    path.write_text(BASE_BALL.replace("{allowed}", ""))
    with pytest.raises(ProblemError, match="inside this sphere"):
        load_problem(path)
    path.write_text(BASE_BALL.replace("{allowed}", ", allowed_links: [panda_link0]"))
    problem = load_problem(path)
    frames = {f for o in problem.obstacles for f in o.frames}
    on_base = sum(s.link == "panda_link0" for s in shipped("panda"))
    assert on_base and len(frames) == 59 - on_base
    assert not any(f.startswith("panda_link0/") for f in frames)
    assert min(float(o.clearance(problem.start)) for o in problem.obstacles) > 0


@pytest.mark.parametrize("allowed, message", [
    (", allowed_links: [panda_link99]", "not a link with collision spheres"),
    (", allowed_links: panda_link0", "a list of link names"),
    (", frames: [panda_hand], allowed_links: [panda_link0]", "one without `frames`"),
])
def test_a_bad_allowed_link_is_a_located_error(allowed, message, tmp_path):
    from motionsketch_cli import load_problem

    path = tmp_path / "p.yaml"
    path.write_text(BASE_BALL.replace("{allowed}", allowed))
    with pytest.raises(ProblemError, match=message) as info:
        load_problem(path)
    assert info.value.line == 11 and "allowed_links" in info.value.field


def test_a_moveit_scenes_link_object_entry_allows_that_link(tmp_path):
    """A PlanningScene's allowed collision matrix pairing an object's id with a link: that
    link's spheres are not kept from the object (MoveIt's ACM), the other objects' keep
    them."""
    from motionsketch_cli import load_problem

    scene = tmp_path / "s.scene.yaml"
    scene.write_text("""world:
  collision_objects:
    - id: pedestal
      header: {frame_id: world}
      primitives: [{type: box, dimensions: [0.2, 0.2, 0.1]}]
      primitive_poses: [{position: {x: 0, y: 0, z: 0.03}, orientation: {x: 0, y: 0, z: 0, w: 1}}]
    - id: far
      header: {frame_id: world}
      primitives: [{type: sphere, dimensions: [0.05]}]
      primitive_poses: [{position: {x: 2, y: 0, z: 0.5}, orientation: {x: 0, y: 0, z: 0, w: 1}}]
allowed_collision_matrix:
  entry_names: [pedestal, panda_link0, far]
  entry_values:
    - [false, true, false]
    - [true, false, false]
    - [false, false, false]
""")
    path = tmp_path / "p.yaml"
    text = PANDA_AROUND.format(c=1, x=2.0, y=2.0, z=2.0)
    path.write_text(text[:text.index("obstacles:")] + "scene: s.scene.yaml\n"
                    + text[text.index("solver:"):])
    problem = load_problem(path)
    kept = [set(o.frames) for o in problem.obstacles]
    box = set().union(*(f for o, f in zip(problem.obstacles, kept, strict=True)
                        if o.type == "box"))
    ball = set().union(*(f for o, f in zip(problem.obstacles, kept, strict=True)
                         if o.type == "sphere"))
    assert len(ball) == 59 and box == {f for f in ball if not f.startswith("panda_link0/")}
    scene.write_text(scene.read_text().split("allowed_collision_matrix")[0])
    with pytest.raises(ProblemError, match="inside this box"):  # the base is in the box
        load_problem(path)
