"""Chebyshev collocation (issue 10): the operators, the dense Jacobian, spectral convergence,
agreement with the differences, and the adaptive choice of nodes.

Expected values: exact derivatives and integrals of polynomials and of exp-sin; finite
differences of the residual; the second-order convergence of the differences onto the
Chebyshev plan (h^2: a factor 4 per halving of h); the landed error falling
geometrically with the nodes.
"""

from __future__ import annotations

import functools

import h5py
import numpy as np
import pytest

from motionsketch_cli import load_problem, problem_from_text, solve, write_result
from motionsketch_cli.discretise import chebyshev
from motionsketch_cli.discretise.chebyshev import ChebyshevGrid
from motionsketch_cli.discretise.residual import CovariantSystem
from motionsketch_cli.lagrangian import lagrangian_for
from motionsketch_cli.spec.settings import native_options
from motionsketch_cli.status import Status
from motionsketch_cli.systems import ControlSystem

from .conftest import DRIFTLESS, PROBLEMS
from .helpers import build, fd_jacobian, perturbed

NAMES = [p.stem for p in DRIFTLESS]  # drift problems: tests/test_drift.py


# ------------------------------------------------------------------- the operators


@pytest.mark.parametrize("M", [4, 7, 12, 20])
def test_the_operators_are_exact_on_polynomials_of_degree_m_minus_1(M):
    t = chebyshev.nodes(M)
    assert t[0] == 0 and t[-1] == 1 and np.all(np.diff(t) > 0)
    coef = np.random.default_rng(M).normal(size=M)
    p = np.polynomial.Polynomial(coef)
    D, D2 = chebyshev.differentiation(M)
    scale = np.abs(p(t)).max() + 1
    np.testing.assert_allclose(D @ p(t), p.deriv()(t), atol=1e-10 * scale * M**2)
    np.testing.assert_allclose(D2 @ p(t), p.deriv(2)(t), atol=1e-9 * scale * M**4)
    P = p.integ()
    np.testing.assert_allclose(chebyshev.integration(M) @ p(t), P(t) - P(0), atol=1e-13 * scale)
    s = np.linspace(0, 1, 13)
    np.testing.assert_allclose(chebyshev.interpolation(M, s) @ p(t), p(s), atol=1e-12 * scale)
    np.testing.assert_allclose(chebyshev.interpolation(M, s, derivative=True) @ p(t),
                               p.deriv()(s), atol=1e-10 * scale * M**2)
    # the coefficients give the values back
    a = chebyshev.coefficients(p(t))
    np.testing.assert_allclose(np.polynomial.chebyshev.chebval(1 - 2 * t, a), p(t),
                               atol=1e-12 * scale)


def test_the_polynomial_at_a_float_equals_the_interpolation_matrix():
    M = 13
    t = chebyshev.nodes(M)
    values = np.column_stack([np.exp(t), np.sin(5 * t), t**3])
    poly = chebyshev.Polynomial(values)
    s = np.concatenate([np.linspace(0, 1, 37), t, t[1:-1] + 1e-13])
    rows = np.array([poly(float(x)) for x in s])  # the scalar path, node hits included
    np.testing.assert_allclose(rows, chebyshev.interpolation(M, s) @ values, atol=1e-12)
    np.testing.assert_allclose(poly(s), chebyshev.interpolation(M, s) @ values, atol=1e-14)
    # the scalar path sums the Chebyshev series: on a node, the value to rounding
    assert poly(0.0).shape == (3,)
    np.testing.assert_allclose(poly(float(t[4])), values[4], rtol=0, atol=1e-14)
    np.testing.assert_allclose(poly.derivative()(s),
                               chebyshev.interpolation(M, s, derivative=True) @ values,
                               atol=1e-10)


def test_a_resolved_polynomial_equals_its_function_or_is_refused():
    def f(t):
        return np.column_stack([1 / (1 + 4 * t**2), np.exp(np.sin(3 * t))])

    poly = chebyshev.resolved_polynomial(f)
    s = np.linspace(0, 1, 101)
    assert poly is not None and np.abs(poly(s) - f(s)).max() < 1e-13
    assert chebyshev.resolved_polynomial(lambda t: np.abs(t - 0.4)) is None  # not smooth
    assert chebyshev.resolved_polynomial(lambda t: np.where(t == 0, np.nan, t)) is None


