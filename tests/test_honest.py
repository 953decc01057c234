"""Honest numbers (issue 30, part 1): exit 0 only for a delivered path that reaches its goal
within ``solver.tolerance``; impossible mechanics refused.

Expected values: the delivered final-state error against the tolerance given (a plan
landed to 1e-10 is ``missed`` at a tolerance of 1e-12 and ``finished`` at the default);
a mass matrix with a negative eigenvalue, written out, as a kinetic energy or from a URDF
link's inertia, is refused with the field that gave it (its eigenvalue is -1 by
construction: M = diag(1, -1)).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from motionsketch_cli import load_problem
from motionsketch_cli.checks import indefinite_mass, verify_mass
from motionsketch_cli.cli.app import run
from motionsketch_cli.errors import GeometryError
from motionsketch_cli.status import Status, combine, exit_code

from .conftest import PROBLEMS

MECHANICAL = """\
name: indefinite
state: [q1, q2, q1_dot, q2_dot]
mechanics:
  {mass}
  potential: 0
  actuated: [q1, q2]
metric:
  k: 100
start: {{q1: 0, q2: 0, q1_dot: 0, q2_dot: 0}}
goal: {{q1: 1, q2: 1, q1_dot: 0, q2_dot: 0}}
solver: {{method: steady, points: 60}}
"""

PENDULUM_URDF = """<?xml version="1.0"?>
<robot name="two_links">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="{izz1}"/></inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="{izz2}"/></inertial>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6" upper="6" effort="10" velocity="10"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6" upper="6" effort="10" velocity="10"/></joint>
</robot>
"""

ROBOT = """\
name: urdf_pendulum
robot:
  urdf: arm.urdf
  dynamics: true
metric:
  k: 100
