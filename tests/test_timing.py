"""Timed trajectories and their exports (issue 32, deliverables 1 and 2;
:mod:`controls.timing`, :mod:`spec.timing`, :mod:`io.export`, :mod:`io.retime`).

Checked against independent facts: the time-optimal rest-to-rest motion along a line is
bang-coast-bang (or bang-bang), of known duration, approached at second order as the grid
is refined; the Panda problems' stored trajectories keep their limits by finite differences
of the stored positions (the issue's 0.1 %) and pass through the delivered path's points;
the exports read back (csv, JSON, MoveIt YAML) to the stored numbers; bad limits are one
located line; a path that cannot be timed is its own status with exit 1.
"""

from __future__ import annotations

import csv
import json

import h5py
import numpy as np
import pytest
import yaml

pytest.importorskip("toppra")

from motionsketch_cli import problem_from_text, solve  # noqa: E402
from motionsketch_cli.controls import timing as module  # noqa: E402
from motionsketch_cli.controls.timing import TimingError, time_path  # noqa: E402
from motionsketch_cli.errors import ProblemError  # noqa: E402
from motionsketch_cli.io.store import read_result, write_result  # noqa: E402
from motionsketch_cli.spec.timing import Timing  # noqa: E402
from motionsketch_cli.status import Status  # noqa: E402

from .conftest import PROBLEMS  # noqa: E402
from .helpers import assert_one_line, cli  # noqa: E402

PANDA_ACCELERATION = np.array([15, 7.5, 10, 12.5, 15, 20, 20.0])


def _optimum(length: float, v: float, a: float) -> float:
    """The least time from rest to rest over ``length`` at speed <= v, acceleration <= a."""
    return length / v + v / a if length >= v * v / a else 2 * np.sqrt(length / a)


@pytest.mark.parametrize("length", [1.0, 0.1])  # coasting at v, and never reaching it
def test_a_line_is_timed_to_the_known_optimum_at_second_order(length):
    errors = []
    for N in (50, 100, 200):
        x = np.linspace(0.0, length, N)[:, None] * np.array([1.0, 0.5])
        timed = time_path(x, Timing(np.array([2.0, 100.0]), np.array([10.0, 100.0])))
        errors.append(timed.duration / _optimum(length, 2.0, 10.0) - 1)
        assert timed.velocity_ratio <= 1 + module.SLACK
        assert timed.acceleration_ratio <= 1 + module.SLACK
    assert 0 <= errors[-1] < 1e-5
    assert errors[0] / errors[1] > 3.5 and errors[1] / errors[2] > 3.5  # O(1/N^2)


@pytest.mark.parametrize("binding", ["jerk", "acceleration", "velocity"])
def test_a_line_under_jerk_limits_takes_the_blends_least_time(binding):
    """The minimum-jerk blend over a line of length L: the jerk peaks at 60 L / T^3 (at the
    ends), the acceleration at 10 L / (sqrt 3 T^2), the velocity at 15 L / (8 T): T is the
    largest of what each limit allows."""
    length, limits = 1.0, {"velocity": 100.0, "acceleration": 100.0, "jerk": 1e6}
    limits[binding] = {"velocity": 0.5, "acceleration": 2.0, "jerk": 10.0}[binding]
    x = np.linspace(0.0, length, 100)[:, None] * np.array([1.0, 0.5])
    timed = module.time_scaled(x, Timing(np.full(2, limits["velocity"]),
                                         np.full(2, limits["acceleration"]), 4,
                                         np.full(2, limits["jerk"])))
    least = max(15 * length / (8 * limits["velocity"]),
                np.sqrt(10 * length / (np.sqrt(3) * limits["acceleration"])),
                np.cbrt(60 * length / limits["jerk"]))
    assert abs(timed.duration / least - 1) < 2e-4
    t = timed.t
    assert np.max(np.abs(np.diff(timed.q[:, 0]) / np.diff(t))) <= limits["velocity"] * 1.001
    assert np.max(np.abs(timed.qdd[:, 0])) <= limits["acceleration"] * 1.001
    jerk = np.diff(timed.qdd[:, 0]) / np.diff(t)  # by differences of the stored accelerations
    assert np.max(np.abs(jerk)) <= limits["jerk"] * 1.001
    assert timed.qd[0].tolist() == [0, 0] and np.abs(timed.qdd[[0, -1]]).max() < 1e-9
    assert timed.method == "minimum-jerk blend" and (timed.jerk == limits["jerk"]).all()


