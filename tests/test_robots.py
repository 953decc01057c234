"""Robots from Pinocchio (issue 11): the kinematic jets, the task equations, the problem file
and the solve.

Expected values: finite differences of pin's own placements and Jacobians (for the
Hessian layout and for every task's first and second derivatives); the IK's goal holding
every task; CasADi + IPOPT's optimum of the same problem for the Panda on a plane with its
orientation fixed, int |qdot|^2 = 0.83907 (measured with the peer at N = 100 by
scripts/peers_robots.py, docs/benchmarks.md); the tasks' residuals on the followed path.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from motionsketch_cli import load_problem, solve  # noqa: E402
from motionsketch_cli.backends.pinocchio.tasks import equations, evaluate  # noqa: E402
from motionsketch_cli.errors import ProblemValueError  # noqa: E402
from motionsketch_cli.load import problem_from_text  # noqa: E402
from motionsketch_cli.status import Status  # noqa: E402

from .conftest import PROBLEMS  # noqa: E402
from .helpers import build  # noqa: E402

PANDA = """
name: panda_test
robot:
  model: panda
  locked: {panda_finger_joint1: 0, panda_finger_joint2: 0}
tasks: TASKS
start: [0, -0.785398163397, 0, -2.35619449019, 0, 1.57079632679, 0.785398163397]
goal: GOAL
metric: {k: 1.0e4}
solver: {points: 100, method: steady}
"""
PLANE = "[{frame: panda_hand_tcp, plane: {normal: [0, 0, 1]}}]"
MOVE = "{move: {frame: panda_hand_tcp, by: [0, 0.2, 0]}}"


def panda(tasks: str = PLANE, goal: str = MOVE, extra: str = "") -> str:
    return PANDA.replace("TASKS", tasks).replace("GOAL", goal) + extra


@pytest.fixture(scope="module")
def kin():
    return problem_from_text(panda()).system.kinematics


def fd(f, x, eps=1e-6):
    """Central differences of f (values (..., k)) along each coordinate of x (n,): (n, ...)."""
    out = []
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = eps
        out.append((f(x + e) - f(x - e)) / (2 * eps))
    return np.stack(out)


def test_the_frame_jacobian_and_hessian_match_differences(kin):
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.2, 0.6])
    name = "panda_hand_tcp"
    p, R, J, H = (a[0] for a in kin.frames(q[None], (name,), order=1)[name])
    # J_v = dp/dq; H[:, i, a] = dJ[:, i]/dq_a (the column-major layout fix)
    dp = fd(lambda y: kin.placement(y, name)[0], q)
    np.testing.assert_allclose(J[:3], dp.T, atol=1e-9)
    dJ = fd(lambda y: kin.frames(y[None], (name,))[name][2][0], q)  # (a, 6, i)
    np.testing.assert_allclose(H, np.moveaxis(dJ, 0, -1), atol=1e-8)
    # the angular part: dR/dq_i = [w_i]x R
    dR = fd(lambda y: kin.placement(y, name)[1], q)
    for i in range(7):
        w = J[3:, i]
        skew = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        np.testing.assert_allclose(dR[i], skew @ R, atol=1e-9)


def assert_exact_jet(eqs, kin, name, q, atol=1e-7):
    """c, dc, ddc, dddc of ``eqs`` at q against central differences of the order below,
    and every derivative symmetric (derivatives commute)."""
    def jet(y, order=2):
        return [a[0] for a in evaluate(eqs, kin.frames(y[None], (name,)), order)]

    c, dc, ddc, dddc = jet(q)
    np.testing.assert_allclose(c, jet(q, 0)[0], atol=1e-15)
    np.testing.assert_allclose(dc, fd(lambda y: jet(y, 0)[0], q), atol=atol)
    np.testing.assert_allclose(ddc, fd(lambda y: jet(y, 0)[1], q), atol=atol)
    np.testing.assert_allclose(dddc, fd(lambda y: jet(y, 1)[2], q), atol=atol)
    np.testing.assert_allclose(ddc, np.swapaxes(ddc, 0, 1), atol=1e-12)
    for axes in ((1, 0, 2, 3), (0, 2, 1, 3), (2, 1, 0, 3)):
        np.testing.assert_allclose(dddc, dddc.transpose(axes), atol=1e-12)
    # the third derivatives along directions (the projector's Newton matrix) are dddc's
    *lower, along = evaluate(eqs, kin.frames(q[None], (name,)), 2, along=True)
    for a, b in zip(lower, (c, dc, ddc), strict=True):
        np.testing.assert_array_equal(a[0], b)
    V = np.random.default_rng(3).normal(size=(1, 2, len(q)))
    np.testing.assert_allclose(along(V)[0], np.einsum("lk,kjim->ljim", V[0], dddc),
                               atol=1e-12 * (1 + np.abs(dddc).max()))
    return dddc


@pytest.mark.parametrize("kind, spec", [("plane", [0.2, 0.1, 1.0]), ("line", [1.0, 0.5, 0.0]),
                                        ("point", "fixed"), ("orientation", "fixed"),
                                        ("axis", [0.0, 0.0, 1.0])])
def test_every_task_equation_has_exact_derivatives_to_third_order(kin, kind, spec):
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    name = "panda_hand_tcp"
    p0, R0 = kin.placement(q0, name)
    eqs = equations(kind, spec if isinstance(spec, str) else np.array(spec), name, p0, R0, kind)
    c0 = evaluate(eqs, kin.frames(q0[None], (name,)), 0)[0][0]
    assert np.abs(c0).max() < 1e-12  # zero at the start by construction
    q = q0 + np.array([0.1, -0.2, 0.15, 0.1, -0.3, 0.2, 0.1])
    dddc = assert_exact_jet(eqs, kin, name, q)
    assert np.abs(dddc).max() > 1e-2  # a real third derivative, not a vanishing one


SLIDER = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tool"/>
  <joint name="turn" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.2 0 0" rpy="0.3 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="tilt" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.1 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="tip" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0.25 0 0.05"/></joint>
</robot>
"""


