"""Robot problems in joint space and ends given as frame poses (issue 31, deliverable 1).

Without ``tasks`` a robot problem has no constraint: F_c is (n, 0), so G = I and the controls
are the joint velocities; the minimum of int |qdot|^2 over [0, 1] is then known exactly, the
straight line in joint space with energy |q_goal - q_start|^2 (a closed-form check, like the
flat metric's). A start or goal ``{frame, position, orientation}`` is solved by the inverse
kinematics of ``backends/pinocchio/ik.py`` within the joint limits.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from typer.testing import CliRunner  # noqa: E402

from motionsketch_cli import load_problem, solve  # noqa: E402
from motionsketch_cli.backends.pinocchio import ik  # noqa: E402
from motionsketch_cli.cli.app import app  # noqa: E402
from motionsketch_cli.errors import ProblemValueError  # noqa: E402
from motionsketch_cli.load import problem_from_text  # noqa: E402
from motionsketch_cli.status import Status  # noqa: E402

from .conftest import PROBLEMS  # noqa: E402

runner = CliRunner()
TCP = "panda_hand_tcp"
READY = ("{panda_joint1: 0, panda_joint2: -pi/4, panda_joint3: 0, panda_joint4: -3*pi/4, "
         "panda_joint5: 0, panda_joint6: pi/2, panda_joint7: pi/4}")
HEAD = """name: joints_test
robot:
  model: panda
  locked: {panda_finger_joint1: 0, panda_finger_joint2: 0}
