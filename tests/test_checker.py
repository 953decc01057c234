"""The collision checker (:mod:`backends.pinocchio.checker`): its C path against the numpy
reference (``min_clearance`` of the frame obstacles and ``SelfPairs.clearance``) on random
configurations within the joint limits, world and self apart and together, every shape kind
alone (a sphere, an axis-aligned and a turned box, a cylinder on a tilted axis, a capsule);
its culling bounds never changing an answer (validity exactly at the clearance); a motion
through an obstacle found from its inside, a free one passed; a small URDF robot with
unaligned revolute and prismatic joints; C that compiles under ``-Wall -Werror``.

Fixtures: example-robot-data's Panda with its shipped spheres (VAMP's, 59) and the self
pairs its SRDF leaves (378), as a problem file builds them; the shapes here are placed in
the arm's reach so that about half the random configurations collide with each.
"""

from __future__ import annotations

import dataclasses
import functools
import textwrap

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from motionsketch_cli import problem_from_text  # noqa: E402
from motionsketch_cli.backends.pinocchio import spheres  # noqa: E402
from motionsketch_cli.backends.pinocchio.checker import (  # noqa: E402
    Checker,
    checker_source,
    motion_order,
    motion_samples,
)
from motionsketch_cli.backends.pinocchio.collision import Body, body_obstacles  # noqa: E402
from motionsketch_cli.backends.pinocchio.kinematics import (  # noqa: E402
    FEW,
    Kinematics,
    load_model,
    model_from_xml,
)
from motionsketch_cli.backends.pinocchio.selfcollision import self_pairs  # noqa: E402
from motionsketch_cli.native import lib  # noqa: E402
from motionsketch_cli.spec.obstacles import (  # noqa: E402
    Box,
    Capsule,
    Cylinder,
    FrameObstacle,
    Sphere,
)

from .helpers import compile_errors  # noqa: E402

XYZ = {"coords": (0, 1, 2), "coord_names": ("x", "y", "z")}
HOME = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
PANDA = textwrap.dedent("""\
    robot: {model: panda, locked: {panda_finger_joint1: 0, panda_finger_joint2: 0},
            self_collision: true}
    start: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
    goal: [0.3, -0.785, 0, -2.356, 0, 1.571, 0.785]
    solver: {points: 40, method: steady}
    """)
#: Agreement of C and numpy (the same formulas, another order of a few sums).
TOL = 1e-12


def turn(axis, angle: float) -> np.ndarray:
    """The quaternion [qx, qy, qz, qw] of a turn by ``angle`` about ``axis``."""
    e = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.array([*(np.sin(angle / 2) * e), np.cos(angle / 2)])


#: One shape of each kind, in the arm's reach.
SHAPES = {
    "sphere": Sphere(center=np.array([0.45, 0.1, 0.45]), radius=0.12, margin=0.01, **XYZ),
    "box": Box(lower=np.array([0.2, -0.5, 0.1]), upper=np.array([0.5, -0.2, 0.4]),
               margin=0.005, **XYZ),
    "turned box": Box(lower=np.array([0.3, 0.2, 0.3]), upper=np.array([0.6, 0.3, 0.7]),
                      orientation=turn([1, 2, 3], 0.7), **XYZ),
    "cylinder": Cylinder(center=np.array([0.0, 0.45, 0.5]), radius=0.08, length=0.5,
                         orientation=turn([1, 0.3, 0], 0.9), margin=0.003, **XYZ),
    "capsule": Capsule(a=np.array([-0.3, -0.4, 0.3]), b=np.array([0.3, -0.3, 0.8]),
                       radius=0.05, margin=0.002, **XYZ),
}


@functools.cache
def panda():
    """(kinematics, body, self pairs) of the Panda as a problem file builds them."""
    spec = problem_from_text(PANDA, "checker.yaml").system
    return spec.kinematics, spec.body, spec.self_pairs


def world(*names: str) -> tuple[FrameObstacle, ...]:
    """The shapes ``names`` kept from the Panda's whole body (one obstacle per radius)."""
    kin, body, _ = panda()
    return tuple(o for name in names for o in body_obstacles(SHAPES[name], body, kin.positions))


