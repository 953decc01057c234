"""The exact-distance barrier of world shapes (``metric.barrier.form: distance``,
``spec/distance.py``), the links' point jets it is carried to the joints with
(``backends/pinocchio/pointjets.py``) and the hull of the superellipse barrier that the
planner keeps out of (``backends/pinocchio/sketch.barrier_hull``).

Independent facts: the distance equals the shapes' own exact distance, its gradient and
Hessian match finite differences in every region (a box's faces, edges and corners, a
cylinder's side, faces and rims, a capsule's side and caps), the point jets equal Pinocchio's
Jacobians and kinematic Hessians, the robot's barrier's derivatives match finite differences,
and every point where the superellipse barrier has no value lies in its hull.
"""

from __future__ import annotations

import numpy as np
import pytest

from motionsketch_cli.spec import poses
from motionsketch_cli.spec.distance import barrier_jet, distance_jet
from motionsketch_cli.spec.obstacles import Box, Capsule, Cylinder, Sphere

from .helpers import differences

XYZ = {"coords": (0, 1, 2), "coord_names": ("x", "y", "z")}
TURN = poses.product(np.array([0, 0, np.sin(0.3), np.cos(0.3)]),
                     np.array([np.sin(0.2), 0, 0, np.cos(0.2)]))
SHAPES = {
    "box": Box(lower=np.array([-0.3, -0.1, 0.0]), upper=np.array([0.2, 0.25, 0.05]),
               margin=0.02, **XYZ),
    "turned box": Box(lower=np.array([0.1, -0.2, 0.3]), upper=np.array([0.5, 0.2, 0.34]),
                      orientation=TURN, margin=0.01, **XYZ),
    "cylinder": Cylinder(center=np.array([0.1, 0.2, 0.3]), radius=0.05, length=0.3,
                         orientation=TURN, margin=0.01, **XYZ),
    "capsule": Capsule(a=np.array([0.0, -0.1, 0.2]), b=np.array([0.3, 0.2, 0.4]), radius=0.04,
                       margin=0.01, **XYZ),
}


def _outside(shape, count=400, seed=1):
    """Points around the shape, outside it by at least 1 mm (every region of its surface)."""
    rng = np.random.default_rng(seed)
    centre = (shape.lower + shape.upper) / 2 if isinstance(shape, Box) else shape.middle
    y = centre + rng.uniform(-0.6, 0.6, (count, 3))
    return y[shape.distance(y) > 1e-3]


@pytest.mark.parametrize("name", SHAPES)
def test_the_distance_is_the_shapes_own_and_its_derivatives_match_differences(name):
    shape = SHAPES[name]
    y = _outside(shape)
    d, grad, hess = distance_jet(shape, y)
    assert d == pytest.approx(shape.distance(y), abs=1e-14)
    assert np.linalg.norm(grad, axis=1) == pytest.approx(1.0, abs=1e-12)  # a distance's
    h = 1e-6
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        dp, gp, _ = distance_jet(shape, y + e)
        dm, gm, _ = distance_jet(shape, y - e)
        fine = np.abs(shape.distance(y)) > 1e-4  # no region's border within h
        assert grad[fine, i] == pytest.approx(((dp - dm) / (2 * h))[fine], abs=1e-7)
        assert hess[fine, :, i] == pytest.approx(((gp - gm) / (2 * h))[fine], abs=2e-4,
                                                 rel=1e-4)


@pytest.mark.parametrize("name", SHAPES)
def test_the_barrier_function_is_positive_exactly_outside_with_its_derivatives(name):
    shape = SHAPES[name]
    y = _outside(shape, seed=2)
    g, grad, hess = barrier_jet(shape, y)
    assert (g > 0).all()
    inside = np.array([shape.lower + 0.5 * (shape.upper - shape.lower)]) \
        if isinstance(shape, Box) else shape.middle[None]
    assert barrier_jet(shape, inside)[0][0] <= 0
    h = 1e-7
    e = np.array([h, 0, 0])
    fd = (barrier_jet(shape, y + e)[0] - barrier_jet(shape, y - e)[0]) / (2 * h)
    assert grad[:, 0] == pytest.approx(fd, rel=1e-6, abs=1e-5)
    assert np.allclose(hess, np.swapaxes(hess, 1, 2))