def test_the_twists_differentiate_a_chain_with_a_prismatic_joint(tmp_path):
    # a prismatic joint has no axis of rotation (w = 0) and moves the points after it
    from motionsketch_cli.backends.pinocchio.kinematics import Kinematics, load_model

    (tmp_path / "slider.urdf").write_text(SLIDER)
    kin = Kinematics.build(load_model(None, tmp_path / "slider.urdf"), {})
    assert kin.joint_names == ("turn", "slide", "tilt")
    q0 = np.zeros(3)
    p0, R0 = kin.placement(q0, "tool")
    eqs = [*equations("point", "fixed", "tool", p0, R0, "point"),
           *equations("axis", np.array([1.0, 0.0, 0.0]), "tool", p0, R0, "axis")]
    assert_exact_jet(eqs, kin, "tool", np.array([0.4, -0.3, 0.7]))


def test_the_projector_terms_of_a_robot_need_its_third_derivatives_only_along_p_and_z():
    # covectors_along (the tasks' gradients' second derivatives along directions) gives the
    # same Newton blocks as the full (M, n, n, n, m) jet
    from motionsketch_cli.model.projector import geodesic_terms

    problem = load_problem(PROBLEMS / "panda_plane.yaml")
    model = build(problem)
    rng = np.random.default_rng(4)
    x = problem.sketch(np.linspace(0.05, 0.95, 14)) + 0.05 * rng.normal(size=(14, model.n))
    p, a = rng.normal(size=(2, 14, model.n))
    full = geodesic_terms(*model.covectors(x, 2)[0], np.arange(model.n), p, a, 1e4)
    jet, active = model.covectors_along(x)
    lazy = geodesic_terms(*jet, active, p, a, 1e4)
    for f, g in zip(full, lazy, strict=True):
        np.testing.assert_allclose(g, f, rtol=1e-12, atol=1e-12 * np.abs(f).max())


