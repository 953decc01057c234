"""Torque limits of a robot with its dynamics (issue 33, item 2): the URDF's effort limits or
``robot.torque_limits``, checked on the delivered controls between their knots
(``max_control_excess``, ``out_of_limits``) and kept by the descent's action where they bind
along the sketch (:mod:`backends.pinocchio.efforts`).

The case: PHLAME's single pendulum swing-up (:func:`helpers.chain_urdf`), whose free optimum
peaks at |tau| = 2.92 N m (effort 6.647); limited to 2.5 N m.  Checked independently: the
stored knots' cubic spline (scipy's, not the tool's) sampled between the knots against the
limit, the stored torques replayed by Pinocchio's ``aba`` in the tests' own RK4, and the
limited optimum's effort against the free one's (a constrained minimum costs at least as much)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from typer.testing import CliRunner

from motionsketch_cli import load_problem, solve, write_result
from motionsketch_cli.backends.pinocchio.efforts import LIMIT_WEIGHT
from motionsketch_cli.backends.pinocchio.kinematics import available
from motionsketch_cli.cli.app import app
from motionsketch_cli.errors import ProblemValueError
from motionsketch_cli.load import compile_problem
from motionsketch_cli.model.limits import drawn_inside

from .helpers import assert_residual_jets, chain_urdf, replayed_miss, swing_up

pytestmark = pytest.mark.skipif(not available(), reason="needs the robots extra (Pinocchio)")

LIMIT, FREE_PEAK, FREE_EFFORT = 2.5, 2.92, 6.647
ROBOT = "robot: {urdf: chain.urdf, dynamics: true}"


def limited(tmp_path, robot: str = f"torque_limits: {{joint_1: {LIMIT}}}", solver: str = "",
            effort: str = "1000"):
    """The swing-up with ``robot``'s extra keys and the ``solver`` block's extra keys."""
    (tmp_path / "chain.urdf").write_text(chain_urdf(1).replace('effort="1000"',
                                                               f'effort="{effort}"'))
    text = swing_up(1).replace(ROBOT, ROBOT[:-1] + (f", {robot}}}" if robot else "}"))
    if solver:
        text = text.replace("points: 200}", f"points: 200, {solver}}}")
    (tmp_path / "swing.yaml").write_text(text)
    return load_problem(tmp_path / "swing.yaml")


def stored_peak(path) -> float:
    """max |u| of the stored delivered controls on 64 points an interval of their knots."""
    with h5py.File(path) as f:
        group = "corrected" if "corrected" in f else "controls"
        t, u = f[f"{group}/knots_t"][()], f[f"{group}/knots_u"][()]
    fine = np.linspace(t[0], t[-1], 64 * (len(t) - 1) + 1)
    return float(np.abs(CubicSpline(t, u, axis=0)(fine)).max())


def test_the_limits_come_from_the_urdf_or_the_file(tmp_path):
    assert limited(tmp_path, robot="").system.torque_limits.tolist() == [1000.0]
    assert limited(tmp_path).system.torque_limits.tolist() == [LIMIT]
    # an effort of 0 (PHLAME's Digit on every joint) bounds nothing
    assert limited(tmp_path, robot="", effort="0").system.torque_limits is None
    model = compile_problem(limited(tmp_path))
    assert [b.tolist() for b in model.control_limits] == [[-LIMIT], [LIMIT]]


@pytest.mark.parametrize(("robot", "field"), [
    ("torque_limits: {joint_9: 1}", "robot.torque_limits.joint_9"),
    ("torque_limits: {joint_1: -1}", "robot.torque_limits.joint_1"),
    ("torque_limits: [1]", "robot.torque_limits"),
    ("velocity_limits: {joint_7: 2}", "robot.velocity_limits.joint_7"),
    ("velocity_limits: {joint_1: 0}", "robot.velocity_limits.joint_1"),
])
def test_bad_limits_are_one_line_errors(tmp_path, robot, field):
    with pytest.raises(ProblemValueError, match=field.replace(".", r"\.")):
        limited(tmp_path, robot=robot)


def test_a_kinematic_robot_has_no_torques(tmp_path):
    (tmp_path / "chain.urdf").write_text(chain_urdf(1))
    (tmp_path / "arm.yaml").write_text(
        "name: arm\nrobot: {urdf: chain.urdf, torque_limits: {joint_1: 1}}\n"
        "start: {joint_1: 0}\ngoal: {joint_1: 1}\n")
    with pytest.raises(ProblemValueError, match=r"robot\.torque_limits"):
        load_problem(tmp_path / "arm.yaml")


def test_the_penalty_squares_to_the_excess_and_its_jets_are_differences(tmp_path):
    model = compile_problem(limited(tmp_path))
    rng = np.random.default_rng(4)
    x, p = rng.normal(size=(6, model.n)) * 2, rng.normal(size=(6, model.n)) * 3
    k, T = 50.0, 2.0
    r = model.action_residuals(x, p, k, T, 0)[0]
    (tmp_path / "free").mkdir()
    free = compile_problem(limited(tmp_path / "free", robot=""))
    free = free.action_residuals(x, p, k, T, 0)[0][:, :2]
    import pinocchio as pin

    robot = pin.buildModelFromUrdf(str(tmp_path / "chain.urdf"))
    data = robot.createData()
    tau = np.array([pin.rnea(robot, data, xi[:1], xi[1:], pi[1:] / T)[0]
                    for xi, pi in zip(x, p, strict=True)])
    assert (np.abs(tau) > LIMIT).any() and (np.abs(tau) < LIMIT).any()  # both sides seen
    inside = LIMIT * 0.98  # LIMIT_MARGIN: 2 % of each limit (of the half-width)
    excess = np.maximum(np.abs(tau) - inside, 0.0)
    assert np.allclose(r[:, :2], free, rtol=1e-14, atol=0)
    assert np.allclose(r[:, 2], np.sqrt(LIMIT_WEIGHT) * T * excess, rtol=1e-12, atol=1e-12)
    assert_residual_jets(model, x, p, k, T, first=1e-6, second=1e-5)


def test_the_limited_swing_up_keeps_its_torques_within_them_and_lands(tmp_path):
    problem = limited(tmp_path)
    assert problem.solver.descent and problem.solver.landing == "change"  # they bind
    solution = solve(problem)
    assert solution.status.value == "finished", solution.message
    out = write_result(tmp_path / "swing.h5", solution)
    assert stored_peak(out) <= LIMIT
    assert solution.delivered.errors.max_control_excess == 0.0
    assert replayed_miss(tmp_path, problem, solution) < 1e-6
    energy = solution.delivered.errors.energy
    assert FREE_EFFORT - 1e-3 <= energy < 1.1 * FREE_EFFORT


def test_limits_that_are_not_kept_are_out_of_limits_exit_1(tmp_path):
    # the warm-up route on R = 0 knows no limits, and without the landing (which would keep
    # them) its controls are delivered: the free optimum's (the route alone, no fallback)
    limited(tmp_path, solver="descent: false, correct: false, fallback: false")
    runner = CliRunner()
    result = runner.invoke(app, ["solve", str(tmp_path / "swing.yaml"), "-o",
                                 str(tmp_path / "free.h5")])
    assert result.exit_code == 1, result.output
    assert "out_of_limits" in result.output and "torque limit" in result.output
    peak = stored_peak(tmp_path / "free.h5")
    assert peak > FREE_PEAK > LIMIT
    with h5py.File(tmp_path / "free.h5") as f:
        excess = float(f["errors/max_control_excess"][()])
    assert excess == pytest.approx(peak - LIMIT, abs=1e-3)
    report = runner.invoke(app, ["report", str(tmp_path / "free.h5")])
    assert report.exit_code == 0 and "torque limits" in report.output


def test_limits_far_from_the_sketchs_torques_leave_the_defaults(tmp_path):
    """Free space's defaults (the descent first, the warm-up route its fallback, the
    least-energy landing), not the least-change landing that binding limits take."""
    problem = limited(tmp_path, robot="")  # effort 1000 N m
    assert problem.solver.descent and problem.solver.fallback
    assert problem.solver.landing == "energy"


def test_the_bounded_step_is_the_quadratic_programs_solution():
    """The landing's least-change step within limits (:func:`controls.bounded.bounded_step`)
    against scipy's trust-region QP on the same problem: min du^T G du, J du = r, within the
    limits drawn INSET inside."""
    from scipy.optimize import Bounds, LinearConstraint, minimize

    from motionsketch_cli.controls.bounded import INSET, bounded_step
    from motionsketch_cli.controls.landing import _gram

    N, n, p = 16, 2, 2
    G = _gram(N).toarray()  # int u^2 dt ~ u^T G u, Simpson's rule on the local cubic
    rng = np.random.default_rng(5)
    J = rng.normal(size=(N, n, p))
    u = rng.uniform(-0.5, 0.5, size=(N, p))
    r = np.array([12.0, -8.0])
    GJ = np.stack([np.linalg.solve(G, J[:, :, c]) for c in range(p)], axis=-1)
    gramian = np.einsum("iap,ibp->ab", GJ, J)
    free = np.einsum("iap,a->ip", GJ, np.linalg.solve(gramian, r))
    limits = (np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    assert (np.abs(u + free) > 1.0).any()  # the limits bind
    du = bounded_step(free, u, J, r, _gram(N), limits, 1e-14)
    lower, upper = drawn_inside(limits, INSET)
    assert np.allclose(np.einsum("iap,ip->a", J, du), r, atol=1e-10)
    assert ((u + du >= lower - 1e-12) & (u + du <= upper + 1e-12)).all()

    def cost(z):
        w = z.reshape(N, p)
        return float(np.einsum("ip,ij,jp->", w, G, w))

    qp = minimize(cost, np.zeros(N * p), jac=lambda z: 2 * (G @ z.reshape(N, p)).ravel(),
                  method="trust-constr",
                  constraints=[LinearConstraint(np.swapaxes(J, 0, 1).reshape(n, N * p), r, r)],
                  bounds=Bounds((lower - u).ravel(), (upper - u).ravel()),
                  options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000})
    assert cost(du.ravel()) == pytest.approx(qp.fun, rel=1e-5)


def test_a_goal_out_of_reach_of_the_velocity_limits_is_refused_with_the_horizon(tmp_path):
    """|q_goal - q_start| = pi in T = 2 s needs a speed of at least pi / 2: under a URDF
    limit of 1.5 rad/s no motion within the limits exists, and the file is refused at once,
    naming the horizon that might do; the file's own limit lifts it."""
    (tmp_path / "chain.urdf").write_text(chain_urdf(1).replace('velocity="1000"',
                                                               'velocity="1.5"'))
    (tmp_path / "swing.yaml").write_text(swing_up(1))
    with pytest.raises(ProblemValueError, match=r"`horizon`: `joint_1` must move 3\.142 .*"
                       r"at most 3\).* at least 2\.094") as caught:
        load_problem(tmp_path / "swing.yaml")
    assert "\n" not in str(caught.value)
    result = CliRunner().invoke(app, ["solve", str(tmp_path / "swing.yaml")])
    assert result.exit_code == 2 and "Traceback" not in result.output
    (tmp_path / "fast.yaml").write_text(swing_up(1).replace(
        "dynamics: true}", "dynamics: true, velocity_limits: {joint_1: 2}}"))
    assert load_problem(tmp_path / "fast.yaml").system.kinematics.velocity.tolist() == [2.0]


