"""Errors shrink as s and the number of points grow (seed, section III.A), and like 1/k.

The error is the final-state error |x_followed(1) - goal| of the controls
extracted from the planned curve (eq. 13), on the seed's vertical-line case.
The planned curve is admissible only as k -> infinity (section II.B), so the
error has a floor that falls like 1/k; on top of it sit the flow's distance
from its limit (falling with s) and the discretisation error (falling with N).

Measured on two_link_vertical (final-state error):

    k      N    s=0.05   0.25    1        4        16
    300    100  1.71e-1  2.88e-2 2.562e-3 2.545e-3 2.545e-3
    300    250  1.71e-1  2.88e-2 2.524e-3 2.508e-3 2.508e-3
    300    500  1.71e-1  2.88e-2 2.519e-3 2.502e-3 2.502e-3
    3000   100  1.70e-1  2.66e-2 3.109e-4 2.944e-4 2.944e-4
    3000   250  1.70e-1  2.66e-2 2.732e-4 2.568e-4 2.568e-4
    3000   500  1.70e-1  2.66e-2 2.680e-4 2.515e-4 2.515e-4
    30000  500  1.70e-1  2.64e-2 4.319e-5 2.673e-5 2.673e-5
"""

from pathlib import Path

import numpy as np
import pytest

from motionsketch_cli import solve

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
POINTS = (100, 250, 500)
S_MAX = (1.0, 4.0, 16.0)
#: Relative slack for "non-increasing": once the flow has settled (s >= 4) the error is flat in
#: s to the integrator's tolerance.
SLACK = 5e-3


@pytest.fixture(scope="module")
def vertical(model):
    return model("two_link_vertical")


def _error(vertical, *, points, s_max, k):
    problem, compiled = vertical
    solution = solve(problem, compiled=compiled, points=points, s_max=s_max, k=k)
    assert solution.status == "finished", solution.message
    return solution.controls.errors.final_state_error


@pytest.mark.slow
def test_error_falls_with_points_and_s(vertical):
    # At k = 3000.  At the shipped k = 300 the floor ~0.75/k = 2.5e-3 is 60 times the part that
    # depends on N and s (N = 100 -> 500 changes the error by 1.7%, s = 1 -> 16 by 0.7%), so the
    # trend there is a second-digit effect; at k = 3000 the floor is 2.5e-4 and going from
    # (N, s) = (100, 1) to (500, 16) lowers the error by 19%.
    k = 3000
    E = np.array([[_error(vertical, points=N, s_max=s, k=k) for s in S_MAX] for N in POINTS])
    # non-increasing in N (down each column) and in s (along each row)
    assert np.all(E[1:] <= E[:-1] * (1 + SLACK)), E
    assert np.all(E[:, 1:] <= E[:, :-1] * (1 + SLACK)), E
    # and a real decrease from the coarsest and shortest to the finest and longest
    assert E[-1, -1] < 0.9 * E[0, 0], E
    # the flow has settled by s = 4: s = 16 changes nothing beyond the slack
    np.testing.assert_allclose(E[:, 2], E[:, 1], rtol=SLACK)
    # and the floor is of the size 1/k predicts (0.75 / k measured at k = 300 ... 30000)
    assert 0.1 / k < E[-1, -1] < 3 / k


def test_error_floor_falls_like_one_over_k(vertical):
    ks = np.array([300.0, 3000.0, 30000.0])
    errors = np.array([_error(vertical, points=500, s_max=16, k=k) for k in ks])
    # diffrax's test_ode_order: fit a line to log error against log k
    slope = np.polyfit(np.log(ks), np.log(errors), 1)[0]
    assert -1.2 <= slope <= -0.8, (slope, errors)  # measured: -0.99
    assert np.all(np.diff(errors) < 0), errors


def test_error_falls_with_s_before_the_flow_settles(vertical):
    # the shipped N = 250 and k = 300: the sketch is far from admissible (final-state error of
    # its controls 1.7e-1 after s = 0.05) and the flow brings it down to the floor by s = 1
    problem, _ = vertical
    errors = [
        _error(vertical, points=problem.solver.points, s_max=s, k=problem.k)
        for s in (0.05, 0.25, 1.0)
    ]
    assert errors[0] > 10 * errors[2], errors  # measured: 68 times
    assert errors[0] > errors[1] > errors[2], errors
