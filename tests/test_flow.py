"""The GHF by the method of lines (eq. 9): Jacobian, a flat metric, snapshots, failures.

Expected values come from finite differences of the right-hand side and from
the heat equation, which is what eq. (9) becomes for a constant metric: its
discrete modes sin(j pi t_i) decay like exp(-lambda_j s) with
lambda_j = 4/h^2 sin^2(j pi h / 2) -> j^2 pi^2.
"""

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from motionsketch_cli import load_problem, problem_from_text
from motionsketch_cli.model import connection

from .conftest import DRIFTLESS, slow_if_costly
from .helpers import build, fd_jacobian, flow_of, method_of_lines, perturbed, sketch_on

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
PROBLEM_FILES = DRIFTLESS  # drift problems: tests/test_drift.py


# --------------------------------------------------------------- the Jacobian


def _laplacian(M, n, h):
    """The v_tt part of the Jacobian: block tridiagonal (1, -2, 1)/h^2 times I_n."""
    T = (
        np.diag(-2.0 * np.ones(M)) + np.diag(np.ones(M - 1), 1) + np.diag(np.ones(M - 1), -1)
    ) / h**2
    return np.kron(T, np.eye(n))


@pytest.mark.slow
@pytest.mark.parametrize("path", slow_if_costly(PROBLEM_FILES), ids=lambda p: p.stem)
def test_jacobian_against_finite_differences_of_rhs(path):
    problem = load_problem(path)
    compiled = build(problem)
    N, n = 12, compiled.n
    lines = method_of_lines(compiled, problem, N)
    rng = np.random.default_rng(7)
    v = sketch_on(problem, N)
    v[1:-1] = perturbed(problem, v[1:-1], 0.02 * rng.standard_normal(v[1:-1].shape))
    y = v[1:-1].ravel()
    f = lines.rhs(y, problem.k)
    assert f.shape == y.shape == ((N - 2) * n,)
    J = lines.jacobian(y, problem.k)
    assert J.shape == (len(y), len(y))
    J = J.toarray()
    J_fd = fd_jacobian(lambda z: lines.rhs(z, problem.k), y)
    assert np.abs(J - J_fd).max() < 1e-6 * np.abs(J_fd).max()
    # the Laplacian dominates J for the arm; compare the Christoffel part on its own scale
    L = _laplacian(N - 2, n, 1.0 / (N - 1))
    if not np.abs(J - L).any():  # a flat metric (a robot in joint space): no Christoffel part,
        assert np.abs(J_fd - L).max() < 1e-6 * np.abs(J_fd).max()  # and differences agree
    else:
        assert np.abs((J - L) - (J_fd - L)).max() < 1e-6 * np.abs(J_fd - L).max()
    # block tridiagonal: point i couples to i - 1, i, i + 1 only
    block = np.arange(len(y)) // n
    far = np.abs(block[:, None] - block[None, :]) > 1
    assert np.all(J[far] == 0)


# --------------------------------------------------------------- flat metric

FLAT = """
name: flat
state: [x, y]
metric: {k: 1}
start: [0, 0]
goal: [1, 2]
sketch:
  x: t + 0.3*sin(pi*t)
  y: 2*t + 0.2*sin(2*pi*t)
solver: {points: 101, s_max: 2, snapshots: 21}
"""


@pytest.fixture(scope="module")
def flat():
    problem = problem_from_text(FLAT)
    compiled = build(problem)
    return problem, compiled, flow_of(compiled, problem)


def test_flat_metric_is_euclidean(flat):
    _, compiled, _ = flat
    assert (compiled.m, compiled.p) == (0, 0)  # no constraints, no fields: G = I
    x = np.random.default_rng(0).standard_normal((5, 2))
    assert_allclose(compiled.G(x, 1.0), np.broadcast_to(np.eye(2), (5, 2, 2)), rtol=0, atol=0)
    assert np.all(compiled.christoffel(x, 1.0) == 0)


def test_flat_metric_flows_to_the_straight_line(flat):
    _, _, result = flat
    assert result.status == "finished", result.message
    line = np.stack([result.t, 2 * result.t], axis=-1)
    deviation = np.abs(result.v - line).max(axis=(1, 2))
    # the slowest mode, 0.3 sin(pi t) in x, is down to 0.3 exp(-2 pi^2) = 8e-10 at s = 2;
    # what is left (2e-8 measured) is the integrator's rtol = 1e-6, atol = 1e-9
    assert deviation[0] == pytest.approx(0.3, rel=1e-3)
    assert deviation[-1] < 1e-6
    assert deviation[-1] < 1e-7 * deviation[0]