def configurations(kin, count: int = 500, seed: int = 0) -> np.ndarray:
    return kin.lower + (kin.upper - kin.lower) * np.random.default_rng(seed).random(
        (count, len(kin.lower)))


def both(kin, obstacles, pairs) -> tuple[Checker, Checker]:
    """(the C checker, the numpy one); skips where no library is built."""
    fast = Checker(kin, obstacles, pairs)
    if not fast.native:
        pytest.skip("no C compiler: the numpy path serves")
    return fast, Checker(kin, obstacles, pairs, native=False)


def assert_agree(fast: Checker, slow: Checker, X: np.ndarray) -> np.ndarray:
    c, reference = fast.clearance(X), slow.clearance(X)
    np.testing.assert_allclose(c, reference, rtol=0, atol=TOL)
    assert (fast.valid(X) == (reference > 0)).all()
    assert (fast.valid(X, 0.02) == (reference > 0.02)).all()
    # the worst: the same values, and the same obstacle and frame (or self pair)
    (value, owner), (value_np, owner_np) = fast.worst(X), slow.worst(X)
    np.testing.assert_allclose(value, reference, rtol=0, atol=TOL)
    np.testing.assert_allclose(value_np, reference, rtol=0, atol=TOL)
    assert owner == owner_np
    return reference


@pytest.mark.parametrize("part", ["world", "self", "both"])
def test_the_c_path_is_the_numpy_reference_on_the_panda(part):
    kin, _, pairs = panda()
    obstacles = world(*SHAPES) if part != "self" else ()
    fast, slow = both(kin, obstacles, pairs if part != "world" else None)
    X = configurations(kin)
    reference = assert_agree(fast, slow, X)
    assert 0.02 < (reference <= 0).mean() < 0.8  # both sides of the boundary were tried
    if part == "self":
        assert len(fast.pairs) == 378


@pytest.mark.parametrize("name", list(SHAPES))
def test_every_shape_kind_alone(name):
    kin, _, _ = panda()
    fast, slow = both(kin, world(name), None)
    reference = assert_agree(fast, slow, configurations(kin, seed=1))
    assert 0.05 < (reference <= 0).mean() < 0.95, (reference <= 0).mean()


def test_obstacles_kept_from_chosen_frames_and_one_margin():
    """A FrameObstacle of any frames (the tool's, not a sphere), the same shape twice with
    two margins on the same frames (the C code merges them into one shape)."""
    kin, body, pairs = panda()
    frames = ("panda_hand_tcp", *body.frames[-6:])
    positions = functools.partial(kin.positions, names=frames)
    obstacles = tuple(FrameObstacle(shape, frames, positions) for shape in (
        SHAPES["sphere"], Sphere(center=SHAPES["sphere"].center, radius=0.12, margin=0.05,
                                 **XYZ), SHAPES["turned box"], SHAPES["capsule"]))
    fast, slow = both(kin, obstacles, pairs)
    assert_agree(fast, slow, configurations(kin, seed=2))


def test_validity_is_decided_exactly_at_the_clearance():
    """The bounds that skip groups never change an answer: a configuration is valid for
    every margin below its clearance and for none at it or above, its clearance the least
    value to the last bit (that of the numpy reference to rounding)."""
    kin, _, pairs = panda()
    fast, _ = both(kin, world(*SHAPES), pairs)
    X = configurations(kin, 60, seed=3)
    for x, c in zip(X, fast.clearance(X), strict=True):
        assert fast.valid(x[None], float(np.nextafter(c, -np.inf)))[0]
        assert not fast.valid(x[None], float(c))[0]


def test_the_start_is_valid_and_nothing_to_check_is_inf():
    kin, _, pairs = panda()
    for native in (True, False):
        checker = Checker(kin, world(*SHAPES), pairs, native=native)
        assert checker.valid(HOME[None])[0] and checker.clearance(HOME[None])[0] > 0
        empty = Checker(kin, (), None, native=native)
        assert empty.clearance(HOME[None])[0] == np.inf and empty.valid(HOME[None])[0]


