"""The numeric metric jet and Levi-Civita connection against finite differences (eq. 8-10).

Every expected value is computed here from its definition: central differences
of G for dG, ddG and Gamma (eq. 10), central differences of Gamma(x)(p, p) for
its Jacobians, and sympy's exact derivatives of the symbolic G for one
cross-check.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from numpy.testing import assert_allclose

from motionsketch_cli import compile_problem, load_problem, problem_from_text
from motionsketch_cli.backends.symbolic import geometry
from motionsketch_cli.model import connection

from .conftest import DRIFTLESS, slow_if_costly
from .helpers import build

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
PROBLEM_FILES = DRIFTLESS  # drift problems: tests/test_drift.py
FORMS = ("seed", "energy")
RTOL = 1e-6
#: The penalty the jets are evaluated at (k is an argument of the model, not its state).
K = 300.0


#: The problems with a square frame F = [F_c F_f], on which the F-based forms (seed,
#: energy) are defined; the projector form has its own tests (test_projector.py).
SQUARE = [p for p in PROBLEM_FILES if load_problem(p).form != "projector"]


@pytest.fixture(scope="module", params=slow_if_costly(SQUARE), ids=lambda p: p.stem)
def case(request):
    problem = load_problem(request.param)
    return problem, build(problem)


@pytest.fixture
def problem(case):
    return case[0]


@pytest.fixture
def compiled(case):
    return case[1]


def _points(problem, compiled, M=6, spread=0.05, seed=0):
    """M random states near the sketch, shape (M, n)."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.05, 0.95, M)
    return problem.sketch(t) + spread * rng.standard_normal((M, compiled.n))


def _fd(f, x, h):
    """Central differences: out[:, m, ...] = d f / d x_m at each row of x (shape (M, n))."""
    n = x.shape[-1]
    cols = []
    for m in range(n):
        e = np.zeros(n)
        e[m] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=1)


def _close(actual, expected, rtol=RTOL):
    # relative to the size of the whole array at each point: entries that cancel to ~0 are
    # compared at the scale of the others
    scale = np.abs(expected).reshape(len(expected), -1).max(axis=1)
    scale = scale.reshape((-1,) + (1,) * (expected.ndim - 1))
    assert np.all(scale > 0)
    assert_allclose(actual / scale, expected / scale, rtol=0, atol=rtol)


def _gamma_eq10(G, dG):
    """Gamma^i_jk = 1/2 g^il (d_k g_lj + d_j g_lk - d_l g_jk), dG[..., m, i, j] = d_m g_ij."""
    Ginv = np.linalg.inv(G)
    first = np.einsum("...klj->...ljk", dG) + np.einsum("...jlk->...ljk", dG) - dG  # [l, j, k]
    return 0.5 * np.einsum("...il,...ljk->...ijk", Ginv, first)


def test_shipped_problems_are_found():
    assert {p.stem for p in PROBLEM_FILES} >= {
        "two_link_benchmark",
        "two_link_vertical",
        "two_link_circular",
    }


@pytest.mark.parametrize("form", FORMS)
def test_christoffel_against_eq10_with_finite_differences(problem, compiled, form):
    c = dataclasses.replace(compiled, form=form)
    x = _points(problem, c)
    Gamma = c.christoffel(x, K)
    assert Gamma.shape == (len(x), c.n, c.n, c.n)
    expected = _gamma_eq10(c.G(x, K), _fd(lambda y: c.G(y, K), x, 1e-5))
    _close(Gamma, expected)
    # the Levi-Civita connection is torsion free
    assert_allclose(Gamma, np.swapaxes(Gamma, -1, -2), rtol=0, atol=1e-12 * np.abs(Gamma).max())


@pytest.mark.parametrize("form", FORMS)
def test_metric_jet_against_finite_differences(problem, compiled, form):
    c = dataclasses.replace(compiled, form=form)
    x = _points(problem, c, seed=1)
    G, dG, ddG = c.full_metric(x, K, order=2)
    n, M = c.n, len(x)
    assert G.shape == (M, n, n)
    assert dG.shape == (M, n, n, n)
    assert ddG.shape == (M, n, n, n, n)
    assert_allclose(G, np.swapaxes(G, -1, -2), rtol=0, atol=1e-12 * np.abs(G).max())
    # positive definite (eq. 8 with k > 0 and F invertible)
    assert np.all(np.linalg.eigvalsh(G) > 0)
    _close(dG, _fd(lambda y: c.G(y, K), x, 1e-5))
    _close(ddG, _fd(lambda y: c.full_metric(y, K, order=1)[1], x, 1e-5))
    # the lower orders agree with the order-2 call, and ddG is symmetric in its two
    # derivative indices
    assert_allclose(c.full_metric(x, K, order=1)[1], dG, rtol=1e-12, atol=1e-12 * np.abs(dG).max())
    assert_allclose(c.G(x, K), G, rtol=1e-13, atol=0)
    assert_allclose(ddG, np.swapaxes(ddG, 1, 2), rtol=0, atol=1e-10 * np.abs(ddG).max())