@pytest.fixture(scope="module")
def flat_tight(flat):
    # the same flow with the integrator's error well below the modes' amplitudes
    problem, compiled, _ = flat
    return problem, flow_of(compiled, problem, rtol=1e-9, atol=1e-12)


def test_flat_metric_modes_decay_like_the_heat_equation(flat_tight):
    problem, result = flat_tight
    assert result.status == "finished", result.message
    t, s = result.t, result.s
    h = 1.0 / (problem.solver.points - 1)
    modes = ((0, 0.3, 1.0, (1, 5)), (1, 0.2, 2.0, (0, 1)))
    for j, (coord, amplitude, slope, (a, b)) in enumerate(modes, start=1):
        lam = 4 / h**2 * np.sin(j * np.pi * h / 2) ** 2  # -> j^2 pi^2 as h -> 0
        deviation = result.v[:, :, coord] - slope * t
        # the sketch is one discrete mode per coordinate, so it stays one
        for i in (1, 2, 5):
            assert_allclose(
                deviation[i],
                amplitude * np.exp(-lam * s[i]) * np.sin(j * np.pi * t),
                rtol=0,
                atol=1e-7 * amplitude,
            )
        # the rate between two snapshots where the mode has fallen by about e^-4
        rate = np.log(np.abs(deviation[a]).max() / np.abs(deviation[b]).max()) / (s[b] - s[a])
        assert rate == pytest.approx(j**2 * np.pi**2, rel=1e-3)
        assert rate == pytest.approx(lam, rel=1e-5)  # measured: 2e-7
    # at s = 2 only the slowest mode is left: 0.3 exp(-2 pi^2) = 8e-10 (measured 9.0e-10)
    line = np.stack([t, 2 * t], axis=-1)
    slowest = 0.3 * np.exp(-(np.pi**2) * s[-1])
    assert np.abs(result.v[-1] - line).max() == pytest.approx(slowest, rel=0.2)


def test_snapshots(flat):
    problem, compiled, result = flat
    settings = problem.solver
    assert_allclose(result.s, np.linspace(0.0, settings.s_max, settings.snapshots), rtol=1e-12)
    assert result.v.shape == (settings.snapshots, settings.points, 2)
    assert_allclose(result.t, np.linspace(0.0, 1.0, settings.points), rtol=0, atol=0)
    t = result.t
    assert_allclose(
        result.v[0],
        np.stack([t + 0.3 * np.sin(np.pi * t), 2 * t + 0.2 * np.sin(2 * np.pi * t)], axis=-1),
        rtol=0,
        atol=1e-14,
    )
    assert_allclose(result.v[:, 0], np.zeros((21, 2)), rtol=0, atol=1e-15)
    assert_allclose(result.v[:, -1], np.broadcast_to([1.0, 2.0], (21, 2)), rtol=0, atol=1e-15)
    assert_allclose(result.path, result.v[-1], rtol=0, atol=0)


def test_snapshots_of_the_arm():
    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    compiled = build(problem)
    result = flow_of(compiled, problem, points=40, s_max=0.5, snapshots=6)
    assert result.status == "finished", result.message
    assert result.success
    assert_allclose(result.s, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], rtol=1e-12, atol=0)
    assert_allclose(result.v[0], sketch_on(problem, 40), rtol=0, atol=0)
    assert_allclose(result.v[:, 0], np.broadcast_to(problem.start, (6, 4)), rtol=0, atol=1e-12)
    assert_allclose(result.v[:, -1], np.broadcast_to(problem.goal, (6, 4)), rtol=0, atol=1e-12)
    # the flow moves the curve: each snapshot differs from the one before
    assert np.all(np.abs(np.diff(result.v, axis=0)).max(axis=(1, 2)) > 1e-6)


# --------------------------------------------------------------- failures

#: F = [f_a f_b] with f_a = (1, 0), f_b = (1, x), so |v|_G^2 = v_x^2 + (v_x + x v_y)^2: moving
#: in y costs nothing on x = 0, where the two fields are parallel.  From (1, 0) to (1, 10) a
#: curve down to x = 0 and back costs about 2 sqrt(2), the straight one 10, and the flow drives
#: the curve onto the set where F loses rank.
SKEW = """
name: skew
state: [x, y]
vector_fields:
  a: [1, 0]
  b: [1, x]
metric: {k: 1}
start: [1, 0]
goal: [1, 10]
solver: {points: 41, s_max: 5, snapshots: 51}
"""