"""
#: A 45-degree turn about x of the tool pointing down (qx, qy, qz, qw).
TURNED = "[0.9238795325112867, -0.3826834323650898, 0, 0]"


def robot(start: str = READY, goal: str = "", extra: str = "") -> str:
    return f"{HEAD}start: {start}\ngoal: {goal}\nsolver: {{method: steady}}\n{extra}"


def pose_of(problem, q):
    return problem.system.kinematics.placement(q, TCP)


def angle_between(R, Q):
    return float(np.linalg.norm(ik.rotation_log(R @ Q.T)))


def straight_line_errors(problem, controls):
    t = controls.t[:, None]
    line = problem.start + t * (problem.goal - problem.start)
    return (float(np.abs(controls.planned - line).max()),
            float(np.abs(controls.followed - line).max()))


@pytest.mark.parametrize("options", [{}, {"method": "steady", "discretisation": "differences"},
                                     {"method": "flow", "discretisation": "differences",
                                      "s_max": 10.0}])
def test_a_tasks_free_panda_plans_the_straight_line_in_joint_space(options):
    problem = load_problem(PROBLEMS / "panda_joints.yaml")
    # the sketch is bent: the GHF has something to straighten
    t = np.linspace(0, 1, 201)
    v = problem.sketch(t)
    dq = problem.goal - problem.start
    optimum = float(dq @ dq)  # int_0^1 |qdot|^2 of the straight line, the minimum
    sketch_energy = float(np.trapezoid(np.sum(np.gradient(v, t, axis=0) ** 2, axis=1), t))
    assert sketch_energy > optimum + 0.5
    s = solve(problem, **options)
    assert s.status == Status.FINISHED
    assert s.model.m == 0 and s.controls.names == problem.state_names
    for controls in (s.controls, s.corrected):
        assert controls.errors.energy == pytest.approx(optimum, rel=1e-10)
        planned, followed = straight_line_errors(problem, controls)
        assert planned < 1e-9 and followed < 1e-9
        assert np.abs(controls.u - dq).max() < 1e-8  # constant joint velocities
    assert s.corrected.errors.final_state_error <= 1e-8
    assert s.controls.errors.max_limit_excess == 0.0


def test_check_prints_a_joint_space_problem():
    out = runner.invoke(app, ["check", str(PROBLEMS / "panda_joints.yaml")])
    assert out.exit_code == 0, out.output
    text = " ".join(out.output.split())
    assert "0 inadmissible covectors, 7 controls" in text
    assert "no tasks: a motion in joint space" in text
    assert "G = I whatever k" in text
    assert "reach rank 7 at depth 0" in text  # Chow's condition from P = I


def test_an_ik_goal_meets_its_pose_and_the_plan_lands_on_it():
    text = robot(goal=f"{{frame: {TCP}, position: [0.4, -0.3, 0.3], orientation: {TURNED}}}")
    problem = problem_from_text(text, "joints.yaml")
    pose = dict(problem.system.poses)["goal"]
    p, R = pose_of(problem, problem.goal)
    assert np.abs(p - [0.4, -0.3, 0.3]).max() <= 1e-10
    want = ik.quaternion_matrix(np.array([0.9238795325112867, -0.3826834323650898, 0, 0]))
    assert angle_between(R, want) <= 1e-10
    assert pose.position_error <= 1e-10 and pose.orientation_error <= 1e-10
    kin = problem.system.kinematics
    assert np.all(kin.lower <= problem.goal) and np.all(problem.goal <= kin.upper)
    s = solve(problem)
    assert s.status == Status.FINISHED
    assert s.corrected.errors.final_state_error <= 1e-8
    p_end, R_end = pose_of(problem, s.corrected.followed[-1])
    assert np.abs(p_end - [0.4, -0.3, 0.3]).max() <= 1e-8 and angle_between(R_end, want) < 1e-8
    dq = problem.goal - problem.start
    assert s.corrected.errors.energy == pytest.approx(float(dq @ dq), rel=1e-10)


def test_a_position_goal_leaves_the_orientation_free():
    problem = problem_from_text(robot(goal=f"{{frame: {TCP}, position: [0.4, 0.3, 0.5]}}"))
    assert np.abs(pose_of(problem, problem.goal)[0] - [0.4, 0.3, 0.5]).max() <= 1e-10
    assert dict(problem.system.poses)["goal"].orientation is None


@pytest.mark.parametrize("seed", ["", f", seed: {READY}"])
def test_a_start_pose_is_solved_from_the_neutral_or_a_seed(seed):
    start = f"{{frame: {TCP}, position: [0.4, -0.3, 0.3], orientation: [1, 0, 0, 0]{seed}}}"
    goal = f"{{frame: {TCP}, position: [0.4, 0.3, 0.5], orientation: {TURNED}}}"
    problem = problem_from_text(robot(start=start, goal=goal))
    poses = dict(problem.system.poses)
    assert poses["start"].seed == ("seed" if seed else "neutral")
    p, R = pose_of(problem, problem.start)
    assert np.abs(p - [0.4, -0.3, 0.3]).max() <= 1e-10
    assert angle_between(R, np.diag([1.0, -1.0, -1.0])) <= 1e-10
    kin = problem.system.kinematics
    assert np.all(kin.lower <= problem.start) and np.all(problem.start <= kin.upper)
    assert poses["goal"].position_error <= 1e-10


@pytest.mark.parametrize("goal, field, words", [
    (f"{{frame: {TCP}, position: [2.0, 0.3, 0.5]}}", "goal.position", "out of reach"),
    (f"{{frame: {TCP}, position: [0.4, 0.3, 0.5], orientation: [1, 0, 0, 1]}}",
     "goal.orientation", "unit quaternion"),
    ("{frame: tool_tip, position: [0.4, 0.3, 0.5]}", "goal.frame", "not a frame"),
    (f"{{frame: {TCP}, orientation: [1, 0, 0, 0]}}", "goal", "position: [x, y, z]"),
    (f"{{frame: {TCP}, position: [0.4, 0.3]}}", "goal.position", "3 numbers"),
    (f"{{frame: {TCP}, position: [0.4, 0.3, 0.5], at: 1}}", "goal.at", "unknown key"),
    (f"{{frame: {TCP}, position: [0.4, 0.3, 0.5], seed: [0, 1]}}", "goal.seed",
     "expected 7 values"),
])
def test_a_bad_pose_goal_is_one_located_error_with_exit_2(goal, field, words, tmp_path):
    path = tmp_path / "joints.yaml"
    path.write_text(robot(goal=goal))
    with pytest.raises(ProblemValueError) as info:
        load_problem(path)
    assert info.value.field == field and words in str(info.value), str(info.value)
    assert "\n" not in str(info.value)
    out = runner.invoke(app, ["check", str(path)])
    assert out.exit_code == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{path}:6: `{field}`: "), out.stderr
    assert words in lines[0]


def test_an_unreachable_start_pose_names_the_start(tmp_path):
    text = robot(start=f"{{frame: {TCP}, position: [0, 0, 2.0]}}", goal=READY)
    with pytest.raises(ProblemValueError) as info:
        problem_from_text(text, "joints.yaml")
    assert info.value.field == "start.position" and "from the neutral" in str(info.value)


TASKS = (f"tasks: [{{frame: {TCP}, plane: {{normal: [0, 0, 1]}}}}, "
         f"{{frame: {TCP}, orientation: fixed}}]\nmetric: {{k: 1.0e4}}\n")


@pytest.mark.parametrize("turn", [False, True])
def test_tasks_with_a_pose_goal_keep_the_tasks(turn):
    # panda_plane's tool, level on its plane, moved by a pose in that plane (with its start
    # orientation, which the tasks keep anyway, or without)
    plane = load_problem(PROBLEMS / "panda_plane.yaml")
    p0, R0 = plane.system.kinematics.placement(plane.start, TCP)
    target = p0 + [0, 0.3, 0]
    goal = (f"{{frame: {TCP}, position: [{', '.join(repr(float(c)) for c in target)}]"
            + (f", orientation: [{', '.join(repr(float(c)) for c in _quaternion(R0))}]}}"
               if turn else "}"))
    problem = problem_from_text(robot(goal=goal, extra=TASKS))
    p, R = pose_of(problem, problem.goal)
    assert np.abs(p - target).max() <= 1e-10 and angle_between(R, R0) <= 1e-10
    if not turn:  # `goal: move`'s equations: its goal (the orientation rows are redundant,
        # and move the damped iteration elsewhere on the 1-dimensional set of solutions)
        assert np.abs(problem.goal - plane.goal).max() < 1e-9
    s = solve(problem)
    assert s.status == Status.FINISHED
    assert s.corrected.errors.final_state_error <= 1e-8
    assert s.corrected.errors.max_constraint_followed <= 1e-9
    if not turn:
        assert s.corrected.errors.energy == pytest.approx(0.83909, abs=1e-4)  # panda_plane's


def test_tasks_with_a_pose_goal_off_the_tasks_is_refused():
    tasks = f"tasks: [{{frame: {TCP}, plane: {{normal: [0, 0, 1]}}}}]\n"
    with pytest.raises(ProblemValueError) as info:
        problem_from_text(robot(goal=f"{{frame: {TCP}, position: [0.3, 0.2, 0.2]}}",
                                extra=tasks))
    assert info.value.field == "goal.position" and "the tasks" in str(info.value)


def _quaternion(R):
    """[x, y, z, w] of a rotation (for the test's goal; w > 0 branch, fine here)."""
    w = np.sqrt(max(1 + np.trace(R), 0)) / 2
    if w > 1e-3:
        return np.array([(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
                         (R[1, 0] - R[0, 1]) / (4 * w), w])
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = np.sqrt(max(1 + R[i, i] - R[j, j] - R[k, k], 0)) * 2
    q = np.empty(4)
    q[i], q[j], q[k] = s / 4, (R[j, i] + R[i, j]) / s, (R[k, i] + R[i, k]) / s
    q[3] = (R[k, j] - R[j, k]) / s
    return q


# ---- the IK's pieces, on their own ---------------------------------------------------------

def test_the_ik_keeps_the_joint_limits_by_its_active_set():
    # r = A q - b: a line of solutions, the least-norm one outside the box, others inside
    A = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]])
    b = np.array([1.0, 1.0])
    lower, upper = np.array([-1.0, -1.0, -1.0]), np.array([1.0, 0.2, 1.0])
    solved = ik.solve(lambda q: (A @ q - b, A), np.zeros(3), lower, upper)
    assert solved.converged and np.abs(A @ solved.q - b).max() < 1e-12
    assert np.all(lower <= solved.q) and np.all(solved.q <= upper)
    # a target outside the box: the nearest point within it, and not converged
    far = ik.solve(lambda q: (q - 3.0, np.eye(3)), np.zeros(3), lower, upper)
    assert not far.converged and np.allclose(far.q, upper)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 0.3, 2.0, np.pi - 1e-6, np.pi])