@pytest.fixture(scope="module")
def panda_timed(tmp_path_factory):
    pytest.importorskip("pinocchio")
    path = PROBLEMS / "panda_plane.yaml"
    solution = solve(problem_from_text(path.read_text(), str(path)))
    out = tmp_path_factory.mktemp("timed") / "panda_plane.h5"
    write_result(out, solution)
    return solution, out


def test_the_panda_plan_is_timed_within_its_limits_through_its_points(panda_timed):
    solution, out = panda_timed
    assert solution.status is Status.FINISHED and solution.trajectory is not None
    stored = read_result(out).trajectory
    t, q = stored["t"], stored["q"]
    v, a = stored["velocity_limit"], stored["acceleration_limit"]
    assert (a == PANDA_ACCELERATION).all()
    assert (v == solution.problem.system.kinematics.velocity).all()  # the URDF's
    # the limits by differences of the stored positions alone (the 0.1 %)
    speed = np.diff(q, axis=0) / np.diff(t)[:, None]
    assert np.max(np.abs(speed) / v) <= 1.001
    push = np.gradient(np.gradient(q, t, axis=0), t, axis=0)
    assert np.max(np.abs(push) / a) <= 1.001
    assert np.max(np.abs(speed) / v) > 0.9 or np.max(np.abs(push) / a) > 0.9  # time-optimal
    # the positions are the delivered path's (its cubic spline in s) where sampled, to 1e-9
    from scipy.interpolate import CubicSpline

    delivered = solution.delivered.followed
    grid = np.linspace(0, 1, len(delivered))
    assert np.abs(q - CubicSpline(grid, delivered)(stored["s"])).max() <= 1e-9
    # every timing.samples-th sample is a grid point's, its time rounded to the nanosecond
    samples = solution.problem.timing.samples
    half_ns = 0.5e-9 * 1.01
    sdot = np.max(np.abs(np.diff(stored["s"]) / np.diff(t)))
    assert np.abs(stored["s"][::samples] - grid).max() <= sdot * half_ns
    assert np.abs(q[::samples] - delivered).max() <= np.max(np.abs(stored["qd"])) * half_ns
    assert np.abs(t * 1e9 - np.round(t * 1e9)).max() < 1e-6
    assert stored["source"] == "corrected" and t[0] == 0 and np.all(np.diff(t) > 0)
    assert (stored["qd"][0] == 0).all() and np.abs(stored["qd"][-1]).max() < 1e-9


def test_the_report_shows_the_duration_and_the_ratios(panda_timed, capsys):
    _, out = panda_timed
    code, text, _ = cli(capsys, "report", out)
    assert code == 0
    duration = read_result(out).trajectory["duration"]
    assert f"timed (corrected path, toppra): {duration:.4g} s" in text
    assert "max |velocity| / limit" in text and "max |acceleration| / limit" in text
    code, text, _ = cli(capsys, "report", out, "--json")
    summary = json.loads(text)["trajectory"]
    assert summary["duration"] == duration and summary["method"] == "toppra"
    assert 0.99 < max(summary["max_velocity_ratio"], summary["max_acceleration_ratio"]) <= 1.001