@pytest.mark.parametrize("form", FORMS)
def test_connection_metric_jet_against_finite_differences(problem, compiled, form):
    # connection.metric_jet itself, from the generated jet of F (compiled.metric may take
    # another route for the seed form: G = k F_c F_c^T + F_f F_f^T generated symbolically)
    fn = compiled.functions
    x = _points(problem, compiled, seed=5)

    def jet(y, order):
        parts = (fn["F"], fn["jet1"], fn["jet2"])[order](y)
        parts = (parts,) if order == 0 else parts
        return connection.metric_jet(*parts, k=K, m=compiled.m, form=form)

    G, dG, ddG = jet(x, 2)
    _close(dG, _fd(lambda y: jet(y, 0)[0], x, 1e-5))
    _close(ddG, _fd(lambda y: jet(y, 1)[1], x, 1e-5))
    assert_allclose(jet(x, 0)[0], G, rtol=1e-13, atol=0)
    assert_allclose(jet(x, 1)[1], dG, rtol=1e-13, atol=0)
    # and compiled.metric (with its obstacle barrier, if any) is the same jet
    c = dataclasses.replace(compiled, form=form)
    ours = c.full_metric(x, K, order=2)
    if c.has_barrier:
        ref = connection.conformal((G, dG, ddG), fn["barrier"](x))
    else:
        ref = (G, dG, ddG)
    for a, b in zip(ours, ref, strict=True):
        _close(a, b, rtol=1e-10)


@pytest.mark.parametrize("form", FORMS)
def test_metric_jet_closed_form(problem, compiled, form):
    # G = F D F^T (eq. 8) or F^-T D F^-1 from F itself, D = diag(k..k, 1..1)
    c = dataclasses.replace(compiled, form=form)
    x = _points(problem, c, seed=2)
    F = c.F(x)
    D = np.diag([K] * c.m + [1.0] * c.p)
    if form == "seed":
        expected = F @ D @ np.swapaxes(F, -1, -2)
    else:
        H = np.linalg.inv(F)
        expected = np.swapaxes(H, -1, -2) @ D @ H
    if c.has_barrier:
        # obstacles: the conformal factor beta(x) of the barrier metric beta G
        expected = c.functions["barrier"](x)[0][..., None, None] * expected
    _close(c.G(x, K), expected, rtol=1e-12)


@pytest.mark.parametrize("form", FORMS)
def test_acceleration_jacobians_against_finite_differences(problem, compiled, form):
    # the flow's Jacobians of A = Gamma(x)(p, p) = G^-1 b come from the covariant form
    # G a + b evaluated at a = -A (lagrangian.covariant_jacobians), times G^-1
    from motionsketch_cli.lagrangian import covariant_jacobians

    c = dataclasses.replace(compiled, form=form)
    x = _points(problem, c, seed=3)
    p = np.random.default_rng(4).standard_normal(x.shape)
    (G, dG, ddG), active = c.metric(x, K, order=2)
    A = c.acceleration(x, p, K)
    R, Rx, Rp = covariant_jacobians(G, dG, ddG, p, -A, active)
    Ginv = np.linalg.inv(G)
    Ax, Ap = Ginv @ Rx, Ginv @ Rp
    assert np.abs(R).max() <= 1e-9 * np.abs(G).max() * np.abs(A).max()  # G (-A) + b = 0
    # A is the contraction of eq. (10) with p twice
    gamma = _gamma_eq10(G, _fd(lambda y: c.G(y, K), x, 1e-5))
    _close(A, np.einsum("...ijk,...j,...k->...i", gamma, p, p))
    # Ax[..., l, m] = dA_l / dx_m; _fd puts the derivative index first, hence the swap
    Ax_fd = np.swapaxes(_fd(lambda y: c.acceleration(y, p, K), x, 1e-5), 1, 2)
    Ap_fd = np.swapaxes(_fd(lambda q: c.acceleration(x, q, K), p, 1e-5), 1, 2)
    _close(Ax, Ax_fd)
    _close(Ap, Ap_fd)
    # A is a quadratic form in p: dA/dp p = 2 A
    assert_allclose(np.einsum("...lm,...m->...l", Ap, p), 2 * A, rtol=1e-9, atol=1e-12)


