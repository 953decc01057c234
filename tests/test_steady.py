"""The direct steady-state solve (s -> infinity) and the `auto` polish (issue 4)."""

from __future__ import annotations

import numpy as np

from motionsketch_cli import compile_problem, load_problem, solve, solve_flow
from motionsketch_cli.steady import solve_steady


def test_flow_at_large_s_and_newton_agree(problems_dir):
    problem = load_problem(problems_dir / "two_link_vertical.yaml")
    compiled = compile_problem(problem)
    long = solve_flow(compiled, problem.solver.replace(s_max=100, rtol=1e-10, atol=1e-12,
                                                       snapshots=2))
    t = np.linspace(0, 1, problem.solver.points)
    steady = solve_steady(compiled, compiled.sketch(t))
    assert long.status == "finished" and steady.converged
    assert np.abs(long.path - steady.v).max() < 1e-6
    # and the steady curve is a zero of the discretised right-hand side of eq. (9)
    from motionsketch_cli.flow import Discretisation

    disc = Discretisation(compiled, len(t))
    R = disc.rhs(0.0, steady.v[1:-1].ravel())
    assert np.abs(R).max() * disc.h**2 < 1e-12


def test_continuation_reaches_k_where_plain_newton_fails(problems_dir):
    problem = load_problem(problems_dir / "unicycle_parallel_park.yaml")
    compiled = compile_problem(problem)
    t = np.linspace(0, 1, problem.solver.points)
    plain = solve_steady(compiled, compiled.sketch(t))
    assert not plain.converged  # Newton from the sketch at k = 1000 fails
    warm = solve_flow(compiled.with_k(30), problem.solver.replace(s_max=0.1, snapshots=2))
    continued = solve_steady(compiled, warm.path, k_start=30)
    assert continued.converged and continued.k_reached == compiled.k and continued.stages > 1
    flow = solve_flow(compiled, problem.solver.replace(s_max=100, snapshots=2))
    assert np.abs(flow.path - continued.v).max() < 1e-5  # the same curve as the long flow


def test_methods_through_the_pipeline(problems_dir):
    problem = load_problem(problems_dir / "unicycle_parallel_park.yaml")
    compiled = compile_problem(problem)
    flow = solve(problem, compiled=compiled, method="flow")
    steady = solve(problem, compiled=compiled, method="steady")
    assert steady.status == "finished" and steady.steady.converged
    assert steady.flow.s[-1] == problem.solver.warm_s
    assert np.abs(flow.path - steady.path).max() < 1e-2  # flow at s = 20 is nearly settled
    assert steady.controls.errors.final_state_error < 1e-2
