"""A weighted effort per joint (issue 33, item 3): ``robot.effort_weights`` weighs the torques
in the action, int sum_i w_i u_i^2 dt, reported as ``errors/weighted_energy`` beside
int |u|^2 dt (:mod:`backends.pinocchio.efforts`).

The case: example-robot-data's double pendulum lifted in 1 s (``problems/double_pendulum_urdf
.yaml``) by the descent and the least-change landing.  Checked against independent facts: the
residuals' square is k |q_t - T v|^2 + T^2 sum_i w_i tau_i^2 with tau from Pinocchio's rnea; a
weight of 1 changes nothing; the weighted plan's weighted effort is at most the unweighted
plan's under the same weights (each is the other's competitor), and weighing a joint moves
effort off it."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from motionsketch_cli import load_problem, solve, write_result
from motionsketch_cli.backends.pinocchio.kinematics import available
from motionsketch_cli.cli.app import app
from motionsketch_cli.errors import ProblemValueError
from motionsketch_cli.load import compile_problem

pytestmark = pytest.mark.skipif(not available(), reason="needs the robots extra (Pinocchio)")

PROBLEM = Path(__file__).resolve().parent.parent / "problems" / "double_pendulum_urdf.yaml"


def weighted(tmp_path, weights: str = ""):
    """The shipped double pendulum with ``robot.effort_weights`` (a YAML mapping's text),
    by the descent and the least-change landing."""
    text = PROBLEM.read_text().replace(
        "  dynamics: true\n", "  dynamics: true\n" + (f"  effort_weights: {weights}\n"
                                                      if weights else ""))
    text = text.replace("  descent: false", "  descent: true\n  landing: change")
    path = tmp_path / f"weighted{abs(hash(weights))}.yaml"
    path.write_text(text)
    return load_problem(path)


def per_joint(solution) -> np.ndarray:
    """int u_i^2 dt of each delivered control, by the trapezoid rule on the grid."""
    u, t = solution.delivered.u, solution.delivered.t * solution.problem.horizon
    return np.array([np.trapezoid(u[:, i] ** 2, t) for i in range(u.shape[1])])


def test_the_residuals_weigh_each_torque(tmp_path):
    import pinocchio as pin

    model = compile_problem(weighted(tmp_path, "{joint1: 10, joint2: 0.5}"))
    rng = np.random.default_rng(6)
    x, p = rng.normal(size=(5, model.n)), rng.normal(size=(5, model.n))
    k, T = 40.0, 1.0
    r = model.action_residuals(x, p, k, T, 0)[0]
    robot, data = model.kinematics.model, model.kinematics.data
    tau = np.array([pin.rnea(robot, data, xi[:2], xi[2:], pi[2:] / T)
                    for xi, pi in zip(x, p, strict=True)])
    expected = (k * ((p[:, :2] - T * x[:, 2:]) ** 2).sum(-1)
                + T**2 * (tau**2 * np.array([10.0, 0.5])).sum(-1))
    assert np.allclose((r**2).sum(-1), expected, rtol=1e-12, atol=0)


def test_weighing_a_joint_moves_the_effort_off_it(tmp_path):
    plain = solve(weighted(tmp_path))
    ones = solve(weighted(tmp_path, "{joint1: 1}"))
    heavy = solve(weighted(tmp_path, "{joint1: 10}"))
    for s in (plain, ones, heavy):
        assert s.status.value == "finished", s.message
    assert plain.delivered.errors.weighted_energy is None
    assert np.array_equal(ones.delivered.u, plain.delivered.u)
    assert ones.delivered.errors.weighted_energy == pytest.approx(
        plain.delivered.errors.energy, rel=1e-12)
    w = np.array([10.0, 1.0])
    mine, theirs = per_joint(heavy), per_joint(plain)
    assert heavy.delivered.errors.weighted_energy == pytest.approx(w @ mine, rel=1e-3)
    assert w @ mine < w @ theirs  # the weighted plan is the better one in its own measure
    assert mine[0] < 0.1 * theirs[0] and mine[1] > theirs[1]
    out = write_result(tmp_path / "heavy.h5", heavy)
    with h5py.File(out) as f:
        stored = float(f["errors_corrected/weighted_energy"][()])
    assert stored == heavy.delivered.errors.weighted_energy
    report = CliRunner().invoke(app, ["report", str(out)])
    assert report.exit_code == 0 and "weighted effort" in report.output


@pytest.mark.parametrize(("weights", "field"), [
    ("{joint9: 1}", "robot.effort_weights.joint9"),
    ("{joint1: 0}", "robot.effort_weights.joint1"),
    ("[1, 2]", "robot.effort_weights"),
])
def test_bad_weights_are_one_line_errors(tmp_path, weights, field):
    with pytest.raises(ProblemValueError, match=field.replace(".", r"\.")):
        weighted(tmp_path, weights)


def test_weights_ask_for_the_landing_that_keeps_them(tmp_path):
    text = PROBLEM.read_text().replace("  dynamics: true\n",
                                       "  dynamics: true\n  effort_weights: {joint1: 2}\n")
    text = text.replace("  descent: false\n", "")  # the shipped file's own choice
    (tmp_path / "w.yaml").write_text(text)
    solver = load_problem(tmp_path / "w.yaml").solver
    assert solver.descent and solver.landing == "change"
    assert load_problem(PROBLEM).solver.landing == "energy"