def test_differentiation_converges_spectrally():
    f = lambda t: np.exp(t) * np.sin(3 * t)  # noqa: E731
    df = lambda t: np.exp(t) * (np.sin(3 * t) + 3 * np.cos(3 * t))  # noqa: E731
    errors = []
    for M in (6, 9, 12, 15):
        t = chebyshev.nodes(M)
        errors.append(np.abs(chebyshev.differentiation(M)[0] @ f(t) - df(t)).max())
    # geometric: each 3 more nodes gain more than two digits
    assert all(b < 1e-2 * a for a, b in zip(errors, errors[1:], strict=False)), errors


def test_the_tail_measures_resolution():
    smooth = np.sin(np.pi * chebyshev.nodes(16))[:, None]
    rough = np.abs(chebyshev.nodes(16) - 0.5)[:, None]
    assert chebyshev.tail(smooth) < 1e-9 < 1e-3 < chebyshev.tail(rough)


# ------------------------------------------------------------ the dense Jacobian


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_the_chebyshev_jacobian_against_finite_differences(name):
    problem = load_problem(PROBLEMS / f"{name}.yaml")
    model = build(problem)
    M, shift = 9, 2.0
    grid = ChebyshevGrid(M, problem.start, problem.goal, native_options())
    system = CovariantSystem(grid, lagrangian_for(model, problem.horizon))
    v = problem.sketch(grid.t)
    rng = np.random.default_rng(3)
    y = perturbed(problem, v[1:-1], 0.02 * rng.standard_normal(v[1:-1].shape)).ravel()
    R, lu = system.linearise(y, problem.k, shift=shift)
    J = fd_jacobian(lambda z: system.residual(z, problem.k), y)
    n = model.n
    G = model.G(y.reshape(M - 2, n), problem.k)
    for i in range(M - 2):
        J[i * n:(i + 1) * n, i * n:(i + 1) * n] -= shift * G[i]
    exact = np.linalg.solve(J, R)
    assert np.abs(lu.solve(R) - exact).max() <= 1e-6 * np.abs(exact).max()


# ----------------------------------------------------------- spectral convergence


def test_the_landed_error_falls_geometrically_with_the_nodes():
    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    model = build(problem)
    sizes = (8, 10, 12, 14)
    errors = [solve(problem, model=model, method="steady", nodes=M)
              .corrected.errors.final_state_error for M in sizes]
    slope = np.polyfit(sizes, np.log10(errors), 1)[0]  # log error linear in M: geometric
    assert slope < -0.4, (errors, slope)  # measured -0.5: half a digit per node
    assert errors[-1] < 1e-8


class _Counted(ControlSystem):
    """A control system that records which of its evaluations a landing asks for."""

    def __init__(self, system):
        self.system, self.calls = system, []
        self.names, self.n, self.p = system.names, system.n, system.p

    def controls(self, x, v_t):
        return self.system.controls(x, v_t)

    def velocity(self, x, u):
        self.calls.append("velocity")
        return self.system.velocity(x, u)

    def linearised(self, x, u):
        self.calls.append("linearised")
        return self.system.linearised(x, u)


@functools.cache
def _plan_on(name: str, nodes: int):
    """The problem, its model and its Chebyshev plan on ``nodes`` nodes (solved once)."""
    problem = load_problem(PROBLEMS / f"{name}.yaml")
    model = build(problem)
    return problem, model, solve(problem, model=model, method="steady", nodes=nodes).spectral


def _counted_landing(name: str, nodes: int):
    from motionsketch_cli.controls.landing_nodes import land_on_nodes
    from motionsketch_cli.systems import control_system

    problem, model, plan = _plan_on(name, nodes)
    counted = _Counted(control_system(model, problem.horizon))
    u = counted.controls(plan.v, plan.velocity.values)
    landed = land_on_nodes(counted, plan.M, u, start=plan.v[0], goal=plan.v[-1], v=plan.v)
    return landed, counted.calls