def _native_against_numpy(kin, eqs, names, x, rng):
    """backends.pinocchio.native's terms (with and without a) and projected system against the numpy
    path (geodesic_terms on the full jet of evaluate, projected_velocity), to rounding."""
    from motionsketch_cli.backends.pinocchio.native import NativeRobot, robot_source
    from motionsketch_cli.backends.pinocchio.tasks import task_groups
    from motionsketch_cli.model.projector import geodesic_terms, projected_velocity
    from motionsketch_cli.native import lib as native

    lib = native.library(robot_source(), None)
    assert lib is not None, "no C compiler: the native robot code cannot be tested"
    groups = task_groups(eqs)
    robot = NativeRobot(lib, kin, names, groups)
    M, n = x.shape
    p, a = rng.normal(size=(2, M, n))
    _, dc, ddc, dddc = evaluate(eqs, kin.frames(x, names), 2, groups)
    active = np.arange(n)

    def close(got, want):
        for g, f in zip(got, want, strict=True):
            np.testing.assert_allclose(g, f, rtol=1e-12, atol=1e-12 * np.abs(f).max())

    close(robot.terms(x, p, a, 300.0),
          geodesic_terms(dc, ddc, dddc, active, p, a, 300.0, velocity_derivative=True))
    close(robot.terms(x, p, None, 300.0), geodesic_terms(dc, ddc, None, active, p, None, 300.0))
    last = [np.ascontiguousarray(np.moveaxis(J, 0, -1)) for J in (dc, ddc)]
    want = [np.moveaxis(o, -1, 0) for o in projected_velocity(*last, active, a.T)]
    close(robot.projected(x, a, True), want)
    close(robot.projected(x, a, False), want[:2])


@pytest.mark.slow
def test_the_native_robot_terms_are_the_numpy_terms(kin, tmp_path):
    """Two frames of the Panda (a plane, a line, an axis: positions and directions) and a
    chain with a prismatic joint (w = 0): the C jets from the twists give the numpy path's
    terms."""
    rng = np.random.default_rng(6)
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    eqs = []
    for name, kind, spec in (("panda_hand_tcp", "plane", np.array([0.2, 0.1, 1.0])),
                             ("panda_link5", "line", np.array([1.0, 0.5, 0.0])),
                             ("panda_hand_tcp", "axis", np.array([0.0, 0.0, 1.0]))):
        p0, R0 = kin.placement(q0, name)
        eqs += equations(kind, spec, name, p0, R0, kind)
    x = q0 + 0.2 * rng.normal(size=(9, 7))
    _native_against_numpy(kin, eqs, ("panda_hand_tcp", "panda_link5"), x, rng)

    from motionsketch_cli.backends.pinocchio.kinematics import Kinematics, load_model

    (tmp_path / "slider.urdf").write_text(SLIDER)
    slider = Kinematics.build(load_model(None, tmp_path / "slider.urdf"), {})
    p0, R0 = slider.placement(np.zeros(3), "tool")
    eqs = [*equations("line", np.array([1.0, 0.5, 0.0]), "tool", p0, R0, "line")]
    _native_against_numpy(slider, eqs, ("tool",), rng.normal(size=(5, 3)), rng)


def test_the_native_barrier_is_the_numpy_barrier():
    """panda_obstacle's sphere and a box kept from two frames: beta and its derivatives in
    C (the position's Hessian from the twists) against kinematic.barrier (Pinocchio's
    kinematic Hessians), NaN at the same points (a frame inside: the sphere inflated until
    the straight joint path from start to goal crosses it)."""
    import dataclasses

    from motionsketch_cli.backends.pinocchio.kinematic import barrier
    from motionsketch_cli.backends.pinocchio.native import NativeRobot, robot_source
    from motionsketch_cli.native import lib as native
    from motionsketch_cli.spec.obstacles import FrameObstacle

    text = (PROBLEMS / "panda_obstacle.yaml").read_text() + (
        "  - {type: box, lower: [0.5, -0.4, 0.6], upper: [0.7, -0.1, 0.9], margin: 0.01,\n"
        "     frames: [panda_link5, panda_hand_tcp]}\n")
    problem = problem_from_text(text, "box.yaml")
    model = build(problem)
    assert model.native_code.has_barrier and len(model.native_code.frame_names) == 2
    x = problem.start + np.linspace(0, 1, 25)[:, None] * (problem.goal - problem.start)

    def same(got, want):
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(np.isnan(g), np.isnan(w))
            ok = ~np.isnan(w)
            np.testing.assert_allclose(g[ok], w[ok], rtol=1e-12,
                                       atol=1e-12 * np.abs(w[ok]).max())

    same(model.barrier(x), model._numpy_barrier(x))  # the model's own: C, numpy
    for margin in (0.002, 0.02):
        sphere, box = model.obstacles
        obstacles = (FrameObstacle(dataclasses.replace(sphere.shape, margin=margin),
                                   sphere.frames, sphere.positions), box)
        code = NativeRobot(native.library(robot_source(), None), model.kinematics,
                           model.frame_names, model.task_groups, obstacles,
                           model.barrier_parameters)
        numpy = barrier(obstacles, *model.barrier_parameters, model.kinematics)
        want = numpy(x)
        assert np.isnan(want[0]).any() == (margin > 0.01) and not np.isnan(want[0]).all()
        same(code.barrier(x), want)


