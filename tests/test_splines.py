"""The project's cubic splines (``splines.py``) against scipy.interpolate's, an implementation
from outside the code under test: the not-a-knot spline's values, slopes and integral on
uniform, Chebyshev and random knots, along any axis, with two and three knots (the line and
the parabola), and the cubic Hermite interpolant; and a robot's solve imports none of
scipy.interpolate (nor scipy.optimize) any more.

Expected values: scipy's numbers to 1e-13 of the values' size (the same linear system and
cubics, in another order of operations).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import interpolate

from motionsketch_cli.splines import CubicSpline, hermite

from .helpers import CLEAR_POST

RNG = np.random.default_rng(11)


def knots(kind: str, N: int) -> np.ndarray:
    if kind == "uniform":
        return np.linspace(0.0, 1.0, N)
    if kind == "chebyshev":
        return 0.5 - 0.5 * np.cos(np.pi * np.arange(N) / (N - 1))
    return np.sort(np.concatenate([[0.0, 1.0], RNG.uniform(0.0, 1.0, N - 2)]))


def close(a: np.ndarray, b: np.ndarray, size: float) -> bool:
    return bool(np.abs(a - b).max() <= 1e-13 * max(size, 1.0))


@pytest.mark.parametrize("N", [2, 3, 4, 5, 40, 250])
@pytest.mark.parametrize("kind", ["uniform", "chebyshev", "random"])
def test_the_not_a_knot_spline_is_scipys(N, kind):
    x = knots(kind, N)
    y = RNG.standard_normal((N, 3))
    theirs, ours = interpolate.CubicSpline(x, y, axis=0), CubicSpline(x, y, axis=0)
    t = np.linspace(-0.05, 1.05, 301)  # beyond the ends too: the end cubics go on
    size = float(np.abs(theirs(t)).max())
    assert close(ours(t), theirs(t), size)
    assert close(ours(x, 1), theirs(x, 1), float(np.abs(theirs(x, 1)).max()))
    assert close(ours.antiderivative()(t), theirs.antiderivative()(t), size)
    assert ours(0.37).shape == (3,) and close(ours(0.37), theirs(0.37), size)
    assert (ours.x == x).all() and ours.c.shape == theirs.c.shape


@pytest.mark.parametrize("axis", [0, 1, 2, -1])
def test_a_spline_along_any_axis_is_scipys(axis):
    x = knots("chebyshev", 17)
    shape = [4, 3, 5]
    shape[axis] = 17
    y = RNG.standard_normal(shape)
    t = RNG.uniform(0.0, 1.0, (6, 2))
    theirs = interpolate.CubicSpline(x, y, axis=axis)(t)
    ours = CubicSpline(x, y, axis=axis)(t)
    assert ours.shape == theirs.shape and close(ours, theirs, float(np.abs(theirs).max()))


def test_the_hermite_interpolant_is_scipys():
    x = knots("random", 30)
    y, slopes = RNG.standard_normal((30, 4)), RNG.standard_normal((30, 4))
    t = np.linspace(0.0, 1.0, 999)
    theirs = interpolate.CubicHermiteSpline(x, y, slopes, axis=0)(t)
    assert close(hermite(x, y, slopes, t), theirs, float(np.abs(theirs).max()))


@pytest.mark.parametrize("x, y, match", [
    ([0.0], [[1.0]], "at least 2"),
    ([0.0, 1.0, 1.0], [[1.0], [2.0], [3.0]], "increasing"),
    ([0.0, 1.0], [[1.0], [2.0], [3.0]], "as many"),
])
def test_bad_knots_are_refused(x, y, match):
    with pytest.raises(ValueError, match=match):
        CubicSpline(x, y)




def test_a_joint_space_robots_solve_imports_no_scipy_interpolate(tmp_path):
    # (a MotionBenchMaker request's kind: joints among shapes, steady, no tasks and no
    # timing -- toppra's timing imports scipy.interpolate itself, a task's DOP853 and the
    # flow's BDF scipy.integrate)
    pytest.importorskip("pinocchio")
    pytest.importorskip("example_robot_data")
    problem = tmp_path / "post.yaml"
    problem.write_text(CLEAR_POST + "solver: {method: steady}\n")
    code = ("import sys; from motionsketch_cli import load_problem, solve; "
            f"s = solve(load_problem({str(problem)!r})); print(s.status); "
            "print(sorted(m for m in ('scipy.interpolate', 'scipy.optimize', "
            "'scipy.integrate') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    status, imported = done.stdout.strip().splitlines()[-2:]
    assert status == "finished" and imported == "[]", done.stdout