def test_the_landing_linearises_once_then_takes_chord_steps():
    """The unicycle's landing: one linearisation, then chord steps on its factors, each
    dividing the residual by CHORD_GAIN or more and costing f alone (as does the check of
    the last iterate), down to 1e-12."""
    from motionsketch_cli.controls.landing_nodes import CHORD_GAIN

    landed, calls = _counted_landing("unicycle_parallel_park", 24)
    steps = landed.iterations
    assert landed.converged and steps >= 3  # the unicycle's landing takes steps
    assert calls == ["linearised"] + ["velocity"] * steps
    gains = np.array(landed.misses[1:-1]) / np.array(landed.misses[2:])
    assert (gains >= CHORD_GAIN).all()
    assert landed.misses[-1] < 1e-12


def test_full_landing_steps_after_a_poor_gain_and_where_the_gramian_drops_normals(
        monkeypatch):
    """Brockett with CHORD_GAIN raised above its chord steps' gains: every step after a poor
    gain linearises again; two_link_vertical (holonomic: its Gramian drops the constraints'
    normals) takes full steps only."""
    from motionsketch_cli.controls import landing_nodes

    landed, calls = _counted_landing("brockett", 16)
    gains = np.array(landed.misses[:-1]) / np.array(landed.misses[1:])
    assert calls.count("linearised") == 1 and len(gains) >= 2
    monkeypatch.setattr(landing_nodes, "CHORD_GAIN", float(gains[1:].min()) * 2)
    again, calls = _counted_landing("brockett", 16)
    assert calls.count("linearised") > 1 and again.converged
    landed, calls = _counted_landing("two_link_vertical", 16)
    assert landed.converged and calls == ["linearised"] + ["velocity", "linearised"] * (
        landed.iterations - 1) + ["velocity"]


def test_the_differences_converge_onto_the_chebyshev_plan():
    """Second order: the differences' pure final-state error and plan approach the
    Chebyshev plan's by a factor 4 per halving of h (measured 3.9-4.1)."""
    problem = load_problem(PROBLEMS / "unicycle_parallel_park.yaml")
    model = build(problem)
    cheb = solve(problem, model=model, method="steady", nodes=32)
    gaps = []
    for N in (250, 500, 1000):
        d = solve(problem, model=model, method="steady", discretisation="differences",
                  points=N)
        plan = chebyshev.interpolation(cheb.spectral.M, d.flow.t) @ cheb.spectral.v
        gaps.append((abs(d.controls.errors.final_state_error
                         - cheb.controls.errors.final_state_error),
                     np.abs(d.path - plan).max()))
    for (e1, p1), (e2, p2) in zip(gaps, gaps[1:], strict=False):
        assert 3.0 < e1 / e2 < 5.0 and 3.0 < p1 / p2 < 5.0, gaps


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_both_discretisations_agree_on_every_shipped_problem(name, shipped):
    cheb = shipped(name, method="steady")
    diff = shipped(name, method="steady", discretisation="differences")
    assert cheb.status == diff.status == Status.FINISHED
    assert cheb.corrected.errors.final_state_error <= 1e-8
    # the pure final-state error is a property of the plan: within the differences'
    # discretisation error on the file's points -- a few per cent of it where the O(1/k)
    # error dominates, else (the Panda at k = 1e4: 1.5e-6) the differences' own error,
    # estimated from the same solve on twice the points (second order: 4/3 of the change)
    finer = shipped(name, method="steady", discretisation="differences",
                    points=2 * diff.flow.t.size - 1)
    pure_c = cheb.controls.errors.final_state_error
    pure_d = diff.controls.errors.final_state_error
    own = 4 / 3 * abs(finer.controls.errors.final_state_error - pure_d)
    assert abs(pure_c - pure_d) <= 0.1 * pure_d + 2 * own, (pure_c, pure_d, own)
    energy_c, energy_d = cheb.controls.errors.energy, diff.controls.errors.energy
    assert abs(energy_c - energy_d) <= 0.02 * energy_d, (energy_c, energy_d)


# ------------------------------------------------------------ the adaptive nodes