def test_a_robot_takes_the_native_path_and_without_it_the_numpy_one(monkeypatch):
    from motionsketch_cli.backends.pinocchio.native import NativeRobot
    from motionsketch_cli.lagrangian import ProjectorRiemannian

    problem = load_problem(PROBLEMS / "panda_plane.yaml")
    model = build(problem)
    assert isinstance(ProjectorRiemannian(model).native, NativeRobot)
    monkeypatch.setenv("MSKETCH_NATIVE", "0")  # read when the next model is built
    assert ProjectorRiemannian(build(problem)).native is None
    s = solve(load_problem(PROBLEMS / "panda_plane.yaml"), points=60)
    assert s.status == Status.FINISHED and s.terms == "numpy"


def test_the_ik_goal_keeps_every_task_and_moves_the_frame():
    problem = problem_from_text(panda(
        "[{frame: panda_hand_tcp, plane: {normal: [0, 0, 1]}}, "
        "{frame: panda_hand_tcp, orientation: fixed}]"))
    model = build(problem)
    assert np.abs(model.q(problem.goal)).max() < 1e-10
    kin = problem.system.kinematics
    moved = kin.placement(problem.goal, "panda_hand_tcp")[0] \
        - kin.placement(problem.start, "panda_hand_tcp")[0]
    np.testing.assert_allclose(moved, [0, 0.2, 0], atol=1e-10)
    assert problem.system.ik_iterations <= 20


def test_panda_plane_reaches_the_optimum_on_its_tasks():
    problem = load_problem(PROBLEMS / "panda_plane.yaml")
    s = solve(problem)
    assert s.status == Status.FINISHED
    pure, landed = s.controls.errors, s.corrected.errors
    assert pure.final_state_error < 1e-4  # O(1/k): measured 1.5e-6
    assert landed.final_state_error < 1e-8
    assert landed.max_constraint_followed < 1e-9  # the four task equations, metres/radians
    assert landed.energy == pytest.approx(0.83907, rel=1e-3)  # CasADi + IPOPT's optimum
    assert s.spectral is not None and s.spectral.resolved


def test_the_controls_are_joint_velocities_named_after_the_joints():
    s = solve(load_problem(PROBLEMS / "panda_line.yaml"))
    assert s.status == Status.FINISHED
    assert s.controls.names == s.problem.state_names
    assert s.corrected.errors.final_state_error < 1e-8
    assert s.corrected.errors.max_constraint_followed < 1e-9