def test_ends_beyond_the_velocity_limits_are_refused(tmp_path):
    (tmp_path / "chain.urdf").write_text(chain_urdf(1).replace('velocity="1000"',
                                                               'velocity="5"'))
    (tmp_path / "swing.yaml").write_text(swing_up(1).replace("joint_1_dot: 0}",
                                                             "joint_1_dot: 6}", 1))
    with pytest.raises(ProblemValueError, match=r"start\.joint_1_dot.*outside"):
        load_problem(tmp_path / "swing.yaml")


def test_a_chebyshev_plan_lands_on_the_grid_where_its_nodes_landing_leaves_the_limits(
        tmp_path):
    """The landing on Chebyshev nodes keeps no limits; the solve then lands from the plan's
    values on the grid, which keeps them: finished, within 2.5 N m between the knots, and
    replayed by aba onto the goal."""
    problem = limited(tmp_path, solver="descent: false, discretisation: chebyshev")
    solution = solve(problem)
    assert solution.status.value == "finished", solution.message
    assert "on the Chebyshev nodes the landed controls left the limits" in (
        solution.correction.message)
    out = write_result(tmp_path / "swing.h5", solution)
    assert stored_peak(out) <= LIMIT
    with h5py.File(out) as f:
        assert f["corrected/knots_u"].attrs["interpolation"] == "cubic_spline"
    assert replayed_miss(tmp_path, problem, solution) < 1e-6


def test_check_prints_the_limits(tmp_path):
    limited(tmp_path, robot=f"torque_limits: {{joint_1: {LIMIT}}}, "
            "velocity_limits: {joint_1: 7}, effort_weights: {joint_1: 3}")
    result = CliRunner().invoke(app, ["check", str(tmp_path / "swing.yaml")])
    assert result.exit_code == 0, result.output
    assert "torque limits |u| <= tau_joint_1 2.5" in result.output
    assert "joint_1_dot: 0 -> 0  [-7, 7]" in result.output
    assert "weights tau_joint_1 3" in result.output