def test_the_adaptive_nodes_refuse_to_stop_on_an_under_resolved_plan(monkeypatch):
    import motionsketch_cli.solvers.adaptive as refinement

    problem = load_problem(PROBLEMS / "unicycle_parallel_park.yaml")
    model = build(problem)
    # 16 nodes converge, but to a plan whose tail is 5e-4: the adaptive solve goes on
    fixed = solve(problem, model=model, method="steady", nodes=16)
    assert fixed.steady.converged and fixed.spectral.tail > refinement.TAIL_TOL
    assert "under-resolved on 16 nodes" in fixed.message
    adaptive = solve(problem, model=model, method="steady")
    assert adaptive.spectral.tried[0] == 16 and adaptive.spectral.M > 16
    assert adaptive.spectral.resolved and adaptive.status == Status.FINISHED
    assert adaptive.corrected.errors.final_state_error < 1e-9
    # and where the cap comes first, the status says so
    monkeypatch.setattr(refinement, "NODES_CAP", 20)
    capped = solve(problem, model=model, method="steady")
    assert capped.spectral.M == 20 and not capped.spectral.resolved
    assert capped.status == Status.UNDER_RESOLVED and "at most 20 nodes" in capped.message


def test_chord_steps_reach_the_same_plan_with_fewer_factorisations(monkeypatch):
    """Newton keeps the dense factors once it converges fast (``reuse``): the same
    root to the stopping tolerance, fewer linearisations."""
    import motionsketch_cli.solvers.newton as newton
    import motionsketch_cli.solvers.steady as steady

    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    model = build(problem)
    grid = ChebyshevGrid(16, problem.start, problem.goal, native_options())
    system = CovariantSystem(grid, lagrangian_for(model))
    # the default warm-up at k = 30, then Newton at k = 300 from there: measured 5 and 3
    y0 = steady.pseudo_transient(system, problem.sketch(grid.t)[1:-1].ravel(), 30.0,
                                 s_end=0.1)[0]
    counts = {}
    original = CovariantSystem.linearise

    def counted(self, *args, **kwargs):
        counts[key] = counts.get(key, 0) + 1
        return original(self, *args, **kwargs)

    monkeypatch.setattr(CovariantSystem, "linearise", counted)
    roots = {}
    for key in (False, True):
        result = newton.newton(system, y0.copy(), problem.k, reuse=key)
        assert result.converged, key
        roots[key] = result.y
    assert np.abs(roots[True] - roots[False]).max() <= 1e-9 * (1 + np.abs(roots[False]).max())
    assert counts[True] < counts[False], counts


def test_a_start_in_the_quadratic_region_takes_chord_steps_from_the_first(monkeypatch):
    """A first Newton step below CHORD_FIRST (a stage started from a good predictor): one
    factorisation, then residuals; the same root as full Newton steps (CHORD_FIRST 0)."""
    import motionsketch_cli.solvers.newton as newton

    problem = load_problem(PROBLEMS / "three_link_rail.yaml")
    model = build(problem)
    plan = solve(problem, model=model, method="steady", nodes=16).spectral
    grid = ChebyshevGrid(16, problem.start, problem.goal, native_options())
    system = CovariantSystem(grid, lagrangian_for(model))
    rng = np.random.default_rng(3)
    near = plan.v[1:-1].ravel() * (1 + 2e-6 * rng.standard_normal(plan.v[1:-1].size))
    calls = []
    linearise, residual = CovariantSystem.linearise, CovariantSystem.residual
    monkeypatch.setattr(CovariantSystem, "linearise",
                        lambda self, *a, **kw: calls.append("J") or linearise(self, *a, **kw))
    monkeypatch.setattr(CovariantSystem, "residual",
                        lambda self, *a, **kw: calls.append("R") or residual(self, *a, **kw))
    roots, used, chord = {}, {}, newton.CHORD_FIRST
    for first in (chord, 0.0):
        monkeypatch.setattr(newton, "CHORD_FIRST", first)
        calls.clear()
        result = newton.newton(system, near.copy(), problem.k, reuse=True)
        assert result.converged and 0 < result.first_step <= 1e-4, first
        roots[first], used[first] = result.y, list(calls)
    assert used[chord][:2] == ["J", "R"] and used[chord].count("J") == 1, used
    assert used[0.0][:2] == ["J", "J"], used  # the control: a full step first
    assert np.abs(roots[chord] - roots[0.0]).max() <= 1e-10


def test_the_gramian_solve_is_lstsq_with_its_rcond():
    from motionsketch_cli.controls.landing import GRAMIAN_RCOND, gramian_solve

    rng = np.random.default_rng(5)
    A = rng.standard_normal((4, 3))
    for gramian in (A.T @ A, np.diag([2.0, 1.0, 1e-14]) + 0.0):  # regular, one normal lost
        r = rng.standard_normal(3)
        np.testing.assert_allclose(gramian_solve(gramian, r),
                                   np.linalg.lstsq(gramian, r, rcond=GRAMIAN_RCOND)[0],
                                   atol=1e-12)