def test_a_configuration_not_finite_is_invalid():
    kin, _, pairs = panda()
    X = np.array([HOME, [np.nan, *HOME[1:]], HOME])
    for native in (True, False):
        checker = Checker(kin, world("box"), pairs, native=native)
        assert np.isnan(checker.clearance(X)[1]) and np.isfinite(checker.clearance(X)[::2]).all()
        assert checker.valid(X).tolist() == [True, False, True]
        assert checker.first_invalid(X[1], HOME, 0.1) == 0.0


def test_many_configurations_at_once_are_one_at_a_time():
    """Batches above the small-batch buffer (allocated outputs) and below it agree."""
    kin, _, pairs = panda()
    fast, _ = both(kin, world(*SHAPES), pairs)
    X = configurations(kin, 200, seed=4)
    one = np.array([fast.clearance(x[None])[0] for x in X])
    np.testing.assert_array_equal(fast.clearance(X), one)
    np.testing.assert_array_equal(fast.valid(X), one > 0)


def test_the_motion_order_visits_every_sample_once_middle_first():
    for M in range(1, 70):
        order = motion_order(M)
        assert sorted(order.tolist()) == list(range(M + 1))
        assert order[:2].tolist() == [0, M]
        if M >= 2:
            assert order[2] == (M + 1) // 2  # the middle (rounded up)
    assert motion_order(8).tolist() == [0, 8, 4, 2, 6, 1, 3, 5, 7]
    assert motion_samples(np.zeros(2), np.array([0.3, 0.4]), 0.1) == 5
    assert motion_samples(np.zeros(2), np.array([0.3, 0.4]), 0.11) == 5
    assert motion_samples(np.zeros(2), np.zeros(2), 0.1) == 1


def obstacle_on_the_way() -> tuple[np.ndarray, np.ndarray, tuple[FrameObstacle, ...]]:
    """Two configurations clear of a ball that the hand crosses half-way between them (the
    ball at a hand sphere there, joint 1 swinging 2 rad)."""
    kin, body, _ = panda()
    a, b = HOME.copy(), HOME.copy()
    a[0], b[0] = -1.0, 1.0
    frames = tuple(f for f in body.frames if f.startswith("panda_hand/"))
    ball = Sphere(center=kin.positions(HOME, (frames[0],))[0], radius=0.03, **XYZ)
    return a, b, body_obstacles(ball, body, kin.positions)


def test_a_motion_through_an_obstacle_is_invalid_from_inside_and_a_free_one_valid():
    kin, _, pairs = panda()
    a, b, obstacles = obstacle_on_the_way()
    for native in (True, False):
        checker = Checker(kin, obstacles, pairs, native=native)
        assert checker.valid(np.array([a, b])).all()
        assert not checker.valid(HOME[None])[0]
        assert not checker.motion(a, b, 0.05)
        # found at the segment's middle sample (M = 40), the first checked after the ends
        assert checker.first_invalid(a, b, 0.05) == 0.5
        c = a.copy()
        c[0] = -0.3
        assert checker.motion(a, c, 0.05) and checker.first_invalid(a, c, 0.05) is None
        assert checker.motion(a, a, 0.05)
        with pytest.raises(ValueError, match="step"):
            checker.motion(a, b, 0.0)


def test_a_motion_finds_the_same_sample_in_c_and_numpy():
    kin, _, pairs = panda()
    fast, slow = both(kin, world(*SHAPES), pairs)
    X = configurations(kin, 80, seed=5)
    for a, b in zip(X[:-1], X[1:], strict=True):
        for margin in (0.0, 0.03):
            assert fast.first_invalid(a, b, 0.1, margin) == slow.first_invalid(a, b, 0.1,
                                                                               margin)


