"""A sampling planner's path as the sketch (issue 31, deliverable 6), and a MoveIt scene's
allowed collision matrix (deliverable 5).

The pieces are checked against independent facts: the waypoint sketch passes through its
waypoints at times proportional to the polygon's length, the shortening keeps only what a
straight segment cannot bypass, the matrix's allowed pairs are those its booleans say; then
on the shipped scene with a shelf across the straight line, the planner's sketch is clear
of everything (the link spheres against the exact shapes, self-collision included, densely),
and the GHF's delivered path from it lands and keeps clear (checked independently of the
barrier: the exact distances of the spheres on the followed path).
"""

from __future__ import annotations

import numpy as np
import pytest

from motionsketch_cli.backends.pinocchio.planner import shorten
from motionsketch_cli.spec.scene import allowed_pairs
from motionsketch_cli.spec.sketch import Sketch
from motionsketch_cli.spec.yaml import Fields, read_yaml


def test_a_waypoint_sketch_runs_along_its_polygon_at_a_uniform_speed():
    points = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [3.0, 4.0]])  # one repeated
    sketch = Sketch.from_waypoints(points)
    # lengths 3 then 4 of 7: the corner at t = 3/7
    assert sketch(np.array([0.0, 3 / 7, 1.0])) == pytest.approx(points[:3], abs=1e-15)
    assert sketch(np.array([1.5 / 7]))[0] == pytest.approx([1.5, 0.0])
    assert sketch.waypoints == pytest.approx(points[:3])
    again = Sketch.from_dict(sketch.to_dict())  # what the compile cache keeps
    assert again == sketch and (again(np.linspace(0, 1, 9)) == sketch(np.linspace(0, 1, 9))).all()
    assert Sketch.from_expressions([0]).waypoints is None
    with pytest.raises(ValueError, match="finite"):
        Sketch.from_waypoints(np.array([[0.0, np.nan], [1.0, 1.0]]))


def test_shortening_keeps_the_waypoints_no_straight_segment_bypasses():
    # a wall at x = 1 for y < 1: the segment from (0, 0) must pass above (1, 1)
    points = np.array([[0, 0], [0, 0.5], [0.5, 1.2], [1, 1.2], [1.5, 1.2], [2, 0]], float)

    def motion(a, b):
        s = np.linspace(0, 1, 201)[:, None]
        q = a + s * (b - a)
        return bool(((np.abs(q[:, 0] - 1) > 0.05) | (q[:, 1] > 1)).all())

    short = shorten(points, motion)
    assert (short[0] == points[0]).all() and (short[-1] == points[-1]).all()
    assert len(short) < len(points)
    assert all(motion(a, b) for a, b in zip(short[:-1], short[1:], strict=True))
    straight = np.array([[0, 0], [2, 0]], float)
    assert (shorten(straight, motion) == straight).all()


def _fields(text: str) -> Fields:
    data, lines = read_yaml(text, "scene.yaml")
    return Fields(data, lines, "scene.yaml", ())


def test_the_allowed_matrix_gives_the_pairs_its_booleans_allow():
    text = """acm:
  entry_names: [a, b, c]
  entry_values:
    - [false, true, false]
    - [true, false, false]
    - [false, true, false]
"""
    fields = _fields(text)
    pairs = allowed_pairs(fields, fields.data["acm"], "acm")
    # (a, b) both ways; (c, b) one way only: allowed, as MoveIt reads it
    assert pairs == {frozenset("ab"), frozenset("bc")}
    assert allowed_pairs(fields, None) == frozenset()


@pytest.mark.parametrize("matrix, message", [
    ("{entry_names: [a, b], entry_values: [[false, true]]}", "expected 2 rows"),
    ("{entry_names: [a, b], entry_values: [[false, 1], [true, false]]}", "booleans"),
    ("{entry_names: [a, 3], entry_values: []}", "names"),
    ("{entry_names: [a], entry_values: [[false]], extra: 1}", "extra"),
])
def test_a_bad_allowed_matrix_is_a_located_error(matrix, message):
    from motionsketch_cli.errors import ProblemError

    fields = _fields(f"acm: {matrix}\n")
    with pytest.raises(ProblemError, match=message) as info:
        allowed_pairs(fields, fields.data["acm"], "acm")
    assert "scene.yaml:1" in str(info.value)


