"""The project's integrators (:mod:`integrators`) against scipy's: DOP853 against
``solve_ivp(method="DOP853")`` and the BDF against ``scipy.integrate.BDF``, the same methods
step for step, so the same numbers to the bit (and the same counts); DOP853's order on a
problem with a known solution, and the flow's BDF on a shipped problem's method of lines."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate

from motionsketch_cli.integrators.bdf import BDF
from motionsketch_cli.integrators.dop853 import dop853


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


def _stiff_systems():
    """(name, f(t, y), its Jacobian (sparse), y0, t_bound): a stiff linear chain (a heat
    equation's lines), Robertson's kinetics and a nonlinear reaction-diffusion."""
    import scipy.sparse as sps

    n = 40
    h = 1.0 / (n + 1)
    L = sps.diags([np.ones(n - 1), -2 * np.ones(n), np.ones(n - 1)], [-1, 0, 1]) / h**2
    x = np.linspace(h, 1 - h, n)
    yield "heat", lambda t, y: L @ y + np.sin(np.pi * x), lambda t, y: L, x * (1 - x), 0.5

    def robertson(t, y):
        return np.array([-0.04 * y[0] + 1e4 * y[1] * y[2],
                         0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2, 3e7 * y[1] ** 2])

    def robertson_jac(t, y):
        return sps.csc_matrix(np.array([[-0.04, 1e4 * y[2], 1e4 * y[1]],
                                        [0.04, -1e4 * y[2] - 6e7 * y[1], -1e4 * y[1]],
                                        [0.0, 6e7 * y[1], 0.0]]))

    yield "robertson", robertson, robertson_jac, np.array([1.0, 0.0, 0.0]), 40.0
    yield ("reaction", lambda t, y: L @ y + y * (1 - y) * 20,
           lambda t, y: L + sps.diags(20 * (1 - 2 * y)), 0.5 + 0.4 * np.sin(3 * np.pi * x), 2.0)


@pytest.mark.parametrize("rtol, atol", [(1e-6, 1e-9), (1e-3, 1e-6), (1e-10, 1e-12)])
@pytest.mark.parametrize("case", list(_stiff_systems()), ids=lambda c: c[0])
def test_the_bdf_steps_as_scipys(case, rtol, atol):
    """Every step's t and y, the dense output inside it and the counts: scipy's to the
    bit."""
    _, f, jac, y0, t_bound = case
    ours = BDF(f, 0.0, y0, t_bound, rtol=rtol, atol=atol, jac=jac)
    theirs = scipy.integrate.BDF(f, 0.0, y0, t_bound, rtol=rtol, atol=atol, jac=jac)
    steps = 0
    while theirs.status == "running":
        assert ours.step() == theirs.step()
        assert ours.status == theirs.status and ours.t == theirs.t
        assert np.array_equal(ours.y, theirs.y)
        middle = 0.5 * (theirs.t_old + theirs.t)
        assert np.array_equal(ours.dense_output()(middle), theirs.dense_output()(middle))
        steps += 1
    assert ours.status == "finished" and steps > 5
    assert (ours.nfev, ours.njev, ours.nlu) == (theirs.nfev, theirs.njev, theirs.nlu)


def test_the_flow_of_a_shipped_problem_is_scipys():
    """The method of lines of the vertical arm (its BDF, the flow's tolerances): the same
    curve as scipy's BDF at the end, to the bit."""
    from motionsketch_cli import compile_problem, load_problem
    from motionsketch_cli.discretise.differences import Grid
    from motionsketch_cli.lagrangian import Riemannian
    from motionsketch_cli.solvers.flow import MethodOfLines

    from .conftest import PROBLEMS

    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    model = compile_problem(problem)
    v0 = problem.sketch(np.linspace(0, 1, 60))
    v0[0], v0[-1] = problem.start, problem.goal
    lines = MethodOfLines(Grid(60, v0[0], v0[-1]), Riemannian(model))
    args = dict(rtol=1e-6, atol=1e-9, jac=lambda s, y: lines.jacobian(y, 300.0))
    ours = BDF(lambda s, y: lines.rhs(y, 300.0), 0.0, v0[1:-1].ravel(), 1.0, **args)
    theirs = scipy.integrate.BDF(lambda s, y: lines.rhs(y, 300.0), 0.0, v0[1:-1].ravel(),
                                 1.0, **args)
    while theirs.status == "running":
        ours.step()
        theirs.step()
    assert ours.status == "finished" and np.array_equal(ours.y, theirs.y)
    assert ours.nfev == theirs.nfev and ours.nlu == theirs.nlu


def test_the_flows_banded_factors_take_scipys_steps():
    """The flow's BDF factorises I - c J in LAPACK's banded storage (MethodOfLines.factor)
    instead of SuperLU's: the same matrix (its solves equal a dense solve's to rounding), and
    the same steps as scipy's BDF on the vertical arm's lines: as many, and where rounding
    moves the step-size rule's err^(-1/(k+1)), by far less than the tolerance (1e-6)."""
    from motionsketch_cli import compile_problem, load_problem
    from motionsketch_cli.discretise.differences import Grid
    from motionsketch_cli.lagrangian import Riemannian
    from motionsketch_cli.solvers.flow import MethodOfLines

    from .conftest import PROBLEMS

    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    model = compile_problem(problem)
    v0 = problem.sketch(np.linspace(0, 1, 60))
    v0[0], v0[-1] = problem.start, problem.goal
    lines = MethodOfLines(Grid(60, v0[0], v0[-1]), Riemannian(model))
    y0 = v0[1:-1].ravel()
    A = np.eye(len(y0)) - 0.01 * lines.jacobian(y0, 300.0).toarray()
    b = np.random.default_rng(1).standard_normal(len(y0))
    lu = lines.factor(0.01, lines.tridiagonal(y0, 300.0))
    assert np.allclose(lu.solve(b), np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)
    ours = BDF(lambda s, y: lines.rhs(y, 300.0), 0.0, y0, 1.0, rtol=1e-6, atol=1e-9,
               jac=lambda s, y: lines.tridiagonal(y, 300.0), factor=lines.factor)
    theirs = scipy.integrate.BDF(lambda s, y: lines.rhs(y, 300.0), 0.0, y0, 1.0, rtol=1e-6,
                                 atol=1e-9, jac=lambda s, y: lines.jacobian(y, 300.0))
    while theirs.status == "running":
        ours.step()
        theirs.step()
        assert ours.t == pytest.approx(theirs.t, rel=1e-7)
    assert ours.status == "finished"
    assert np.abs(ours.y - theirs.y).max() < 1e-8 * np.abs(theirs.y).max()
    assert (ours.nfev, ours.nlu) == (theirs.nfev, theirs.nlu)
