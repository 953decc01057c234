"""The direct steady-state solve (s -> infinity) and the `auto` polish (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

from motionsketch_cli import load_problem, solve
from motionsketch_cli.lagrangian import ProjectorRiemannian
from motionsketch_cli.solvers.steady import solve_steady

from .conftest import PROBLEMS, SHIPPED_FILES, slow_if_costly
from .helpers import (
    build,
    covariant_system,
    fd_jacobian,
    flow_of,
    method_of_lines,
    perturbed,
    sketch_on,
)

SHIPPED = sorted(path.stem for path in SHIPPED_FILES)


@pytest.mark.parametrize("name", slow_if_costly(SHIPPED))
def test_covariant_jacobian_against_finite_differences(problems_dir, name):
    problem = load_problem(problems_dir / f"{name}.yaml")
    compiled = build(problem)
    N, shift = 12, 3.0
    system = covariant_system(compiled, problem, N)
    rng = np.random.default_rng(0)
    y = perturbed(problem, sketch_on(problem, N)[1:-1],
                  0.05 * rng.standard_normal((N - 2, compiled.n))).ravel()
    k = problem.k
    R, lu = system.linearise(y, k, shift=shift)
    J = fd_jacobian(lambda z: system.residual(z, k), y)
    G = compiled.G(y.reshape(N - 2, compiled.n), problem.k)
    for i in range(N - 2):  # the backward-Euler mass term -shift G on the diagonal blocks
        block = slice(i * compiled.n, (i + 1) * compiled.n)
        J[block, block] -= shift * G[i]
    # the factorised matrix must solve with J: compare J^-1 R with the LU's solution (at
    # k = 1e4, the robots', the differences' own error amplified by J^-1 is 4e-8 of the
    # largest entry: there to 1e-6 of it; a model whose second jet is by differences alike)
    exact = np.linalg.solve(J, R)
    atol = (1e-9 if compiled.max_order >= 2 and problem.k <= 1e3
            else 1e-6 * np.abs(exact).max())
    x = lu.solve(R)
    if problem.drifting:
        # an unstable swing-up's J is ill-conditioned: the differences' own error, amplified
        # by it, exceeds 1e-6 in J^-1 R; the backward error J x - R still shows a wrong block
        assert np.abs(J @ x - R).max() <= 1e-6 * np.abs(J).max() * np.abs(x).max()
    else:
        assert np.allclose(x, exact, rtol=1e-6, atol=atol)
    assert np.abs(R - system.residual(y, k)).max() <= 1e-13 * np.abs(R).max()
    # R is affine in k, so dR/dk is exact
    dk = (system.residual(y, k + 1) - system.residual(y, k - 1)) / 2
    assert np.allclose(system.k_derivative(y, k), dk, rtol=1e-9, atol=1e-9 * np.abs(dk).max())
    # where R vanishes the Lagrangian may take dR/dk from that (the projector's -R_1/(k - 1),
    # the metric's -R_0/k): at y, away from the solution, the two differ by what R is there
    rest = system.k_derivative(y, k, at_rest=True)
    one = 1 if isinstance(system.lagrangian, ProjectorRiemannian) else 0
    np.testing.assert_allclose(rest, system.k_derivative(y, k) - R / (k - one),
                               atol=1e-9 * np.abs(dk).max())
    # and G^-1 R is the method of lines' right-hand side (eq. 9)
    flow_rhs = method_of_lines(compiled, problem, N).rhs(y, k)
    assert system.flow_speed(y, k) == pytest.approx(np.abs(flow_rhs).max(), rel=1e-9)


@pytest.mark.slow
def test_flow_at_large_s_and_newton_agree(problems_dir):
    problem = load_problem(problems_dir / "two_link_vertical.yaml")
    compiled = build(problem)
    long = flow_of(compiled, problem, s_max=100, rtol=1e-10, atol=1e-12, snapshots=2)
    steady = solve_steady(compiled, sketch_on(problem, problem.solver.points),
                          k=problem.k)
    assert long.status == "finished" and steady.converged
    assert np.abs(long.path - steady.v).max() < 1e-6
    # and the steady curve is a zero of the discretised right-hand side of eq. (9)
    lines = method_of_lines(compiled, problem, problem.solver.points)
    R = lines.rhs(steady.v[1:-1].ravel(), problem.k)
    assert np.abs(R).max() * lines.grid.h**2 < 1e-12


def test_continuation_reaches_k_where_plain_newton_fails(problems_dir):
    problem = load_problem(problems_dir / "unicycle_parallel_park.yaml")
    compiled = build(problem)
    sketch = sketch_on(problem, problem.solver.points)
    plain = solve_steady(compiled, sketch, k=problem.k)
    assert not plain.converged  # Newton from the sketch at k = 1000 fails
    continued = solve_steady(compiled, sketch, k=problem.k, k_start=30, warm_s=0.1)
    assert continued.converged and continued.k_reached == problem.k and continued.stages > 1
    assert continued.warm_s[-1] >= 0.1 and np.all(np.diff(continued.warm_s) > 0)
    flow = flow_of(compiled, problem, s_max=100, snapshots=2)
    assert np.abs(flow.path - continued.v).max() < 1e-5  # the same curve as the long flow


def test_a_family_of_solutions_does_not_stop_newton(shipped):
    # Brockett's geodesics to (0, 0, 1) come in a family (rotations about the x3 axis), so the
    # plain Jacobian is singular at the solution; the backward-Euler shift keeps it regular
    s = shipped("brockett", method="steady")
    assert s.steady.converged and s.steady.residual < 1e-8
    assert s.corrected.errors.energy == pytest.approx(2 * np.pi, rel=2e-3)


@pytest.mark.slow
def test_methods_through_the_pipeline(problems_dir):
    problem = load_problem(problems_dir / "unicycle_parallel_park.yaml")
    compiled = build(problem)
    flow = solve(problem, model=compiled, method="flow")
    plans = {}
    for family in ("differences", "chebyshev"):
        steady = solve(problem, model=compiled, method="steady", discretisation=family)
        assert steady.status == "finished" and steady.steady.converged
        # the warm-up is kept as the flow's history: backward-Euler curves from the sketch on
        # (on Chebyshev nodes: their polynomials, evaluated on the points)
        warm = steady.flow
        assert warm.s[0] == 0 and warm.s[-1] >= problem.solver.warm_s and len(warm.s) > 2
        assert np.allclose(warm.v[0], sketch_on(problem, len(warm.t)), rtol=0,
                           atol=1e-10)
        assert steady.controls.errors.final_state_error < 1e-2
        plans[family] = steady.path
    assert np.abs(flow.path - plans["differences"]).max() < 1e-2  # the flow at s = 20 nearly
    # settled; the two discretisations of the same limit agree to the differences' error
    # (test_chebyshev.py shows that error falling like h^2 onto the Chebyshev plan)
    assert np.abs(plans["chebyshev"] - plans["differences"]).max() < 2e-2
    auto = solve(problem, model=compiled, method="auto")
    assert auto.steady.converged and np.abs(auto.path - plans["differences"]).max() < 1e-9


def test_a_solution_where_F_loses_rank_is_not_accepted(problems_dir, monkeypatch):
    import motionsketch_cli.solvers.steady as steady

    problem = load_problem(problems_dir / "two_link_vertical.yaml")
    compiled = build(problem)
    monkeypatch.setattr(steady, "check_along", lambda c, v, t: "F loses rank at t=0.5")
    result = steady.solve_steady(compiled, sketch_on(problem, problem.solver.points),
                                 k=problem.k)
    assert not result.converged and "loses rank" in result.message
    s = solve(problem, model=compiled, method="steady")
    assert s.status == "newton_failed" and "loses rank" in s.message


def test_the_continuation_step_follows_the_predictor_error_model():
    from motionsketch_cli.solvers import steady

    budget = steady.JUMP_ERROR * (1 + 2.0)
    # a stage predicted from k0 = 30 to k1 = 300 missed by e1: D = e1 / (1/30 - 1/300)^2
    D = 1e3
    e1 = D * (1 / 30 - 1 / 300) ** 2
    f = steady._model_factor(e1, 30.0, 300.0, 1e9, 2.0)
    assert 1 < f < 1e9 / 300
    assert D * (1 / 300 - 1 / (300 * f)) ** 2 == pytest.approx(budget, rel=1e-12)
    # where even the jump to the target k stays within the budget: straight there
    assert steady._model_factor(e1 * 1e-5, 30.0, 300.0, 1e4, 2.0) == pytest.approx(1e4 / 300)
    assert steady._model_factor(0.0, 30.0, 300.0, 1e4, 2.0) == pytest.approx(1e4 / 300)
    # nothing known (no predictor, no step): the usual rule
    assert steady._model_factor(np.inf, 30.0, 300.0, 1e4, 2.0) == 1.0
    assert steady._model_factor(1e-3, 0.0, 300.0, 1e4, 2.0) == 1.0


def test_a_continuation_whose_predictor_is_exact_jumps_to_k_with_the_same_plan(problems_dir,
                                                                              monkeypatch):
    # the Panda's plane task at k = 1e4: from k = 300 (predicted from 30 to 4e-6) the model
    # predicts the jump to 1e4 to 5e-8, so the stage at 3000 is skipped
    pytest.importorskip("pinocchio")
    from motionsketch_cli.solvers import steady

    problem = load_problem(problems_dir / "panda_plane.yaml")
    model = build(problem)
    jump = solve(problem, model=model, method="steady", points=100)
    monkeypatch.setattr(steady, "JUMP_ERROR", 0.0)  # the factor rule alone
    ten = solve(problem, model=model, method="steady", points=100)
    assert ten.steady.stages == 4 and jump.steady.stages == 3
    assert jump.steady.iterations == ten.steady.iterations - 1
    assert jump.status == ten.status == "finished"
    assert np.abs(jump.path - ten.path).max() < 1e-9
    assert jump.corrected.errors.final_state_error < 1e-10


@pytest.mark.parametrize("discretisation", ["chebyshev", "differences"])
def test_a_stage_predicted_far_from_its_solution_is_given_up_at_once(problems_dir, monkeypatch,
                                                                     discretisation):
    # the car's continuation meets stages whose first Newton step moves the curve by more
    # than a quarter of its size; each failed after STAGE_ITER iterations before: given up
    # after the first, the continuation halves its step in k the same way and lands on the
    # same plan with fewer iterations
    from motionsketch_cli.solvers import steady

    problem = load_problem(problems_dir / "car_parking.yaml")
    model = build(problem)
    options = {"compiled": model, "method": "steady", "discretisation": discretisation}
    fast = solve(problem, **options)
    monkeypatch.setattr(steady, "FAR_PREDICTOR", np.inf)
    slow = solve(problem, **options)
    assert fast.status == slow.status == "finished"
    assert fast.steady.iterations <= slow.steady.iterations - 7
    np.testing.assert_array_equal(fast.path, slow.path)


def test_newton_gives_up_at_once_on_a_first_step_beyond_max_first(problems_dir):
    from motionsketch_cli.solvers.newton import newton

    problem = load_problem(problems_dir / "two_link_vertical.yaml")
    model = build(problem)
    system = covariant_system(model, problem, 20)
    y = sketch_on(problem, 20)[1:-1].ravel()
    free = newton(system, y, problem.k)
    assert free.converged and free.first_step > 1e-3 * (1 + np.abs(y).max())
    far = newton(system, y, problem.k, max_first=1e-3)
    assert not far.converged and far.iterations == 1 and far.first_step == free.first_step


@pytest.mark.parametrize("name", ["brockett", "unicycle_parallel_park"])
def test_the_metric_k_derivative_at_rest_is_the_evaluated_one(name):
    """G = k A + B: where R = k R_A + R_B vanishes (a converged plan), dR/dk = R_A = -R_B / k
    from one evaluation; the same as R(1) - R(0) up to the plan's residual."""
    from motionsketch_cli.discretise.chebyshev import ChebyshevGrid
    from motionsketch_cli.lagrangian import Riemannian, residual

    problem = load_problem(PROBLEMS / f"{name}.yaml")
    model = build(problem)
    s = solve(problem, model=model, method="steady")
    lagrangian, k = Riemannian(model), s.steady.k_reached
    grid = ChebyshevGrid(s.spectral.M, problem.start, problem.goal)
    x, p, a = grid.points(s.spectral.v[1:-1].ravel())
    left = np.abs(residual(lagrangian, x, p, a, k)).max()
    evaluated = lagrangian.k_derivative(x, p, a)
    at_rest = lagrangian.k_derivative_at_rest(x, p, a, k)
    scale = np.abs(evaluated).max()
    assert left < 1e-8 * k * scale  # a zero of R, to Newton's tolerance
    np.testing.assert_allclose(at_rest, evaluated, atol=2 * left / k + 1e-12 * scale)
    np.testing.assert_array_equal(lagrangian.k_derivative_at_rest(x, p, a, 0.0), evaluated)
