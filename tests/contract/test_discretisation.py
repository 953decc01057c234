"""The contract of the Discretisation seam (``motionsketch_cli/discretise/base.py``): a curve
of N points whose ends are the start and the goal, its points, velocities and accelerations
(:meth:`~Discretisation.points`), and the Jacobian of the covariant residual assembled from
the Lagrangian's blocks (:meth:`~Discretisation.factorise`), which Newton, the warm-up and
continuation in k all solve with.

For every implementation (second-order differences, :class:`differences.Grid`; Chebyshev
collocation, :class:`chebyshev.ChebyshevGrid`, with its Jacobian assembled in numpy and in
C), on a small problem of each Lagrangian (geodesic, projector form, drift):

* the layout: N points from t = 0 to 1, the unknowns the N - 2 interior points, the ends
  fixed at the start and the goal whatever the unknowns;
* :meth:`~Discretisation.points` is exact on polynomials of the method's degree (``EXACT``:
  quadratics for differences, degree N - 1 for N Chebyshev nodes) and, one degree beyond,
  off by the method's leading error;
* the factorised matrix (by :meth:`~Discretisation.factorise` and by the grid's fused call,
  :meth:`CovariantSystem.linearise`) is dR/dy - shift diag(M) for R formed from
  :meth:`~Discretisation.points` and differentiated by central differences: a solve with
  its factors has a backward error of the differences' size in that matrix.

A new Discretisation subclass is covered by adding a constructor to ``GRIDS`` (and its
exact degree to ``EXACT``); ``test_every_discretisation_is_exercised`` fails until then.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import numpy as np
import pytest

import motionsketch_cli.discretise as discretise
from motionsketch_cli import load_problem
from motionsketch_cli.discretise.base import Discretisation
from motionsketch_cli.discretise.chebyshev import ChebyshevGrid
from motionsketch_cli.discretise.differences import Grid
from motionsketch_cli.discretise.residual import CovariantSystem
from motionsketch_cli.lagrangian import lagrangian_for, residual
from motionsketch_cli.spec.settings import native_options

from ..conftest import PROBLEMS
from ..helpers import build, fd_jacobian, perturbed

#: Constructors (points, start, goal) of every discretisation, by name.
GRIDS = {
    "differences": lambda N, start, goal: Grid(N, start, goal),
    "chebyshev": lambda N, start, goal: ChebyshevGrid(N, start, goal, native=None),
    "chebyshev-native": lambda N, start, goal: ChebyshevGrid(N, start, goal,
                                                             native=native_options()),
}
#: The highest polynomial degree in t each differentiates exactly (v_t and v_tt), for N.
EXACT = {Grid: lambda N: 2, ChebyshevGrid: lambda N: N - 1}
#: One problem per Lagrangian: geodesic (C terms), projector form (C table), drift.
PROBLEM_NAMES = ("two_link_vertical", "three_link_rail", "double_integrator")
N = 9
K = 300.0
#: Central differences' step; R's terms are of size |G| |v| / h^2 and J's |G| / h^2, so the
#: differences' error is eps |v| / EPS ~ 1e-9 of J plus truncation EPS^2: far below RTOL.
EPS = 1e-6
RTOL = 1e-6
#: Rounding of a differentiation matrix applied to values of size 1: D^2's entries grow like
#: 1/h^2 (differences) and N^4 (Chebyshev): this many ulps of the largest.
ULPS = 1e3


def _implementations() -> set[type]:
    for info in pkgutil.iter_modules(discretise.__path__):
        importlib.import_module(f"{discretise.__name__}.{info.name}")

    def below(cls):
        for sub in cls.__subclasses__():
            yield sub
            yield from below(sub)

    return {c for c in below(Discretisation) if not inspect.isabstract(c)
            and c.__module__.startswith(discretise.__name__)}


@pytest.fixture(scope="module")
def lagrangians():
    out = {}
    for name in PROBLEM_NAMES:
        problem = load_problem(PROBLEMS / f"{name}.yaml")
        out[name] = problem, lagrangian_for(build(problem), problem.horizon)
    return out


@pytest.fixture(params=sorted(GRIDS))
def kind(request):
    return request.param


def test_every_discretisation_is_exercised():
    made = {type(make(N, np.zeros(2), np.ones(2))) for make in GRIDS.values()}
    assert _implementations() <= made, f"not exercised: {_implementations() - made}"
    assert made <= set(EXACT), f"no exact degree declared: {made - set(EXACT)}"


def test_layout_and_fixed_ends(kind):
    start, goal = np.array([0.5, -1.0, 2.0]), np.array([1.5, 0.0, -2.0])
    grid = GRIDS[kind](N, start, goal)
    assert (grid.N, grid.n, grid.M) == (N, 3, N - 2)
    assert grid.t.shape == (N,) and grid.t[0] == 0.0 and grid.t[-1] == 1.0
    assert np.all(np.diff(grid.t) > 0)
    assert isinstance(grid.reuse_factors, bool) and grid.rounding_floor >= 0.0
    rng = np.random.default_rng(0)
    for _ in range(2):
        y = rng.standard_normal(grid.M * grid.n)
        v = grid.curve(y)
        assert v.shape == (N, 3)
        np.testing.assert_array_equal(v[0], start)
        np.testing.assert_array_equal(v[-1], goal)
        np.testing.assert_array_equal(v[1:-1], y.reshape(grid.M, 3))
        x, v_t, v_tt = grid.points(y)
        assert x.shape == v_t.shape == v_tt.shape == (grid.M, 3)
        np.testing.assert_array_equal(x, y.reshape(grid.M, 3))


def polynomial(degree: int, n: int, seed: int) -> tuple[np.ndarray, ...]:
    """Coefficients c (degree + 1, n) of v(t) = sum_j c_j t^j, a random polynomial curve."""
    return np.random.default_rng(seed).standard_normal((degree + 1, n))


def evaluate(c: np.ndarray, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """The polynomial's ``derivative``-th derivative at t, shape (len(t), n)."""
    for _ in range(derivative):
        c = c[1:] * np.arange(1, len(c))[:, None]
    return np.stack([t**j for j in range(len(c))], axis=1) @ c