#: A small arm: a revolute joint about an unaligned axis, a prismatic one along y, one along
#: an unaligned axis, a revolute about x; turned joint origins (the continuous joint of a
#: URDF is two coordinates in Pinocchio, which Kinematics refuses).
URDF = """<robot name="small">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0.1 0 0.2" rpy="0.1 0.2 0.3"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.3 0" rpy="0 0 0.4"/><axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="0.4" effort="1" velocity="1"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.1 0.1" rpy="0.3 0 0"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-0.3" upper="0.3" effort="1" velocity="1"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0 0 0.2" rpy="0 0.5 0"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""


@functools.cache
def small_arm():
    full = model_from_xml(URDF)
    found = [spheres.LinkSphere(link, center, radius) for link, center, radius in (
        ("base", (0.0, 0.0, 0.05), 0.05), ("l1", (0.05, 0.0, 0.1), 0.04),
        ("l1", (0.0, 0.15, 0.0), 0.03), ("l2", (0.0, 0.0, 0.05), 0.04),
        ("l3", (0.0, 0.05, 0.0), 0.03), ("l4", (0.0, 0.1, 0.1), 0.05),
        ("l4", (0.1, 0.0, 0.2), 0.02))]
    names = spheres.add_frames(full, found)
    kin = Kinematics.build(full, {})
    body = Body(tuple(found), names, "test")
    return kin, body, self_pairs(body, kin, set())


def test_a_small_arm_with_unaligned_revolute_and_prismatic_joints():
    kin, body, pairs = small_arm()
    kinds = [kin.model.joints[j].shortname() for j in range(1, kin.model.njoints)]
    assert kinds == ["JointModelRevoluteUnaligned", "JointModelPY",
                     "JointModelPrismaticUnaligned", "JointModelRX"]
    assert len(pairs) > 0
    shapes = [SHAPES["turned box"], SHAPES["cylinder"], SHAPES["capsule"],
              Sphere(center=np.array([0.2, 0.3, 0.4]), radius=0.1, **XYZ)]
    obstacles = tuple(o for s in shapes for o in body_obstacles(s, body, kin.positions))
    fast, slow = both(kin, obstacles, pairs)
    X = configurations(kin, 500, seed=6)
    assert_agree(fast, slow, X)
    # each sphere's centre placed as Pinocchio places it: its distances to four points
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    for frame in body.frames:
        positions = functools.partial(kin.positions, names=(frame,))
        at = tuple(FrameObstacle(Sphere(center=p, radius=0.0, **XYZ), (frame,), positions)
                   for p in points)
        for o in at:
            fast, slow = both(kin, (o,), None)
            np.testing.assert_allclose(fast.clearance(X[:50]), slow.clearance(X[:50]),
                                       rtol=0, atol=TOL)


@pytest.mark.parametrize("robot", ["small", "panda"])
def test_the_batched_joint_tree_places_the_joints_as_pinocchio(robot):
    """JointTree.place (every configuration at once, Kinematics.joint_placements' path for
    more than FEW) against Pinocchio's forwardKinematics, one configuration at a time."""
    import pinocchio as pin

    kin = small_arm()[0] if robot == "small" else Kinematics.build(load_model("panda", None), {})
    X = configurations(kin, 40, seed=3)
    R, t = kin.tree.place(X)
    for b in range(len(X)):
        pin.forwardKinematics(kin.model, kin.data, X[b])
        for j in range(kin.model.njoints):
            np.testing.assert_allclose(R[b, j], kin.data.oMi[j].rotation, rtol=0, atol=1e-14)
            np.testing.assert_allclose(t[b, j], kin.data.oMi[j].translation, rtol=0,
                                       atol=1e-14)
    few, many = kin.joint_placements(X[:FEW]), kin.joint_placements(X[:FEW + 1])
    np.testing.assert_allclose(few[1], many[1][:FEW], rtol=0, atol=1e-14)


def test_the_numpy_path_serves_without_the_c_code():
    kin, _, pairs = panda()
    slow = Checker(kin, world("capsule"), pairs, native=False)
    assert not slow.native
    X = configurations(kin, 20, seed=7)
    np.testing.assert_array_equal(slow.valid(X), slow.clearance(X) > 0)


@pytest.mark.skipif(lib._compiler() is None, reason="no C compiler")
def test_the_checker_compiles_cleanly_under_wall_werror(tmp_path):
    assert compile_errors(tmp_path, checker_source()) == ""