def test_rotation_log_inverts_the_quaternions_rotation(angle):
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    q = np.concatenate([np.sin(angle / 2) * axis, [np.cos(angle / 2)]])
    R = ik.quaternion_matrix(q)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-15) and np.linalg.det(R) > 0
    e = ik.rotation_log(R)
    assert np.linalg.norm(e) == pytest.approx(angle, abs=1e-9)
    if angle > 1e-6:
        assert np.allclose(e / np.linalg.norm(e), axis, atol=1e-6)


def test_joint_limits_given_in_the_file_replace_the_models(tmp_path, capsys):
    """robot.limits narrows or widens a joint's position limits: panda_joints' goal (joint 1
    at 1.2) is refused where joint 1 may reach only 0.5, and a goal beyond the model's joint 4
    limit (-0.0698, example-robot-data's) is accepted where the file widens it (VAMP's Panda
    allows 0.0873)."""
    from motionsketch_cli.cli.app import run

    text = (PROBLEMS / "panda_joints.yaml").read_text()
    assert "  model: panda\n" in text
    narrow = tmp_path / "narrow.yaml"
    narrow.write_text(text.replace("  model: panda\n",
                                   "  model: panda\n  limits: {panda_joint1: [-0.1, 0.5]}\n"))
    assert run(["check", str(narrow)]) == 2
    assert "outside its limits [-0.1, 0.5]" in capsys.readouterr().err
    wide = tmp_path / "wide.yaml"
    wide.write_text(text.replace("  model: panda\n",
                                 "  model: panda\n  limits: {panda_joint4: [-3.1416, 0.0873]}\n")
                    .replace("panda_joint4: -1.8", "panda_joint4: -0.04"))
    problem = load_problem(wide)
    i = problem.state_names.index("panda_joint4")
    assert problem.goal[i] == -0.04
    assert problem.system.kinematics.upper[i] == 0.0873
    for bad, words in (("{panda_joint4: [1, -1]}", "lower < upper"),
                       ("{nothing: [0, 1]}", "not a joint"),
                       ("{panda_joint4: [0]}", "[lower, upper]")):
        path = tmp_path / "bad.yaml"
        path.write_text(text.replace("  model: panda\n", f"  model: panda\n  limits: {bad}\n"))
        assert run(["check", str(path)]) == 2
        err = capsys.readouterr().err
        assert "robot.limits" in err and words in err and err.count("\n") == 1, err