@pytest.mark.parametrize("text, field, words", [
    (panda().replace("model: panda", "model: no_such_robot"), "robot.model", "unknown robot"),
    (panda().replace("panda_finger_joint1: 0,", "elbow: 0,"), "robot.locked.elbow",
     "not a joint"),
    (panda("[{frame: tool_tip, plane: {normal: [0, 0, 1]}}]"), "tasks[0].frame",
     "not a frame"),
    (panda("[{frame: panda_hand_tcp, plane: {normal: [0, 0, 0]}}]"),
     "tasks[0].plane.normal", "nonzero"),
    (panda("[{frame: panda_hand_tcp, plane: {normal: [0, 0, 1]}, point: fixed}]"),
     "tasks[0]", "exactly one"),
    (panda("[{frame: panda_hand_tcp, point: moving}]"), "tasks[0].point", "fixed"),
    (panda(goal="{move: {frame: panda_hand_tcp, by: [0, 0, 0.2]}}"), "goal.move",
     "did not converge"),  # up, off the plane
    (panda(goal="[0, -0.5, 0, -2.35619449019, 0, 1.57079632679, 0.785]"),  # z moves
     "goal", "violates"),
    (panda().replace("start: [0,", "start: [3.5,"), "start.panda_joint1", "limits"),
    (panda().replace("panda_finger_joint1: 0,", "panda_finger_joint1: 1.0e+300,"),
     "robot.locked.panda_finger_joint1", "limits"),
    (panda(extra="obstacles: [{type: sphere, center: [0.3, 0, 0.49], radius: 0.02, "
           "frames: [panda_hand_tcp]}]\n"), "obstacles[0]", "inside"),
    (panda(extra="obstacles: [{type: sphere, center: [0.3, 0, 0.49], radius: 0.02, "
           "frames: [tool]}]\n"), "obstacles[0].frames[0]", "not a frame"),
    (panda(extra="obstacles: [{type: circle, center: [0.3, 0], radius: 0.02, "
           "frames: [panda_hand_tcp]}]\n"), "obstacles[0].type", "sphere, box"),
    (panda().replace("metric: {k: 1.0e4}", "metric: {k: 1.0e4, form: seed}"),
     "metric.form", "projector"),
])
def test_bad_robot_input_is_one_located_error(text, field, words):
    with pytest.raises(ProblemValueError) as info:
        problem_from_text(text, "robot.yaml")
    assert info.value.field == field and words in str(info.value), str(info.value)
    assert "\n" not in str(info.value)


def test_without_pinocchio_a_robot_file_says_what_to_install(monkeypatch):
    from motionsketch_cli.backends.pinocchio import kinematics

    monkeypatch.setattr(kinematics, "available", lambda: False)
    with pytest.raises(ProblemValueError, match=r"pip install 'motionsketch\[robots\]'"):
        problem_from_text(panda(), "robot.yaml")


def test_the_result_file_keeps_the_frames_and_the_model(tmp_path):
    import h5py

    from motionsketch_cli import write_result

    problem = load_problem(PROBLEMS / "panda_plane.yaml")
    s = solve(problem)
    path = write_result(tmp_path / "panda.h5", s)
    with h5py.File(path) as f:
        assert f.attrs["robot_model"] == "panda"
        planned = f["frames/panda_hand_tcp/planned"][()]
        followed = f["frames/panda_hand_tcp/corrected"][()]
        assert planned.shape == (len(f["t"]), 3) and "frames/panda_hand_tcp/followed" in f
        kin = problem.system.kinematics
        np.testing.assert_allclose(planned[0], kin.placement(problem.start, "panda_hand_tcp")[0])
        # the tool stays on its plane (z of the start) and ends 0.3 m over in y
        assert np.abs(followed[:, 2] - planned[0, 2]).max() < 1e-9
        np.testing.assert_allclose(followed[-1] - followed[0], [0, 0.3, 0], atol=1e-8)
        assert list(f["controls/u"].attrs["names"]) == list(problem.state_names)


@pytest.mark.parametrize("L", [2, 16])
def test_the_urdf_arm_chain_solves_on_its_line(tmp_path, L):
    """scripts/arm_chain.py --urdf: the planar L-link arm from a URDF, the tip on x = x0
    while it rises by L sqrt(2)/2 (two_link_vertical's motion for L = 2, in relative
    angles); L = 16, where the symbolic route fails, solves (timed in bench_scale.py)."""
    import sys

    sys.path.insert(0, str(PROBLEMS.parent / "scripts"))
    from arm_chain import arm_chain_robot_yaml, arm_chain_urdf

    (tmp_path / "arm.urdf").write_text(arm_chain_urdf(L))
    (tmp_path / "arm.yaml").write_text(arm_chain_robot_yaml(L, "arm.urdf"))
    problem = load_problem(tmp_path / "arm.yaml")
    assert problem.n == L and problem.system.urdf.startswith("<?xml")
    s = solve(problem)
    assert s.status == Status.FINISHED, s.message
    assert s.controls.errors.final_state_error < 2e-3
    assert s.corrected.errors.final_state_error < 1e-7
    assert s.corrected.errors.max_constraint_followed < 1e-8
    # the tip really stays on the line and reaches the symbolic file's goal height
    tip = problem.system.kinematics.placement
    x0 = tip(problem.start, "tip")[0]
    assert abs(tip(s.corrected.followed[-1], "tip")[0][0] - x0[0]) < 1e-8
    np.testing.assert_allclose(tip(problem.goal, "tip")[0][1] - x0[1], L * np.sqrt(2) / 2,
                               atol=1e-9)


