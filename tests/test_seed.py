"""The seed's Table II: the three two-link cases at the seed's settings.

Reference: the seed, section III (Table I conditions, k = 300, 250 points, s = 4) and its
Table II, "Average Error of the Actual Path" (mean over t of |followed - planned|):

    case              x        y        th1      th2
    Benchmark         3.2e-4   4.3e-3   3.7e-3   6.3e-4
    Vertical Motion   4.1e-4   4.4e-3   3.8e-3   7.2e-4
    Circular Motion   2.5e-4   4.2e-3   3.7e-3   5.6e-4

Measured here (same table):

    Benchmark         3.7e-4   1.9e-4   3.2e-4   1.2e-4
    Vertical Motion   7.7e-4   1.1e-3   1.8e-3   6.9e-4
    Circular Motion   8.1e-4   7.1e-4   8.9e-4   5.1e-4

i.e. ours / seed between 0.043 (benchmark, y) and 3.2 (circular, x).  "Within a factor 10"
therefore holds only from above: our y and th1 errors of the benchmark are 23 and 11 times
smaller than the seed's (its MATLAB pdepe solve and its error measure are not given in enough
detail to say why), so only ours <= 10 x seed is asserted.
"""

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from motionsketch_cli import load_problem

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"

TABLE_II = {
    "two_link_benchmark": (3.2e-4, 4.3e-3, 3.7e-3, 6.3e-4),
    "two_link_vertical": (4.1e-4, 4.4e-3, 3.8e-3, 7.2e-4),
    "two_link_circular": (2.5e-4, 4.2e-3, 3.7e-3, 5.6e-4),
}
CASES = tuple(TABLE_II)


@pytest.mark.parametrize("name", CASES)
def test_shipped_settings_are_the_seeds(name):
    problem = load_problem(PROBLEMS / f"{name}.yaml")
    assert problem.k == 300
    assert problem.solver.points == 250
    assert problem.solver.s_max == 4
    assert problem.solver.method == "flow"  # the seed's pure GHF, no Newton polish
    assert problem.state_names == ("x", "y", "th1", "th2")
    # Table I
    r2 = np.sqrt(2) / 2
    assert_allclose(problem.start, [r2, 1 - r2, np.pi / 2, -np.pi / 4], rtol=0, atol=1e-15)
    assert_allclose(problem.goal, [r2, 1 + r2, np.pi / 2, np.pi / 4], rtol=0, atol=1e-15)


@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_table_ii(shipped, name):
    solution = shipped(name)
    assert solution.status == "finished", solution.message
    controls = solution.controls
    errors = controls.errors
    # Table II's quantity: mean over t of |followed - planned|, per coordinate
    assert_allclose(
        errors.mean_abs,
        np.mean(np.abs(controls.followed - controls.planned), axis=0),
        rtol=1e-12,
    )
    assert errors.mean_abs.shape == (4,)
    assert np.all(errors.mean_abs <= 5e-3), errors.mean_abs
    assert np.all(errors.mean_abs <= 10 * np.array(TABLE_II[name])), errors.mean_abs


@pytest.mark.parametrize("name", CASES)
def test_followed_path_keeps_the_arm_constraints(shipped, name):
    controls = shipped(name).controls
    x, y, th1, th2 = controls.followed.T
    assert np.isfinite(controls.followed).all()
    # q1, q2 of eq. (14) with L1 = L2 = 1, evaluated here rather than by the package; the
    # controls move along F_f, tangent to q = 0, so only the integrator's error is left
    q = np.stack([np.cos(th1) + np.cos(th2) - x, np.sin(th1) + np.sin(th2) - y])
    assert np.abs(q).max() < 1e-7  # measured: 1e-9 and below
    # the package's own measure, over all holonomic constraints of the case (q3, q4 too)
    assert controls.errors.max_constraint_followed < 1e-7


def test_vertical_case_stays_on_the_line(shipped):
    controls = shipped("two_link_vertical").controls
    x_line = np.sqrt(2) / 2
    # the followed path: exact by construction (the x-row of the shipped field is 0)
    assert np.abs(controls.followed[:, 0] - x_line).max() < 1e-2
    # the planned curve is only nearly admissible at k = 300 (measured: 1.2e-3)
    assert np.abs(controls.planned[:, 0] - x_line).max() < 1e-2


def test_circular_case_stays_on_the_circle(shipped):
    controls = shipped("two_link_circular").controls
    for path in (controls.followed, controls.planned):  # measured: 4e-11, 1.3e-3
        radius = np.hypot(path[:, 0], path[:, 1] - 1)
        assert np.abs(radius - 1).max() < 1e-2
    # and it really goes round: from below the centre (0, 1) to above it
    y = controls.followed[:, 1]
    assert y[0] < 1 - 0.5 and y[-1] > 1 + 0.5


def test_benchmark_is_not_confined_like_the_others(shipped):
    # control for the two tests above: without q3 / q4 the end effector leaves the line and
    # the circle (measured: 4e-2 off the line, 0.26 off the circle)
    path = shipped("two_link_benchmark").controls.followed
    assert np.abs(path[:, 0] - np.sqrt(2) / 2).max() > 1e-2
    assert np.abs(np.hypot(path[:, 0], path[:, 1] - 1) - 1).max() > 1e-2