# ---- the planner's sketch on a robot (OMPL and Pinocchio) ------------------------------------
POST = """name: panda_post
robot: {{model: panda, locked: {{panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}}}}
start: [-1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
goal: [1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
obstacles:
  - {{type: box, center: [0.5, 0.0, 0.4], size: [0.06, 0.06, 0.8]}}
metric: {{barrier: {{form: distance}}}}
{sketch}"""


def _robot_test():
    pytest.importorskip("pinocchio")
    pytest.importorskip("example_robot_data")


@pytest.fixture(scope="module")
def post():
    """The Panda sweeping its first joint past a post that the straight line goes through."""
    _robot_test()
    pytest.importorskip("ompl")
    from motionsketch_cli import problem_from_text

    return problem_from_text(POST.format(sketch=""), "post.yaml")


def test_where_the_straight_line_collides_the_planner_draws_a_clear_sketch(post):
    from motionsketch_cli.backends.pinocchio.checker import Checker
    from motionsketch_cli.spec.obstacles import min_clearance

    plan = post.system.plan
    assert plan is not None and plan.planner == "rrt_connect"
    assert post.solver.method == "steady"  # a planner's sketch: steady unless the file says
    assert post.solver.descent and post.solver.discretisation == "differences"
    t = np.linspace(0, 1, 2001)
    straight = post.start + t[:, None] * (post.goal - post.start)
    assert min_clearance(post.obstacles, straight).min() < 0  # why a planner is needed
    sketch = post.sketch(t)
    assert sketch[0] == pytest.approx(post.start) and sketch[-1] == pytest.approx(post.goal)
    assert post.sketch.waypoints == pytest.approx(plan.waypoints)
    # clear by the exact distances (numpy's, not the planner's C), between its own checks
    assert min_clearance(post.obstacles, sketch).min() > 0
    kin = post.system.kinematics
    assert ((sketch >= kin.lower) & (sketch <= kin.upper)).all()
    checker = Checker(kin, post.obstacles, post.system.self_pairs)
    assert checker.clearance(sketch).min() > 0


def test_the_gh_flow_deforms_the_planners_sketch_into_a_clear_landed_path(post, tmp_path):
    import h5py

    from motionsketch_cli import solve, write_result
    from motionsketch_cli.backends.pinocchio.checker import Checker
    from motionsketch_cli.status import Status

    solution = solve(post)
    assert solution.status is Status.FINISHED, solution.message
    assert solution.final_state_error < 1e-10  # x = u: its followed path is the integral
    # the landed controls replayed exactly: no tasks, so q' = u, and the end is the start plus
    # the integral of their spline
    from scipy.interpolate import CubicSpline

    knots = solution.corrected.knots
    end = post.start + CubicSpline(knots.t, knots.u, axis=0).integrate(knots.t[0], knots.t[-1])
    assert np.abs(end - post.goal).max() < 1e-12
    # the delivered path checked apart from the barrier: the C checker's exact distances on
    # the path cut 16 times finer than the grid
    x = solution.delivered.followed
    s = np.linspace(0, 1, 17)[:-1, None, None]
    dense = (x[:-1] + s * (x[1:] - x[:-1])).reshape(-1, x.shape[1])
    checker = Checker(post.system.kinematics, post.obstacles, post.system.self_pairs)
    assert checker.clearance(dense).min() > 0
    assert solution.delivered.errors.max_limit_excess == 0.0
    length = np.linalg.norm(np.diff(x, axis=0), axis=1).sum()
    polygon = np.linalg.norm(np.diff(post.system.plan.waypoints, axis=0), axis=1).sum()
    assert length < polygon  # the deformed path is shorter than the sketch it came from
    out = write_result(tmp_path / "post.h5", solution)
    with h5py.File(out) as f:
        assert f["sketch/waypoints"][()] == pytest.approx(post.system.plan.waypoints)
    from motionsketch_cli import read_result
    from motionsketch_cli.cli.plot import plot_result

    stored = read_result(out)
    body = stored.body  # the spheres along the delivered path, as the checker places them
    assert body["radius"].shape == (59,) and body["delivered"].shape == (len(x), 59, 3)
    from motionsketch_cli.spec.obstacles import min_clearance

    assert min_clearance(post.obstacles, x).min() == pytest.approx(
        min(float(np.min(o.shape.distance(body["delivered"][:, [post.system.body.frames.index(
            f) for f in o.frames]]))) for o in post.obstacles), abs=1e-12)
    assert plot_result(stored, tmp_path / "post.png").stat().st_size > 10_000