start: {j1: 0, j2: 0, j1_dot: 0, j2_dot: 0}
goal: {j1: 0.5, j2: 0.5, j1_dot: 0, j2_dot: 0}
solver: {method: steady, points: 60}
"""


def one_error_line(capsys) -> str:
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert len(lines) == 1, out.err
    assert "Traceback" not in out.err
    return lines[0]


# ------------------------------------------------------------------ impossible mechanics


@pytest.mark.parametrize("mass, field", [
    ("mass_matrix: [[1, 0], [0, -1]]", "mechanics.mass_matrix"),
    ("kinetic: 0.5*q1_dot**2 - 0.5*q2_dot**2", "mechanics.kinetic"),
])
def test_an_indefinite_mass_matrix_is_refused_with_its_field(tmp_path, capsys, mass, field):
    path = tmp_path / "indefinite.yaml"
    path.write_text(MECHANICAL.format(mass=mass))
    assert run(["solve", str(path), "-q", "-o", str(tmp_path / "out.h5")]) == 2
    line = one_error_line(capsys)
    assert f"indefinite.yaml:4: `{field}`" in line
    assert "not positive definite" in line and "-1" in line
    assert not (tmp_path / "out.h5").exists()


def test_a_urdf_link_of_negative_inertia_is_refused(tmp_path, capsys):
    """link2's izz = -0.5 about its joint (its mass 0.01 sits on the axis): M's second
    diagonal entry is -0.5 at every q."""
    (tmp_path / "arm.urdf").write_text(PENDULUM_URDF.format(izz1="0.1", izz2="-0.5"))
    (tmp_path / "arm.yaml").write_text(ROBOT)
    assert run(["solve", str(tmp_path / "arm.yaml"), "-q", "-o", str(tmp_path / "o.h5")]) == 2
    line = one_error_line(capsys)
    assert "arm" in line and ("robot" in line or "link2" in line), line
    assert not (tmp_path / "o.h5").exists()


def test_the_same_urdf_with_positive_inertia_is_planned(tmp_path):
    """The control: the check refuses the negative inertia, not the robot."""
    (tmp_path / "arm.urdf").write_text(PENDULUM_URDF.format(izz1="0.1", izz2="0.05"))
    (tmp_path / "arm.yaml").write_text(ROBOT)
    assert run(["solve", str(tmp_path / "arm.yaml"), "-q", "-o", str(tmp_path / "o.h5")]) == 0


def test_a_mass_matrix_indefinite_only_off_the_sketch_is_caught_along_the_plan(tmp_path):
    """M = diag(1, 2 - q2) is definite on the sketch (q2 in [0, 1]) and not beyond q2 = 2:
    the check along a plan names the plan and the first bad point."""
    path = tmp_path / "indefinite.yaml"
    path.write_text(MECHANICAL.format(mass="mass_matrix: [[1, 0], [0, 2 - q2]]"))
    problem = load_problem(path)
    from motionsketch_cli.load import compile_problem

    model = compile_problem(problem)
    t = np.linspace(0, 1, 11)
    v = np.zeros((11, 4))
    v[:, 1] = 3 * t  # q2 from 0 to 3: M22 = 2 - q2 crosses zero at t = 2/3
    assert indefinite_mass(model, v[:6]) is None
    i, smallest = indefinite_mass(model, v)
    assert i == 7 and smallest == pytest.approx(2 - 3 * t[7])
    with pytest.raises(GeometryError, match=r"on the plan at t=0\.7"):
        verify_mass(model, problem, v, t, "plan")


def test_the_shipped_mechanical_problems_have_definite_mass_matrices(model):
    """On the sketch, at the points a solve checks (and none of them is near singular)."""
    for name in ("double_pendulum", "cart_pole"):
        problem, built = model(name)
        assert built.mass is not None
        v = problem.sketch(np.linspace(0, 1, 50))
        assert indefinite_mass(built, v) is None
        assert np.linalg.eigvalsh(built.mass(v))[:, 0].min() > 1e-3


# ------------------------------------------------------------------ missed goals


@pytest.mark.parametrize("delivered, tolerance, expected", [
    (1e-10, 1e-6, Status.FINISHED), (1e-10, 1e-12, Status.MISSED),
    (np.inf, 1e-6, Status.MISSED)])
def test_the_tolerance_decides_missed(delivered, tolerance, expected):
    assert combine("steady", Status.FINISHED, Status.FINISHED,
                   missed=not delivered <= tolerance) is expected
    assert exit_code(expected) == (0 if expected is Status.FINISHED else 1)


def test_an_obstacle_entered_outranks_a_missed_goal_and_failures_keep_their_status():
    assert combine("flow", Status.FINISHED, None, collides=True, missed=True) is Status.COLLIDES
    assert combine("steady", Status.FINISHED, Status.NEWTON_FAILED,
                   missed=True) is Status.NEWTON_FAILED


def test_a_plan_beyond_its_tolerance_exits_1_with_everything_written(tmp_path, capsys):
    """two_link_vertical lands to about 1e-10: at a tolerance of 1e-12 it is missed, the
    result written with its status, the tolerance and the delivered error; report shows it."""
    out = tmp_path / "v.h5"
    code = run(["solve", str(PROBLEMS / "two_link_vertical.yaml"), "-q", "-o", str(out),
                "--tolerance", "1e-12"])
    assert code == 1
    line = one_error_line(capsys)
    assert "misses the goal (missed)" in line and "solver.tolerance" in line
    with h5py.File(out) as f:
        assert f.attrs["status"] == "missed"
        assert f["solver/tolerance"][()] == 1e-12
        error = f["solver/final_state_error"][()]
        assert error == f["errors_corrected/final_state_error"][()]
        assert 1e-12 < error < 1e-7
        assert "corrected/u" in f and "flow/v" in f  # everything written
    assert run(["report", str(out)]) == 0
    assert "[missed]" in capsys.readouterr().out


def test_a_tolerance_in_the_file_is_the_default_of_the_option(tmp_path, capsys):
    text = (PROBLEMS / "two_link_vertical.yaml").read_text()
    assert "solver:" in text
    path = tmp_path / "tight.yaml"
    path.write_text(text.replace("solver:", "solver:\n  tolerance: 1e-13", 1))
    assert run(["solve", str(path), "-q", "-o", str(tmp_path / "a.h5")]) == 1
    capsys.readouterr()
    assert run(["solve", str(path), "-q", "-o", str(tmp_path / "b.h5"),
                "--tolerance", "1e-6"]) == 0


@pytest.mark.parametrize("value", ["0", "-1", "nan", "abc"])
def test_a_bad_tolerance_is_refused(tmp_path, capsys, value):
    code = run(["solve", str(PROBLEMS / "two_link_vertical.yaml"), "-q",
                "-o", str(tmp_path / "a.h5"), "--tolerance", value])
    assert code == 2
    one_error_line(capsys)
    assert not (tmp_path / "a.h5").exists()


def test_without_landing_the_ghf_controls_are_judged(shipped):
    """correct: false delivers the GHF controls' path: 2.5e-3 from the vertical arm's goal,
    missed at the default tolerance (1e-6) and finished at 1e-2."""
    s = shipped("two_link_vertical", correct=False)
    assert s.corrected is None
    assert s.final_state_error == s.controls.errors.final_state_error > 1e-3
    assert s.status is Status.MISSED
    assert "GHF controls' path ends" in s.message
    from dataclasses import replace

    loose = replace(s, settings=replace(s.settings, tolerance=1e-2))
    assert loose.status is Status.FINISHED


def test_every_shipped_problem_reaches_its_goal_within_the_default_tolerance():
    """The recorded landed errors (tests/data/reference_numbers.json) are all below the
    default: the default does not turn a shipped problem into a failure."""
    import json

    from motionsketch_cli.spec.solver import SolverSettings

    numbers = json.loads((Path(__file__).parent / "data" / "reference_numbers.json").read_text())
    for case, values in numbers.items():
        assert values["final_state_error_corrected"] < SolverSettings().tolerance / 10, case


def test_a_singular_mass_matrix_in_a_batch_is_nan_there_not_an_exception():
    """numpy's batched inverse raises for the whole batch: the dynamics' frame gives NaN at
    the singular point (a lost rank for the stages) and the inverse elsewhere."""
    pytest.importorskip("pinocchio")
    from motionsketch_cli.backends.pinocchio.dynamic import _inverse

    M = np.array([np.diag([2.0, 4.0]), np.zeros((2, 2)), [[2.0, 1.0], [1.0, 2.0]]])
    inv = _inverse(M)
    assert np.isnan(inv[1]).all()
    np.testing.assert_allclose(inv[[0, 2]] @ M[[0, 2]], np.broadcast_to(np.eye(2), (2, 2, 2)),
                               atol=1e-15)


def test_report_json_is_strict_json_with_non_finite_numbers(tmp_path, capsys):
    """A result with NaN and inf among its numbers: null in the JSON, which a strict parser
    (RFC 8259: no NaN, no Infinity) reads."""
    import json
    import shutil

    out = tmp_path / "v.h5"
    assert run(["solve", str(PROBLEMS / "two_link_vertical.yaml"), "-q", "-o", str(out)]) == 0
    damaged = tmp_path / "nan.h5"
    shutil.copy(out, damaged)
    with h5py.File(damaged, "r+") as f:
        f["errors/energy"][()] = np.nan
        f["errors/length"][()] = np.inf
    capsys.readouterr()
    assert run(["report", "--json", str(damaged)]) == 0

    def refuse(constant):
        raise AssertionError(f"{constant} is not JSON")

    data = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert data["errors"]["energy"] is None and data["errors"]["length"] is None
