"""The followed path on the controls' knots (:mod:`motionsketch_cli.replay`) and the spline
the landing evaluates inside its steps (:func:`landing.spline_at`).

Facts from outside the code under test: scipy's not-a-knot CubicSpline; the exact solution
of the unstable linear system xdot = A x + b u(t), by Gauss-Legendre quadrature of the
variation-of-constants integral over each knot interval (where the spline is one cubic);
RK4's fourth order (the error falls 16-fold per halving).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.linalg import expm

from motionsketch_cli.controls.follow import replay, steps_through
from motionsketch_cli.controls.landing import midpoints, spline_at

RNG = np.random.default_rng(12)
#: an unstable linear system (eigenvalues 2.5 and -1.5: a small defect grows e^2.5-fold)
A = np.array([[0.5, 2.0], [2.0, 0.5]])
B = np.array([[0.0], [1.0]])


class Linear:
    """xdot = A x + B u, vectorised over leading axes as a ControlSystem."""

    n, p = 2, 1
    native_replay = None  # (a ControlSystem's default: the numpy loop)

    def velocity(self, x, u):
        return x @ A.T + u @ B.T


def exact_end(spline: CubicSpline, start: np.ndarray, knots: np.ndarray | None = None
              ) -> np.ndarray:
    """x at the last of ``knots`` (default the spline's: x(1)), interval by interval,
    x_{j+1} = e^{A h} x_j + int_{t_j}^{t_{j+1}} e^{A (t_{j+1} - s)} B u(s) ds, each integral
    by 10-point Gauss-Legendre (a cubic times an exponential: exact to rounding)."""
    nodes, weights = np.polynomial.legendre.leggauss(10)
    x = start.copy()
    knots = spline.x if knots is None else knots
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        h = b - a
        s = a + h * (nodes + 1) / 2
        integral = sum(w * expm(A * (b - si)) @ (B @ spline(si))
                       for si, w in zip(s, weights, strict=True))
        x = expm(A * h) @ x + h / 2 * integral
    return x


@pytest.mark.parametrize("s", [0.25, 0.5, 0.75, 0.1])
def test_the_spline_inside_the_steps_is_scipys(s):
    t = np.linspace(0, 1, 23)
    u = RNG.normal(size=(23, 3))
    want = CubicSpline(t, u, axis=0)(t[:-1] + s * (t[1] - t[0]))
    assert np.abs(spline_at(t, u, (s,))[0] - want).max() < 1e-12
    if s == 0.5:
        assert np.abs(midpoints(t, u) - want).max() < 1e-12


def test_the_replay_converges_to_the_exact_path_of_the_spline():
    t = np.linspace(0, 1, 41)
    spline = CubicSpline(t, np.sin(7 * t) + RNG.normal(scale=0.3, size=41), axis=0)
    spline = CubicSpline(t, spline(t)[:, None], axis=0)  # controls of shape (N, 1)
    start = np.array([0.3, -0.2])
    exact = exact_end(spline, start)
    run = replay(Linear(), t, spline, start, levels=(1, 2, 4, 8))
    errors = [np.abs(x[-1] - exact).max() for x in run.x]
    rates = [a / b for a, b in zip(errors[:-1], errors[1:], strict=True)]
    assert all(14 < r < 18 for r in rates), rates  # RK4's fourth order, the knots respected
    extrapolated = np.abs(run.extrapolated[-1] - exact).max()
    assert extrapolated < errors[-1] / 10
    assert extrapolated <= run.error  # the estimate bounds the error it estimates
    assert run.error < errors[-1]
    # the path at times between the knots: on the knots refined by them, exact there too
    t_out = np.linspace(0, 1, 97)
    steps, at = steps_through(t, t_out)
    assert len(steps) == len(np.union1d(t, t_out)) and np.abs(steps[at] - t_out).max() == 0
    on = replay(Linear(), steps, spline, start).extrapolated[at]
    assert np.abs(on[49] - exact_end(spline, start, steps[: at[49] + 1])).max() < 1e-11


def test_times_within_rounding_of_a_knot_are_merged_into_it():
    knots = np.linspace(0, 1, 11)
    steps, at = steps_through(knots, knots + 1e-15)
    assert len(steps) == 11 and (at == np.arange(11)).all()


def test_a_replay_that_blows_up_says_so():
    class Explosive(Linear):
        def velocity(self, x, u):
            return x**2 * 1e3

    t = np.linspace(0, 1, 30)
    run = replay(Explosive(), t, CubicSpline(t, np.zeros((30, 1)), axis=0), np.array([5.0, 5.0]))
    assert not run.finite
    assert np.isnan(run.x[:, -1]).all()


def test_a_level_beyond_rk4s_stability_bound_is_left_out():
    # xdot = -2000 x on 500 knots: h |lambda| = 4 breaks RK4's single steps (|R(-4)| = 5, to
    # infinity in 500 steps), not its half and quarter steps
    class Stiff(Linear):
        n = 1

        def velocity(self, x, u):
            return -2000.0 * x + u

    t = np.linspace(0, 1, 501)
    run = replay(Stiff(), t, CubicSpline(t, np.ones((501, 1)), axis=0), np.array([1.0]))
    assert run.finite and not np.isfinite(run.x[0]).all()
    assert np.isfinite(run.extrapolated).all() and np.isfinite(run.error)
    assert run.error == pytest.approx(np.abs(run.x[2] - run.x[1]).max() / 15)  # two levels
    assert run.extrapolated[-1, 0] == pytest.approx(1 / 2000, rel=1e-9)  # the equilibrium


def test_levels_must_nest():
    t = np.linspace(0, 1, 5)
    with pytest.raises(ValueError, match="levels"):
        replay(Linear(), t, CubicSpline(t, np.zeros((5, 1)), axis=0), np.zeros(2), levels=(3, 4))