def test_check_names_the_planner_and_the_barrier(tmp_path):
    _robot_test()
    pytest.importorskip("ompl")
    from typer.testing import CliRunner

    from motionsketch_cli.cli.app import app

    problem = tmp_path / "post.yaml"
    problem.write_text(POST.format(sketch=""))
    result = CliRunner().invoke(app, ["check", str(problem)])
    assert result.exit_code == 0, result.output
    assert "rrt_connect's collision-free path" in result.output
    assert "by their exact distance" in result.output


@pytest.mark.parametrize("sketch, field, message", [
    ("sketch: {planner: prm}", "sketch.planner", "expected one of auto, none, rrt_connect"),
    ("sketch: {planner: rrt_connect, panda_joint1: -1.2 + 2.4*t}", "sketch.panda_joint1",
     "a planner draws the sketch"),
    ("sketch: {planner: auto, planner_time: 1000}", "sketch.planner_time", "at most 600"),
    ("sketch: {planner: auto, seed: -1}", "sketch.seed", "an integer"),
    ("sketch: {planner: auto, planner_margin: 2}", "sketch.planner_margin", r"in \[0, 1\] m"),
    ("sketch: {planner: none}", "sketch", "the sketch enters"),
])
def test_a_bad_planner_section_is_a_located_error(sketch, field, message):
    _robot_test()
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.errors import ProblemError

    with pytest.raises(ProblemError, match=message) as info:
        problem_from_text(POST.format(sketch=sketch), "post.yaml")
    assert "post.yaml:" in str(info.value) and f"`{field}" in str(info.value)


def test_without_ompl_the_planner_asks_for_it(monkeypatch):
    _robot_test()
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.backends.pinocchio import planner
    from motionsketch_cli.errors import ProblemError

    monkeypatch.setattr(planner, "available", lambda: False)
    with pytest.raises(ProblemError, match=r"needs OMPL: pip install 'motionsketch\[planners\]'"):
        problem_from_text(POST.format(sketch="sketch: {planner: rrt_connect}"), "post.yaml")


def test_an_imported_moveit_problem_plans_by_exact_distances_and_honours_the_matrix(tmp_path):
    _robot_test()
    from pathlib import Path

    from motionsketch_cli.backends.pinocchio import planner
    from motionsketch_cli.io.moveit import import_moveit
    from motionsketch_cli.load import load_problem

    data = Path(__file__).parent / "data" / "mbm"
    out = tmp_path / "pick.yaml"
    import_moveit(data / "table_pick_request0001.yaml", data / "table_pick_scene0001.yaml", out)
    text = out.read_text()
    assert "metric: {barrier: {form: distance, reach: 0.1}}" in text
    assert "sketch: {planner: auto}" in text
    if not planner.available():  # the straight line of this one collides: no load without
        return
    problem = load_problem(out)
    pairs = problem.system.self_pairs
    allowed = [(a, b) for a, b, why in pairs.excluded if "scene" in why]
    assert allowed  # the scene's matrix allows some link pairs beyond the SRDF's
    checked = {frozenset(p) for p in pairs.checked}
    assert not any(frozenset(p) in checked for p in allowed)