def test_a_large_batch_split_among_threads_gives_the_same_numbers(monkeypatch):
    """MSKETCH_NATIVE_THREADS: a batch of SPLIT configurations or more runs in contiguous
    runs on as many threads (native.split), each with its own scratch: the same clearances
    and the same worst pairs to the bit."""
    from motionsketch_cli.backends.pinocchio.checker import SPLIT

    kin, _, pairs = panda()
    X = configurations(kin, SPLIT + 89, seed=4)
    runs = []
    for threads in ("1", "2"):
        monkeypatch.setenv("MSKETCH_NATIVE_THREADS", threads)
        fast, _ = both(kin, world(*SHAPES), pairs)
        assert len(fast._scratches) == int(threads)
        runs.append((fast.clearance(X), *fast.worst(X)))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2]


def test_one_checker_is_shared_for_the_very_same_objects(monkeypatch):
    """:func:`checker.shared`: the same Checker for the same kinematics, obstacles and pairs
    (a problem's sketch check, planner and model), a new one for equal copies; at most
    SHARED kept."""
    from motionsketch_cli.backends.pinocchio import checker as module

    kin, _, pairs = panda()
    obstacles = world("box", "sphere")
    monkeypatch.setattr(module, "_shared", {})
    first = module.shared(kin, obstacles, pairs)
    assert module.shared(kin, tuple(obstacles), pairs) is first
    copies = tuple(dataclasses.replace(o) for o in obstacles)
    other = module.shared(kin, copies, pairs)
    assert other is not first and module.shared(kin, obstacles, None) is not first
    X = configurations(kin, 50, seed=3)
    np.testing.assert_array_equal(first.clearance(X), other.clearance(X))
    for k in range(module.SHARED + 2):
        module.shared(kin, obstacles[: k % len(obstacles) + 1], None, native=bool(k % 2))
    assert len(module._shared) == module.SHARED


def test_a_solve_builds_one_checker(tmp_path, monkeypatch):
    """The sketch's check and the model's clearance (error table, dense checks) use one."""
    from motionsketch_cli.backends.pinocchio import checker as module
    from motionsketch_cli.cli.app import run

    built = []
    init = module.Checker.__init__
    monkeypatch.setattr(module.Checker, "__init__",
                        lambda self, *a, **k: (built.append(1), init(self, *a, **k))[1])
    problem = tmp_path / "p.yaml"
    problem.write_text(
        "robot: {model: panda, locked: {panda_finger_joint1: 0, panda_finger_joint2: 0}}\n"
        "start: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]\n"
        "goal: [0.6, -0.5, 0.1, -2.0, 0, 1.571, 0.785]\n"
        "obstacles:\n  - {type: box, center: [0.5, 0.2, 0.45], size: [0.1, 0.1, 0.1]}\n"
        "metric: {barrier: {form: distance}}\nsketch: {planner: none}\n")
    assert run(["solve", str(problem), "-o", str(tmp_path / "p.h5"), "-q"]) == 0
    assert len(built) == 1


def test_ends_clear_by_the_checker_skip_the_located_check_and_one_inside_is_located(
        tmp_path, monkeypatch):
    from motionsketch_cli import load_problem
    from motionsketch_cli.errors import ProblemError
    from motionsketch_cli.spec import sections

    calls = []
    check = sections.check_ends_clear
    monkeypatch.setattr(sections, "check_ends_clear",
                        lambda *a, **k: (calls.append(1), check(*a, **k))[1])
    text = ("robot: {model: panda, locked: {panda_finger_joint1: 0, panda_finger_joint2: 0}}\n"
            "start: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]\n"
            "goal: [0.6, -0.5, 0.1, -2.0, 0, 1.571, 0.785]\n"
            "obstacles:\n  - {type: box, center: CENTER, size: [0.1, 0.1, 0.1]}\n"
            "sketch: {planner: none}\n")
    problem = tmp_path / "p.yaml"
    problem.write_text(text.replace("CENTER", "[0.5, 0.2, 0.45]"))
    load_problem(problem)
    assert calls == [] or lib._compiler() is None  # without a compiler: the located check
    hand = panda()[0].positions(HOME[None], ("panda_hand",))[0, 0]
    problem.write_text(text.replace("CENTER", str([float(c) for c in hand])))
    with pytest.raises(ProblemError, match=r"p\.yaml:5: `obstacles\[0\]`: `start` lies inside"):
        load_problem(problem)
    assert calls
