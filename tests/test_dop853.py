"""The project's DOP853 (:mod:`controls.dop853`) against scipy's ``solve_ivp(method="DOP853")``:
the same method step for step, so the same numbers to the bit, and its order on a problem
with a known solution."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate

from motionsketch_cli.controls.dop853 import dop853


def _systems():
    """(name, f(t, y), y0, t_eval): linear, nonlinear, time-dependent, a state of zeros,
    a stiffish decay and a single time step's interval."""
    A = np.array([[0.0, 1.0], [-4.0, -0.1]])
    yield "oscillator", lambda t, y: A @ y, np.array([1.0, 0.0]), np.linspace(0, 10, 251)
    yield ("pendulum", lambda t, y: np.array([y[1], -np.sin(y[0]) + 0.3 * np.cos(2 * t)]),
           np.array([2.5, 0.0]), np.linspace(0, 7, 40))
    yield ("unicycle", lambda t, y: np.array([np.cos(y[2]) * (1 + t), np.sin(y[2]) * (1 + t),
                                              np.sin(3 * t)]),
           np.zeros(3), np.linspace(0, 1, 250))
    yield "stiffish", lambda t, y: -50.0 * (y - np.cos(t)), np.array([2.0]), \
        np.linspace(0, 2, 17)
    yield "uneven", lambda t, y: np.array([y[1], -y[0]]), np.array([0.0, 1.0]), \
        (1 - np.cos(np.linspace(0, np.pi, 33))) * 1.5


@pytest.mark.parametrize("rtol, atol", [(1e-10, 1e-12), (1e-13, 1e-15), (1e-6, 1e-9),
                                        (1e-20, 1e-20)])
@pytest.mark.parametrize("case", list(_systems()), ids=lambda c: c[0])
def test_the_same_numbers_as_scipy(case, rtol, atol):
    _, f, y0, t = case
    ours = dop853(f, t, y0, rtol=rtol, atol=atol)
    with pytest.warns(UserWarning) if rtol < 1e-14 else _nothing():
        theirs = scipy.integrate.solve_ivp(f, (t[0], t[-1]), y0, method="DOP853", t_eval=t,
                                           rtol=rtol, atol=atol)
    assert ours.success and theirs.success
    assert np.array_equal(ours.y, theirs.y.T)  # to the bit
    assert ours.nfev == theirs.nfev


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_order_eight_on_a_known_solution():
    """y' = -2 t y^2, y(0) = 1: y = 1 / (1 + t^2).  The error falls with the tolerance (an
    8th-order method meets it: within 10x of it over five decades) and the dense output
    between the steps keeps it."""
    f = lambda t, y: -2.0 * t * y**2  # noqa: E731
    t = np.linspace(0.0, 3.0, 301)
    exact = 1.0 / (1.0 + t**2)
    for tol in (1e-6, 1e-8, 1e-10, 1e-12):
        run = dop853(f, t, np.array([1.0]), rtol=tol, atol=tol * 1e-2)
        assert np.abs(run.y[:, 0] - exact).max() < 10 * tol


def test_a_failing_right_side_stops_it_with_what_it_reached():
    """A blow-up in finite time (y' = y^2 from 1: y = 1 / (1 - t)) ends unsuccessful, with
    the rows before it; an exception of the right side passes through."""
    run = dop853(lambda t, y: y**2, np.linspace(0.0, 2.0, 21), np.array([1.0]))
    assert not run.success and "step size" in run.message
    assert 0 < len(run.y) < 21 and np.isfinite(run.y).all()

    class Stop(Exception):
        pass

    def boom(t, y):
        if t > 0.5:
            raise Stop
        return -y

    with pytest.raises(Stop):
        dop853(boom, np.linspace(0.0, 1.0, 5), np.array([1.0]))