def test_the_native_clearance_finds_the_same_worst_point_as_numpy(post):
    import dataclasses

    from motionsketch_cli.controls.table import clearance
    from motionsketch_cli.load import compile_problem

    model = compile_problem(post)
    assert model.body_clearance is not None
    x = post.sketch(np.linspace(0, 1, 801))
    fast = clearance(model, post.obstacles, x)
    slow = clearance(dataclasses.replace(model, body_clearance=None), post.obstacles, x)
    # the value measured by the obstacles' own distances (at one point by Pinocchio's
    # kinematics, at all by the batched joint tree: the same to rounding), and its name
    assert fast[1] == slow[1] and fast[0] == pytest.approx(slow[0], rel=0, abs=1e-14)


def test_a_planned_polygon_that_grazes_an_obstacle_between_its_samples_is_drawn_again(
        monkeypatch):
    _robot_test()
    pytest.importorskip("ompl")
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.backends.pinocchio import planner
    from motionsketch_cli.spec.obstacles import min_clearance

    real, calls = planner.plan, []

    def first_through_the_post(valid, motion, start, goal, *args, **kwargs):
        calls.append(1)
        if len(calls) == 1:  # as if the samples had missed the post: the straight line
            return planner.Plan(np.stack([start, goal]), 2, 0.0, "rrt_connect")
        return real(valid, motion, start, goal, *args, **kwargs)

    monkeypatch.setattr(planner, "plan", first_through_the_post)
    problem = problem_from_text(POST.format(sketch=""), "post.yaml")
    assert len(calls) == 2
    assert min_clearance(problem.obstacles, problem.sketch(np.linspace(0, 1, 2001))).min() > 0


@pytest.mark.parametrize("extra, field", [
    ("metric: {barrier: {form: exact}}", "metric.barrier.form"),
    ("metric: {barrier: {form: [1]}}", "metric.barrier.form"),
    ("sketch: {planner: [rrt_connect]}", "sketch.planner"),
    ("sketch: {planner_time: .nan}", "sketch.planner_time"),
    ("sketch: {planner_time: .inf}", "sketch.planner_time"),
    ("sketch: {planner_time: -1}", "sketch.planner_time"),
    ("sketch: {seed: true}", "sketch.seed"),
    ("sketch: {seed: 1.5}", "sketch.seed"),
    ("sketch: {planner_margin: .nan}", "sketch.planner_margin"),
    ("sketch: [1, 2]", "sketch"),
])
def test_hostile_planner_and_barrier_fields_are_located_one_line_errors(extra, field):
    _robot_test()
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.errors import ProblemError

    text = POST.format(sketch="").replace("metric: {barrier: {form: distance}}\n", "")
    with pytest.raises(ProblemError) as info:
        problem_from_text(text + extra + "\n", "post.yaml")
    message = str(info.value)
    assert f"`{field}`" in message and "post.yaml:" in message and "\n" not in message


def test_a_symbolic_problem_has_no_barrier_form():
    from motionsketch_cli import load_problem, problem_from_text
    from motionsketch_cli.errors import ProblemError

    from .conftest import PROBLEMS

    text = (PROBLEMS / "unicycle_obstacle.yaml").read_text()
    assert "barrier: {c: 1, p: 2}" in text
    load_problem(PROBLEMS / "unicycle_obstacle.yaml")
    with pytest.raises(ProblemError, match="form") as info:
        problem_from_text(text.replace("barrier: {c: 1, p: 2}",
                                       "barrier: {c: 1, p: 2, form: distance}"), "u.yaml")
    assert "`metric.barrier" in str(info.value)