@pytest.mark.slow
def test_an_under_resolved_continuation_is_abandoned_early_for_the_same_plan(monkeypatch):
    """The unicycle's warm-up curve on 16 nodes has a tail of 7e-3: no Newton stage there,
    8 more nodes from that curve -- the same plan as a solve on those nodes from the start.
    The car's continuation on 24 nodes has a tail over the margin at the warm-up's k = 30:
    it stops there and goes on on more nodes from that curve."""
    import motionsketch_cli.solvers.adaptive as adaptive

    runs = []
    original = adaptive.solve_steady

    def recorded(*args, **kwargs):
        result = original(*args, **kwargs)
        runs.append(result)
        return result

    monkeypatch.setattr(adaptive, "solve_steady", recorded)
    problem = load_problem(PROBLEMS / "unicycle_parallel_park.yaml")
    model = build(problem)
    adaptive = solve(problem, model=model, method="steady")
    assert runs[0].abandoned and runs[0].k_reached == 0.0 and len(runs[0].v) == 16
    assert runs[0].iterations == 0 and "abandoned after the warm-up" in runs[0].message
    assert adaptive.status == Status.FINISHED and adaptive.spectral.tried == (16, 24)
    fixed = solve(problem, model=model, method="steady", nodes=24)
    np.testing.assert_allclose(adaptive.spectral.v, fixed.spectral.v, atol=1e-9)
    runs.clear()
    car = solve(load_problem(PROBLEMS / "car_parking.yaml"), method="steady")
    at_24 = runs[car.spectral.tried.index(24)]
    assert at_24.abandoned and at_24.k_reached == 30.0 and at_24.iterations > 0
    assert "abandoned at k = 30" in at_24.message and car.status == Status.FINISHED


def test_newton_stops_at_the_rounding_floor_on_many_nodes():
    problem = load_problem(PROBLEMS / "unicycle_parallel_park.yaml")
    s = solve(problem, method="steady", nodes=48)
    assert s.status == Status.FINISHED and s.steady.converged
    assert s.corrected.errors.final_state_error < 1e-10


def test_the_result_file_keeps_the_nodes(shipped, tmp_path):
    s = shipped("two_link_vertical", method="steady")
    out = write_result(tmp_path / "r.h5", s)
    with h5py.File(out) as f:
        M = f["solver/nodes"][()]
        assert f["solver/discretisation"][()].decode() == "chebyshev"
        assert f["nodes/t"].shape == (M,) and f["nodes/v"].shape == (M, 4)
        np.testing.assert_allclose(f["nodes/t"][()], chebyshev.nodes(M))
        # the stored plan on the points is the polynomial through the nodes
        t, v = f["t"][()], f["nodes/v"][()]
        np.testing.assert_allclose(chebyshev.interpolation(M, t) @ v, f["path"][()],
                                   atol=1e-12)
        coef = f["nodes/coefficients"][()]
        np.testing.assert_allclose(chebyshev.coefficients(v), coef, atol=1e-14)
        assert f["nodes/u_corrected"].shape == (M, 1)  # the vertical arm's one field


# ------------------------------------------------------------------- large k


@pytest.mark.parametrize("name, k_max", [("two_link_vertical", 1e5), ("brockett", 1e5),
                                         ("unicycle_parallel_park", 3e4)])
def test_chebyshev_reaches_large_k_with_the_pure_error_falling_like_one_over_k(name, k_max):
    """Where differences on 250 points stall (the unicycle at k = 1.8e4, Brockett short of
    1e5) or drift (the arm's k * error 0.75 -> 1.45 at 1e5), the Chebyshev plan converges
    and k * (pure final-state error) stays put: the O(1/k) inadmissibility of the GHF."""
    problem = load_problem(PROBLEMS / f"{name}.yaml")
    model = build(problem)
    scaled = []
    for k in (1e3, k_max):
        s = solve(problem, model=model, method="steady", k=k)
        assert s.status == Status.FINISHED and s.steady.k_reached == k, s.message
        assert s.corrected.errors.final_state_error < 1e-8
        scaled.append(k * s.controls.errors.final_state_error)
    assert scaled[1] == pytest.approx(scaled[0], rel=0.02), scaled  # measured within 0.4%