def test_the_exports_read_back_to_the_stored_trajectory(panda_timed, tmp_path, capsys):
    _, out = panda_timed
    stored = read_result(out)
    tr = stored.trajectory
    for form, name in (("json", "a.json"), ("csv", "a.csv"), ("moveit", "a.yaml")):
        code, text, _ = cli(capsys, "export", out, "--format", form, "-o", tmp_path / name)
        assert code == 0 and "points of the trajectory" in text
    data = json.loads((tmp_path / "a.json").read_text())
    assert data["joint_names"] == list(stored.state)
    points = data["points"]
    times = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
                      for p in points])
    assert np.abs(times - tr["t"]).max() <= 1e-15
    for key, field in (("q", "positions"), ("qd", "velocities"), ("qdd", "accelerations")):
        assert (np.array([p[field] for p in points]) == tr[key]).all()
    # interpolating the points (positions and velocities, as a controller does) at the
    # stored times reproduces the trajectory to 1e-9 (its times are rounded to the ns)
    from scipy.interpolate import CubicHermiteSpline

    replay = CubicHermiteSpline(times, np.array([p["positions"] for p in points]),
                                np.array([p["velocities"] for p in points]))(tr["t"])
    assert np.abs(replay - tr["q"]).max() <= 1e-9
    rows = list(csv.reader((tmp_path / "a.csv").open()))
    n = len(stored.state)
    assert rows[0][:n + 1] == ["time", *stored.state] and len(rows) == len(tr["t"]) + 1
    table = np.array(rows[1:], dtype=float)
    assert (table[:, 0] == tr["t"]).all() and (table[:, 1:n + 1] == tr["q"]).all()
    assert (table[:, n + 1:2 * n + 1] == tr["qd"]).all()
    moveit = yaml.safe_load((tmp_path / "a.yaml").read_text())
    assert moveit["joint_trajectory"]["joint_names"] == list(stored.state)
    assert moveit["joint_trajectory"]["points"] == points
    assert moveit["multi_dof_joint_trajectory"]["points"] == []


def test_retime_writes_a_trajectory_under_new_limits(panda_timed, tmp_path, capsys):
    _, out = panda_timed
    slower = tmp_path / "slower.h5"
    code, text, _ = cli(capsys, "retime", out, "--acceleration", "5", "-o", slower)
    assert code == 0
    before, after = read_result(out).trajectory, read_result(slower).trajectory
    assert (after["acceleration_limit"] == 5).all()
    assert (after["velocity_limit"] == before["velocity_limit"]).all()  # kept
    assert after["duration"] > before["duration"]
    push = np.gradient(np.gradient(after["q"], after["t"], axis=0), after["t"], axis=0)
    assert np.max(np.abs(push)) <= 5 * 1.001
    with h5py.File(slower) as f:
        assert f["trajectory"].attrs["method"] == "toppra"
        assert "path" in f and "obstacles" in f  # the rest of the result is there


def test_retime_under_jerk_limits(panda_timed, tmp_path, capsys):
    _, out = panda_timed
    smooth = tmp_path / "smooth.h5"
    jerks = "7500,3750,5000,6250,7500,10000,10000"  # Franka's datasheet
    code, text, _ = cli(capsys, "retime", out, "--jerk", jerks, "-o", smooth)
    assert code == 0
    tr = read_result(smooth).trajectory
    assert tr["method"] == "minimum-jerk blend"
    jerk = np.diff(tr["qdd"], axis=0) / np.diff(tr["t"])[:, None]
    assert np.max(np.abs(jerk) / tr["jerk_limit"]) <= 1.001
    speed = np.diff(tr["q"], axis=0) / np.diff(tr["t"])[:, None]
    assert np.max(np.abs(speed) / tr["velocity_limit"]) <= 1.001
    assert np.max(np.abs(tr["qdd"]) / tr["acceleration_limit"]) <= 1.001
    # slower than the time-optimal one, and not absurdly so
    optimal = read_result(out).trajectory["duration"]
    assert optimal < tr["duration"] < 4 * optimal
    code, text, _ = cli(capsys, "report", smooth)
    assert "minimum-jerk blend" in text and "max |jerk| / limit" in text


def test_retime_without_limits_and_bad_limits_are_one_line(tmp_path, capsys):
    path = PROBLEMS / "unicycle_parallel_park.yaml"
    out = tmp_path / "u.h5"
    write_result(out, solve(problem_from_text(path.read_text(), str(path))))
    code, text, err = cli(capsys, "retime", out)
    assert code == 2
    assert_one_line(text, err, "u.h5", "--velocity")
    code, text, err = cli(capsys, "retime", out, "--velocity", "1,2", "--acceleration", "1")
    assert code == 2
    assert_one_line(text, err, "u.h5", "--velocity", "one per state")
    code, text, _ = cli(capsys, "retime", out, "--velocity", "1", "--acceleration", "2")
    assert code == 0 and read_result(out).trajectory is not None