def on_grid(kind: str, c: np.ndarray):
    """The grid of the polynomial curve's ends, and its unknowns: the curve at the interior
    points."""
    ends = evaluate(c, np.array([0.0, 1.0]))
    grid = GRIDS[kind](N, ends[0], ends[1])
    return grid, evaluate(c, grid.t[1:-1]).ravel()


def rounding(grid) -> float:
    """The differentiation's rounding on values of size 1: its largest entry's ulps."""
    largest = (N - 1) ** 2 if isinstance(grid, Grid) else N**4
    return ULPS * np.finfo(float).eps * largest


def test_exact_on_polynomials(kind):
    degree = EXACT[type(GRIDS[kind](N, np.zeros(1), np.ones(1)))](N)
    c = polynomial(degree, 3, seed=1)
    grid, y = on_grid(kind, c)
    x, v_t, v_tt = grid.points(y)
    t = grid.t[1:-1]
    scale = np.abs(c).sum()
    assert np.abs(v_t - evaluate(c, t, 1)).max() <= rounding(grid) * scale
    assert np.abs(v_tt - evaluate(c, t, 2)).max() <= rounding(grid) * scale


def test_one_degree_beyond_is_not_exact(kind):
    """The exact degree is sharp: one more and the method's truncation error shows (for
    differences, exactly c_3 h^2 in v_t)."""
    degree = EXACT[type(GRIDS[kind](N, np.zeros(1), np.ones(1)))](N) + 1
    c = polynomial(degree, 3, seed=2)
    grid, y = on_grid(kind, c)
    _, v_t, _ = grid.points(y)
    error = v_t - evaluate(c, grid.t[1:-1], 1)
    assert np.abs(error).max() > 1e3 * rounding(grid) * np.abs(c).sum()
    if isinstance(grid, Grid):
        expected = np.broadcast_to(c[3] * grid.h**2, error.shape)
        assert np.abs(error - expected).max() <= rounding(grid) * np.abs(c).sum()


def unknowns(problem, grid, seed: int = 3) -> np.ndarray:
    """The sketch at the interior points, bent off it (clear of obstacles)."""
    rng = np.random.default_rng(seed)
    v = problem.sketch(grid.t[1:-1])
    return perturbed(problem, v, 0.02 * rng.standard_normal(v.shape)).ravel()


def backward_error(A: np.ndarray, lu, seed: int = 4) -> float:
    """|A x - b| / (|A| |x|) for x solved with ``lu``: small iff lu factorises A (to that
    accuracy), whatever A's condition."""
    b = np.random.default_rng(seed).standard_normal(len(A))
    x = lu.solve(b)
    return float(np.abs(A @ x - b).max() / (np.abs(A).max() * np.abs(x).max()))


@pytest.mark.parametrize("name", PROBLEM_NAMES)
@pytest.mark.parametrize("shift", [0.0, 3.0])
def test_jacobian_against_differences_of_the_residual(kind, lagrangians, name, shift):
    problem, lag = lagrangians[name]
    grid = GRIDS[kind](N, problem.start, problem.goal)
    system = CovariantSystem(grid, lag)
    y = unknowns(problem, grid)

    def R(z):  # formed here from the grid's points: not the grid's own residual call
        return residual(lag, *grid.points(z), K).ravel()

    mass = lag.split(*grid.points(y)[:2], K)[0]
    A = fd_jacobian(R, y, eps=EPS)
    for i in range(grid.M):  # - shift diag(M), one n x n block per point
        A[i * grid.n:(i + 1) * grid.n, i * grid.n:(i + 1) * grid.n] -= shift * mass[i]
    R0, blocks = system.linearisation(y, K)
    np.testing.assert_allclose(R0, R(y), rtol=0, atol=1e-12 * np.abs(R0).max())
    assert backward_error(A, system.factorise(blocks, shift)) <= RTOL
    R1, lu = system.linearise(y, K, shift)  # the grid's fused call, where it has one
    np.testing.assert_allclose(R1, R(y), rtol=0, atol=1e-11 * np.abs(R0).max())
    assert backward_error(A, lu) <= RTOL
    np.testing.assert_allclose(system.residual(y, K), R(y), rtol=0,
                               atol=1e-11 * np.abs(R0).max())


def test_the_contract_catches_a_wrong_assembly(lagrangians):
    """Differences whose R_p term has the wrong sign fail the Jacobian check."""
    class Flipped(Grid):
        def factorise(self, Rx, Rp, G, shift):
            return super().factorise(Rx, -Rp, G, shift)

    problem, lag = lagrangians["two_link_vertical"]
    grid = Flipped(N, problem.start, problem.goal)
    y = unknowns(problem, grid)
    A = fd_jacobian(lambda z: residual(lag, *grid.points(z), K).ravel(), y, eps=EPS)
    _, blocks = CovariantSystem(grid, lag).linearisation(y, K)
    assert backward_error(A, grid.factorise(*blocks, 0.0)) > 1e3 * RTOL