def test_rank_measure_closed_form():
    # |det F| / prod |F_i| for a rotation scaled per column is 1; for two columns at angle a
    # it is |sin a|; for a zero column it is 0
    a = 0.3
    F = np.array(
        [
            [[2.0, 0.0], [0.0, 5.0]],
            [[1.0, np.cos(a)], [0.0, np.sin(a)]],
            [[1.0, 0.0], [0.0, 0.0]],
        ]
    )
    assert_allclose(connection.rank_measure(F), [1.0, np.sin(a), 0.0], rtol=1e-14, atol=0)


def test_christoffel_matches_symbolic_derivatives_on_benchmark():
    # eq. (10) evaluated from sympy's exact derivatives of the symbolic G (eq. 17) at one
    # point, against the numeric jet.  (geometry.christoffel_symbols itself simplifies every
    # entry and takes many minutes on this trigonometric 4x4 metric; it is cross-checked on a
    # polynomial 4-state problem below.)
    problem = load_problem(PROBLEMS / "two_link_benchmark.yaml")
    c = compile_problem(problem)
    geo = geometry.build_geometry(problem.system, problem)
    G = geo.metric(problem.k)
    x0 = np.array([0.6, 0.5, 1.4, -0.5])
    at = dict(zip(geo.x, x0, strict=True))
    G0 = np.array(G.subs(at).evalf(), dtype=float)
    dG0 = np.array([np.array(G.diff(v).subs(at).evalf(), dtype=float) for v in geo.x])
    expected = _gamma_eq10(G0, dG0)
    _close(c.christoffel(x0[None], problem.k)[0][None], expected[None], rtol=1e-10)


HEISENBERG = """
name: heisenberg4
description: a polynomial 4-state problem, cheap enough for symbolic Christoffel symbols
state: [x, y, z, w]
constraints:
  nonholonomic:
    - [-y, x, 1, 0]
vector_fields:
  f1: [1, 0, y, 0]
  f2: [0, 1, -x, 0]
  f3: [0, 0, 0, 1]
metric: {k: 300}
start: [0, 0, 0, 0]
goal: [1, 1, 1, 1]
"""


def test_christoffel_matches_geometry_christoffel_symbols():
    problem = problem_from_text(HEISENBERG)
    c = compile_problem(problem)
    geo = geometry.build_geometry(problem.system, problem)
    Gamma = geometry.christoffel_symbols(geo.metric(problem.k), geo.x)
    x0 = np.array([0.3, -0.7, 0.2, 0.9])
    at = dict(zip(geo.x, x0, strict=True))
    expected = np.array(
        [
            [[float(sp.N(Gamma[i][j][k].subs(at))) for k in range(4)] for j in range(4)]
            for i in range(4)
        ]
    )
    assert np.abs(expected).max() > 1e-3  # a curved metric, not a trivial comparison
    _close(c.christoffel(x0[None], problem.k), expected[None], rtol=1e-10)


@pytest.mark.parametrize("name", ["two_link_circular", "brockett"])
def test_a_large_generated_metric_is_evaluated_numerically_on_few_points(name):
    # on the Chebyshev default's few nodes a generated metric jet of hundreds of statements
    # costs more than the numeric products of the frame's jet: the same numbers either way
    from motionsketch_cli.backends.symbolic.generated import (
        GENERATED_METRIC_MAX,
        NUMERIC_METRIC_POINTS,
    )

    problem = load_problem(PROBLEMS / f"{name}.yaml")
    model = build(problem)
    assert model.metric_statements > GENERATED_METRIC_MAX
    x = problem.sketch(np.linspace(0.05, 0.95, 14))
    (G, dG, ddG), active = model.metric(x, K, order=2)
    assert len(x) <= NUMERIC_METRIC_POINTS and list(active) == list(range(model.n))
    gen = model.functions["metric2"](x, K)
    act = np.asarray(model.functions["active"](), dtype=int)
    assert_allclose(G, gen[0], rtol=1e-12, atol=1e-12 * np.abs(gen[0]).max())
    assert_allclose(dG[:, act], gen[1], rtol=1e-11, atol=1e-11 * np.abs(gen[1]).max())
    assert_allclose(ddG[:, act[:, None], act], gen[2], rtol=1e-10,
                    atol=1e-10 * np.abs(gen[2]).max())
    others = np.setdiff1d(np.arange(model.n), act)  # G does not depend on the others
    assert np.abs(dG[:, others]).max(initial=0.0) <= 1e-12 * np.abs(dG).max()
    # and on many points the generated code itself
    many = problem.sketch(np.linspace(0.0, 1.0, NUMERIC_METRIC_POINTS + 1))
    assert list(model.metric(many, K, order=2)[1]) == list(act)