BASE = (PROBLEMS / "unicycle_parallel_park.yaml").read_text()


@pytest.mark.parametrize("timing, field, words", [
    ("timing: {velocity: 1}", "timing", ("timing.acceleration",)),
    ("timing: {velocity: 1, acceleration: -2}", "timing.acceleration", ("positive",)),
    ("timing: {velocity: [1, 2], acceleration: 1}", "timing.velocity", ("limits (state is",)),
    ("timing: {velocity: {nope: 1}, acceleration: 1}", "timing.velocity.nope",
     ("not a state",)),
    ("timing: {velocity: 1, acceleration: 1, samples: 0}", "timing.samples", ()),
    ("timing: {velocity: 1, acceleration: 1, jerk: [1, 0]}", "timing.jerk", ("limits (state is",)),
    ("timing: {velocity: 1, acceleration: 1, stiffness: 3}", "timing.stiffness", ()),
])
def test_bad_timing_is_one_located_line(tmp_path, capsys, timing, field, words):
    path = tmp_path / "bad.yaml"
    path.write_text(BASE + "\n" + timing + "\n")
    with pytest.raises(ProblemError):
        problem_from_text(path.read_text(), str(path))
    code, out, err = cli(capsys, "check", path)
    assert code == 2
    assert_one_line(out, err, "bad.yaml", f"`{field}`", *words)


def test_a_system_with_drift_is_not_retimed(tmp_path, capsys):
    path = tmp_path / "drift.yaml"
    path.write_text((PROBLEMS / "double_integrator.yaml").read_text()
                    + "\ntiming: {velocity: 1, acceleration: 1}\n")
    code, out, err = cli(capsys, "check", path)
    assert code == 2
    assert_one_line(out, err, "drift.yaml", "`timing`", "physical horizon")


def test_a_path_that_cannot_be_timed_is_untimed_with_exit_1(tmp_path, capsys, monkeypatch):
    path = tmp_path / "u.yaml"
    path.write_text(BASE + "\ntiming: {velocity: 1, acceleration: 1}\n")

    def refuse(*args, **kwargs):
        raise TimingError("toppra found no time parametrization of the path under these "
                          "limits")

    monkeypatch.setattr("motionsketch_cli.pipeline.timed", refuse)
    code, out, err = cli(capsys, "solve", path, "-o", tmp_path / "u.h5", "-q")
    assert code == 1
    stored = read_result(tmp_path / "u.h5")
    assert stored.status == "untimed" and stored.trajectory is None
    assert "not timed: toppra found no" in stored.message


@pytest.mark.slow  # a solve of each of the Panda problems (panda_plane's in the fast runs)
@pytest.mark.parametrize("name", ["panda_joints", "panda_line", "panda_obstacle",
                                  "panda_scene"])
def test_every_panda_problem_is_timed_within_its_limits(name):
    pytest.importorskip("pinocchio")
    from scipy.interpolate import CubicSpline

    path = PROBLEMS / f"{name}.yaml"
    solution = solve(problem_from_text(path.read_text(), str(path)))
    assert solution.status is Status.FINISHED, solution.message
    tr = solution.trajectory
    speed = np.diff(tr.q, axis=0) / np.diff(tr.t)[:, None]
    assert np.max(np.abs(speed) / tr.velocity) <= 1.001
    push = np.gradient(np.gradient(tr.q, tr.t, axis=0), tr.t, axis=0)
    assert np.max(np.abs(push) / tr.acceleration) <= 1.001
    delivered = solution.delivered.followed
    spline = CubicSpline(np.linspace(0, 1, len(delivered)), delivered)
    assert np.abs(tr.q - spline(tr.s)).max() <= 1e-9


def test_retime_refuses_a_linked_result_before_any_work(panda_timed, tmp_path, capsys):
    _, out = panda_timed
    link = tmp_path / "link.h5"
    link.symlink_to(out)
    before = out.read_bytes()
    code, text, err = cli(capsys, "retime", link, "--acceleration", "5")
    assert code == 2 and "link" in (text + err)
    assert out.read_bytes() == before  # the file it points to untouched