def test_a_sphere_keeps_its_own_barrier():
    ball = Sphere(center=np.array([0.1, 0, 0.2]), radius=0.1, margin=0.02, **XYZ)
    y = np.array([[0.5, 0.1, 0.2], [0.1, 0.3, 0.0]])
    for a, b in zip(barrier_jet(ball, y), ball.jet(y), strict=True):
        assert (a == b).all()


def test_every_point_without_a_superellipse_barrier_value_is_in_its_hull():
    from motionsketch_cli.backends.pinocchio.sketch import barrier_hull

    rng = np.random.default_rng(4)
    for shape in SHAPES.values():
        hull = barrier_hull(shape)
        centre = (shape.lower + shape.upper) / 2 if isinstance(shape, Box) else shape.middle
        y = centre + rng.uniform(-0.5, 0.5, (200000, 3))
        g = shape.jet(y)[0]
        assert (g <= 0).sum() > 100
        assert (hull.distance(y[g <= 0]) <= 1e-12).all(), shape.kind
        assert hull.margin == shape.margin


pin = pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")


def test_the_point_jets_are_pinocchios_jacobians_and_hessians():
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.backends.pinocchio.pointjets import point_jets

    problem = problem_from_text(
        "robot: {model: panda, locked: {panda_finger_joint1: 0.02, panda_finger_joint2: 0.02},"
        " self_collision: true}\nstart: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]\n"
        "goal: [0.3, -0.785, 0, -2.356, 0, 1.571, 0.785]\n", "jets.yaml")
    kin = problem.system.kinematics
    frames = ("panda_hand_tcp", "panda_link3", "panda_leftfinger",
              *problem.system.body.frames[::10])
    X = np.random.default_rng(0).uniform(kin.lower, kin.upper, (7, kin.model.nq))
    p, J, H = point_jets(kin, frames).jets(X)
    ref = kin.frames(X, frames, order=1)
    for f, name in enumerate(frames):
        assert p[f] == pytest.approx(ref[name][0], abs=1e-14)
        assert J[f] == pytest.approx(ref[name][2][:, :3], abs=1e-13)
        assert H[f] == pytest.approx(ref[name][3][:, :3], abs=1e-13)


def test_the_robots_distance_barrier_matches_finite_differences(tmp_path):
    from motionsketch_cli import load_problem
    from motionsketch_cli.load import compile_problem

    scene = tmp_path / "s.scene.yaml"
    scene.write_text("obstacles:\n" + "".join(
        f"  - {{type: {kind}}}\n" for kind in (
            "box, center: [0.55, 0.0, 0.2], size: [0.1, 0.5, 0.02], orientation: "
            f"[{TURN[0]}, {TURN[1]}, {TURN[2]}, {TURN[3]}]",
            "cylinder, center: [0.3, 0.4, 0.3], radius: 0.03, length: 0.4, orientation: "
            "[0, 0, 0, 1]",
            "capsule, a: [-0.3, 0.3, 0.5], b: [-0.3, -0.3, 0.5], radius: 0.03",
            "sphere, center: [0.0, -0.5, 0.6], radius: 0.05")))
    problem = tmp_path / "p.yaml"
    problem.write_text(
        "robot: {model: panda, locked: {panda_finger_joint1: 0, panda_finger_joint2: 0},"
        " self_collision: true}\nstart: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]\n"
        "goal: [0.3, -0.6, 0, -2.2, 0, 1.571, 0.785]\nscene: s.scene.yaml\n"
        "metric: {barrier: {form: distance}}\nsketch: {planner: none}\n")
    loaded = load_problem(problem)
    model = compile_problem(loaded)
    assert model.barrier_form == "distance"
    x = loaded.sketch(np.linspace(0, 1, 9))
    b, db, ddb = model.barrier(x)
    assert np.isfinite(b).all() and (b > 1).all()
    bd, dbd, _ = differences(model.barrier, x)
    assert db == pytest.approx(bd, rel=1e-6, abs=1e-7)
    assert ddb == pytest.approx(dbd, rel=1e-5, abs=1e-5)