def _assert_failed_but_kept(result, settings, start, goal):
    assert result.status != "finished"
    assert not result.success
    assert isinstance(result.message, str) and result.message
    assert len(result.s) == len(result.v) >= 1
    assert result.s[-1] < settings.s_max
    assert np.all(np.diff(result.s) > 0)
    assert np.isfinite(result.v).all()
    S = len(result.v)
    assert_allclose(result.v[:, 0], np.broadcast_to(start, (S, len(start))), rtol=0, atol=1e-12)
    assert_allclose(result.v[:, -1], np.broadcast_to(goal, (S, len(goal))), rtol=0, atol=1e-12)


@pytest.mark.slow
def test_flow_onto_rank_loss_stops_with_a_status():
    problem = problem_from_text(SKEW)
    compiled = build(problem)
    # the sketch itself is harmless: x = 1 all along
    assert connection.rank_measure(compiled.F(problem.sketch(np.linspace(0, 1, 41)))).min() > 0.7
    result = flow_of(compiled, problem)
    _assert_failed_but_kept(result, problem.solver, problem.start, problem.goal)
    assert result.status in ("rank_lost", "integrator_failed", "diverged")
    # it stopped because the curve reached the singular set x = 0 (measured: x = 1.2e-8 at
    # s = 0.024, with BDF failing on "step size less than spacing between numbers")
    last = result.v[-1]
    assert np.abs(last[:, 0]).min() < 1e-4
    assert connection.rank_measure(compiled.F(last)).min() < 1e-4


def test_the_same_endpoints_closer_together_finish():
    # control for the test above: with goal (1, 3) the flow settles on a geodesic that dips
    # only to x = 0.09 (measured; its length in G, 1.99, is the same at s = 5, 20 and 80)
    problem = problem_from_text(SKEW.replace("goal: [1, 10]", "goal: [1, 3]"))
    result = flow_of(build(problem), problem)
    assert result.status == "finished", result.message
    assert np.abs(result.path[:, 0]).min() > 1e-2


#: G = exp(-2 x^2) I: far from x = 0 everything is cheap, so from (0, 0) to (0, 10) there is no
#: shortest curve; the flow pushes the curve out in x until G underflows to 0 (|x| ~ 19).
GAUSS = """
name: gauss
state: [x, y]
vector_fields:
  a: [exp(-x**2), 0]
  b: [0, exp(-x**2)]
metric: {k: 1}
start: [0, 0]
goal: [0, 10]
sketch: {x: 0.1*sin(pi*t)}
solver: {points: 41, s_max: 5, snapshots: 51, integrator: Radau}
"""


@pytest.mark.slow
def test_escaping_flow_with_singular_metric_stops_with_a_status():
    problem = problem_from_text(GAUSS)
    result = flow_of(build(problem), problem)
    _assert_failed_but_kept(result, problem.solver, problem.start, problem.goal)
    # measured: "rank_lost", the metric became singular near s = 0.0146 (Radau)
    assert result.status in ("rank_lost", "diverged", "integrator_failed")
    assert "s = " in result.message


def test_escaping_flow_with_bdf_stops_with_a_status():
    # with BDF the Jacobian turns NaN as G underflows and scipy's splu raises RuntimeError
    # ("Factor is exactly singular"), which solve_flow must turn into a status, not let escape
    problem = problem_from_text(GAUSS.replace("integrator: Radau", "integrator: BDF"))
    result = flow_of(build(problem), problem)
    _assert_failed_but_kept(result, problem.solver, problem.start, problem.goal)
    assert result.status in ("rank_lost", "diverged", "integrator_failed")


def test_a_flow_that_crawls_stops_at_max_steps_with_a_status():
    # k = 1e10 on six points makes BDF crawl (26,000 steps in 40 s without a limit)
    problem = load_problem(PROBLEMS / "two_link_benchmark.yaml")
    flow = flow_of(build(problem), problem, k=1e10, points=6, max_steps=300)
    assert flow.status == "stalled" and "max_steps" in flow.message
    assert flow.steps == 300 and np.isfinite(flow.v).all() and flow.s[-1] > 0