def test_no_cache_leaves_the_cache_folder_alone_even_for_a_planner(tmp_path, monkeypatch):
    _robot_test()
    pytest.importorskip("ompl")
    from typer.testing import CliRunner

    from motionsketch_cli.cli.app import app

    cache = tmp_path / "cache"
    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(cache))
    problem = tmp_path / "post.yaml"
    problem.write_text(POST.format(sketch=""))
    result = CliRunner().invoke(app, ["solve", str(problem), "--no-cache", "-q", "-o",
                                      str(tmp_path / "post.h5")])
    assert result.exit_code == 0, result.output
    assert not cache.exists() or not any(cache.rglob("*"))  # nor the checker's library


def test_the_planner_keeps_its_margin_for_at_most_a_second(monkeypatch):
    # a margin closes narrow passages: it is tried for min(half the time, MARGIN_TIME), then
    # the rest of planner_time goes to the plan without it
    _robot_test()
    pytest.importorskip("ompl")
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.backends.pinocchio import planner, sketch

    real, budgets = planner.plan, []

    def recording(valid, motion, *args, seconds, **kwargs):
        budgets.append(seconds)
        if len(budgets) == 1:  # the margin's phase finds nothing
            raise planner.PlannerError("rrt_connect found no path")
        return real(valid, motion, *args, seconds=seconds, **kwargs)

    monkeypatch.setattr(sketch.planner_, "plan", recording)
    problem = problem_from_text(POST.format(sketch="sketch: {planner_time: 20}"), "post.yaml")
    assert problem.system.plan is not None
    assert budgets[0] <= sketch.MARGIN_TIME + 1e-6
    assert budgets[1] > 15.0  # the rest of the 20 s without the margin


def test_auto_keeps_a_straight_sketch_that_is_clear():
    # the post moved out of the sweep: the straight line is clear by the exact distances, so
    # `auto` plans nothing and the descent starts from the line
    _robot_test()
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.spec.obstacles import min_clearance

    text = POST.format(sketch="").replace("center: [0.5, 0.0, 0.4]", "center: [0.0, 0.9, 0.4]")
    problem = problem_from_text(text, "post.yaml")
    assert problem.system.plan is None and problem.sketch.waypoints is None
    t = np.linspace(0, 1, 1001)
    line = problem.start + t[:, None] * (problem.goal - problem.start)
    assert problem.sketch(t) == pytest.approx(line, abs=1e-12)
    assert min_clearance(problem.obstacles, line).min() > 0
    assert problem.solver.descent  # a scene by exact distance: the descent all the same


@pytest.mark.slow
def test_a_problems_plan_is_the_same_whatever_the_process_planned_before(tmp_path):
    """planner.reseed: OMPL's generator of seeds started again for each problem, so that a
    long-lived process (a sweep's worker, a benchmark) draws for a problem what a process of
    its own draws: the same waypoints after other problems' plans, per seed, and as the
    ``msketch`` command's own process."""
    import subprocess
    import sys

    import h5py

    _robot_test()
    pytest.importorskip("ompl")
    from motionsketch_cli.cli.app import run

    def waypoints(name: str, text: str) -> np.ndarray:
        path = tmp_path / f"{name}.yaml"
        path.write_text(text)
        assert run(["solve", str(path), "-o", str(tmp_path / f"{name}.h5"), "-q"]) == 0
        with h5py.File(tmp_path / f"{name}.h5") as f:
            return f["sketch/waypoints"][()]

    first = waypoints("a", POST.format(sketch=""))
    other = waypoints("b", POST.format(sketch="sketch: {seed: 5}"))
    again = waypoints("a2", POST.format(sketch=""))
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(other, waypoints("b2", POST.format(sketch="sketch: {seed: 5}")))
    assert first.shape != other.shape or not np.array_equal(first, other)  # the seed counts
    subprocess.run([sys.executable, "-m", "motionsketch_cli", "solve", str(tmp_path / "a.yaml"),
                    "-o", str(tmp_path / "own.h5"), "-q"], check=True, timeout=300)
    with h5py.File(tmp_path / "own.h5") as f:
        np.testing.assert_array_equal(f["sketch/waypoints"][()], first)