def test_the_barrier_keeps_the_tool_off_a_sphere_on_its_optimal_path():
    """panda_obstacle: the sphere sits on panda_plane's optimal tool path.  Without the
    barrier (c = 0) the plan passes through it; with it the plan goes around in the plane,
    for a little more energy, still on the tasks and landed."""
    import dataclasses

    problem = load_problem(PROBLEMS / "panda_obstacle.yaml")
    free = solve(dataclasses.replace(problem, barrier=(0.0, problem.barrier[1])))
    assert free.status == Status.COLLIDES  # finished, but through the sphere
    assert free.corrected.errors.min_clearance < -0.009  # through the 1 cm sphere's middle
    s = solve(problem)
    assert s.status == Status.FINISHED and s.model.has_barrier
    assert s.controls.errors.min_clearance_planned > 0
    assert s.corrected.errors.min_clearance > 0.005  # measured 9.3 mm
    assert s.corrected.errors.final_state_error < 1e-8
    assert s.corrected.errors.max_constraint_followed < 1e-9
    energy, energy_free = s.corrected.errors.energy, free.corrected.errors.energy
    assert energy_free < energy < 1.1 * energy_free  # measured 2.4% more for the detour
    # the clearance is the true distance of the frame along the whole path (between the grid
    # points too): recompute it from the kinematics on the dense path
    from motionsketch_cli.controls.knots import dense_path

    c = s.corrected
    o = problem.obstacles[0].shape
    for x in (c.followed, dense_path(s.system, c.t, c.followed, c.u)):
        tip = problem.system.kinematics.frames(x, ("panda_hand_tcp",))["panda_hand_tcp"][0]
        gap = np.linalg.norm(tip - o.center, axis=-1) - o.radius - o.margin
        assert gap.min() >= c.errors.min_clearance - 1e-12
    assert gap.min() == pytest.approx(c.errors.min_clearance, abs=1e-12)


@pytest.mark.slow
def test_a_robot_result_reads_back_and_plots_its_frames(tmp_path):
    from motionsketch_cli import write_result
    from motionsketch_cli.cli.plot import plot_result
    from motionsketch_cli.io.store import read_result

    s = solve(load_problem(PROBLEMS / "panda_obstacle.yaml"))
    stored = read_result(write_result(tmp_path / "po.h5", s))
    assert stored.obstacles == ()  # none in the joints' coordinates ...
    (sphere,) = stored.workspace_obstacles  # ... one in the world's
    np.testing.assert_allclose(sphere.center, s.problem.obstacles[0].shape.center)
    assert set(stored.frames["panda_hand_tcp"]) == {"planned", "followed", "corrected"}
    out = plot_result(stored, tmp_path / "po.png")
    assert out.stat().st_size > 10_000


def test_the_joint_limits_are_checked_along_the_paths(tmp_path):
    from motionsketch_cli import write_result
    from motionsketch_cli.io.store import read_result

    s = solve(load_problem(PROBLEMS / "panda_plane.yaml"))
    assert s.corrected.errors.max_limit_excess == 0.0  # measured: well inside
    model = s.compiled
    lower, upper = model.state_limits
    x = s.corrected.followed.copy()
    x[40, 3] = upper[3] + 0.25  # joint 4 past its upper limit by 0.25 rad
    from motionsketch_cli.controls.table import limit_excess

    assert limit_excess(model, x) == pytest.approx(0.25)
    stored = read_result(write_result(tmp_path / "pp.h5", s))
    assert stored.errors_corrected["max_limit_excess"] == 0.0
    # a symbolic problem has no limits: no key
    symbolic = solve(load_problem(PROBLEMS / "two_link_vertical.yaml"), method="steady")
    assert symbolic.controls.errors.max_limit_excess is None