@pytest.mark.slow
@pytest.mark.parametrize(("name", "form", "stalls"), [
    ("two_link_vertical", "seed", True), ("two_link_vertical", "projector", True),
    ("three_link_rail", "projector", False), ("two_link_benchmark", "seed", False)])
def test_a_landing_stalled_on_the_constraints_normals_stops_before_its_step(name, form,
                                                                           stalls,
                                                                           monkeypatch):
    """The collocated flow drifts off the holonomic constraints by its discretisation
    error, which no step corrects: where the miss lies along the normals the last Gramian
    dropped, the landing stops without the step the stall test needed (the same landed
    controls, one linearisation fewer); where it lies along the constraints (the rail and
    the benchmark arm: curvature of the last step, not drift) the step is still taken.
    Full steps only (CHORD_GAIN infinite): a chord step leaves defects, so that the miss is
    not the end point's alone and the test does not apply after one."""
    import yaml

    from motionsketch_cli.controls import landing_nodes

    monkeypatch.setattr(landing_nodes, "CHORD_GAIN", np.inf)

    data = yaml.safe_load((PROBLEMS / f"{name}.yaml").read_text())
    data.setdefault("metric", {})["form"] = form
    problem = problem_from_text(yaml.safe_dump(data, sort_keys=False), f"{name}.yaml")
    model = build(problem)
    quick = solve(problem, model=model, method="steady", points=100)
    monkeypatch.setattr(landing_nodes, "_unreachable", lambda *args: False)
    full = solve(problem, model=model, method="steady", points=100)
    assert quick.correction.converged and full.correction.converged
    np.testing.assert_array_equal(quick.correction.u, full.correction.u)
    assert len(quick.correction.misses) == len(full.correction.misses) - stalls
    if stalls:  # the step it saved did not halve the miss
        assert full.correction.misses[-1] > 0.5 * full.correction.misses[-2]


@pytest.mark.slow
def test_an_adaptive_solve_leaves_nodes_its_warm_up_already_under_resolves(monkeypatch):
    """The car's warm-up on 16 nodes ends at a tail of 3e-2: no Newton stage there (it failed
    after 10 iterations), the next 8 nodes at once (as after that failure); the same plan
    as the solve that tries them (both end on 64 nodes), fewer iterations.  The circular
    arm's warm-up tail, 5e-4, is under the margin: it converges on its 16 nodes."""
    from motionsketch_cli.solvers import adaptive

    problem = load_problem(PROBLEMS / "car_parking.yaml")
    model = build(problem)
    quick = solve(problem, model=model, method="steady", points=100)
    monkeypatch.setattr(adaptive, "WARM_ABANDON", np.inf)
    full = solve(problem, model=model, method="steady", points=100)
    monkeypatch.undo()
    assert quick.status == full.status == Status.FINISHED
    assert quick.spectral.tried[0] == full.spectral.tried[0] == 16
    assert quick.spectral.tried == full.spectral.tried and quick.spectral.M == 64
    assert quick.steady.iterations < full.steady.iterations
    np.testing.assert_allclose(quick.spectral.v, full.spectral.v, atol=1e-8)
    circular = solve(load_problem(PROBLEMS / "two_link_circular.yaml"), method="steady")
    assert circular.spectral.tried == (16,)


def test_the_refinements_line_fit_is_polyfits_and_the_resampling_the_interpolation():
    """next_nodes' closed-form line through the coefficients' log decay is np.polyfit's
    degree-1 fit; the cached prolongation is the barycentric interpolation to the finer
    nodes (and read-only, being shared)."""
    from motionsketch_cli.solvers.adaptive import _line

    rng = np.random.default_rng(5)
    for M in (8, 16, 24, 40):
        j = np.arange(2, M, dtype=float)
        y = -rng.uniform(0.05, 1.0) * j + rng.normal(size=j.size)
        np.testing.assert_allclose(_line(j, y), np.polyfit(j, y, 1), rtol=1e-12, atol=1e-12)
    L = chebyshev.resampling(16, 24)
    np.testing.assert_array_equal(L, chebyshev.interpolation(16, chebyshev.nodes(24)))
    assert not L.flags.writeable