@pytest.mark.parametrize("kind", ["spline", "chebyshev"])
def test_a_tasks_free_robot_follows_the_exact_integral_of_its_controls(kind):
    # xdot = u whatever q: the followed path is the start plus the control's integral,
    # computed exactly (the spline's antiderivative, the Chebyshev series' integral): Gauss-
    # Legendre on each interval between the times (and the knots), exact for the degrees
    # here, gives the same to rounding (DOP853 at rtol 1e-13 misses a random spline by 2e-9)
    from motionsketch_cli.controls.follow import follow
    from motionsketch_cli.discretise import chebyshev
    from motionsketch_cli.load import compile_problem
    from motionsketch_cli.splines import CubicSpline  # the tool's controls' spline
    from motionsketch_cli.systems import control_system

    problem = load_problem(PROBLEMS / "panda_joints.yaml")
    system = control_system(compile_problem(problem, check=False), problem.horizon)
    assert system.state_free
    rng = np.random.default_rng(5)
    if kind == "spline":
        t = np.linspace(0.0, 1.0, 40)
        control = CubicSpline(t, rng.standard_normal((40, 7)), axis=0)
    else:
        t = np.linspace(0.0, 1.0, 33)
        control = chebyshev.Polynomial(rng.standard_normal((17, 7)))
    x, message = follow(system, t, control, problem.start)
    assert "exactly" in message and x.shape == (len(t), 7)
    nodes, weights = np.polynomial.legendre.leggauss(12)  # exact to degree 23
    cuts = np.union1d(t, control.x if kind == "spline" else t)
    pieces = [(b - a) / 2 * (weights @ control((a + b) / 2 + (b - a) / 2 * nodes))
              for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    exact = problem.start + np.vstack([np.zeros(7), np.cumsum(pieces, axis=0)])
    exact = exact[np.searchsorted(cuts, t)]
    assert np.abs(x - exact).max() < 1e-13
    assert (x[0] == problem.start).all()


@pytest.mark.parametrize("obstacle, solver, expected", [
    ("{type: sphere, center: [0.6, 0.4, 0.9], radius: 0.05}", "", ("steady", True)),
    ("{type: sphere, center: [0.6, 0.4, 0.9], radius: 0.05}", "solver: {method: flow}\n",
     ("flow", True)),
    ("{type: sphere, center: [0.6, 0.4, 0.9], radius: 0.05}", "solver: {descent: false}\n",
     ("steady", False)),
    ("{type: box, center: [0.6, 0.4, 0.9], size: [0.1, 0.1, 0.1]}", "", ("flow", False)),
], ids=["spheres", "method given", "descent given", "a box"])
def test_a_joint_space_scene_of_spheres_defaults_to_the_descent(obstacle, solver, expected):
    """Among spheres alone (one barrier in both forms) a joint-space robot problem is solved
    steady from the descent, as by exact distances (backends.pinocchio.defaults); what the
    file's `solver` says stands; a box keeps the superellipse form's default."""
    goal = READY.replace("panda_joint1: 0", "panda_joint1: 1.0")
    text = (f"{HEAD}start: {READY}\ngoal: {goal}\nsketch: {{planner: none}}\nobstacles:\n"
            f"  - {obstacle}\n{solver}")
    problem = problem_from_text(text, "<string>")
    assert (problem.solver.method, problem.solver.descent) == expected
