"""The contract of the Model base class (model/base.py), which every implementation passes.

The numeric stages see a robot only through :class:`motionsketch_cli.model.base.Model`; a new
backend is added by passing this test.  Parametrised over the shipped
problems (every metric form: seed, energy, projector, with and without fields and
obstacles).  Each jet's order 1 and 2 are checked against central differences of the
order below; derivative axes left out (inactive states) must really be inactive.
"""

from __future__ import annotations

import numpy as np
import pytest

from motionsketch_cli import load_problem
from motionsketch_cli.model.base import Model, second_by_differences
from motionsketch_cli.spec.obstacles import min_clearance

from ..conftest import PROBLEMS, SHIPPED_FILES, slow_if_costly
from ..helpers import build

NAMES = sorted(p.stem for p in SHIPPED_FILES)
K = 300.0
EPS = 1e-5


@pytest.fixture(scope="module", params=slow_if_costly(NAMES))
def shipped_model(request):
    problem = load_problem(PROBLEMS / f"{request.param}.yaml")
    return problem, build(problem)


@pytest.fixture
def problem(shipped_model):
    return shipped_model[0]


@pytest.fixture
def model(shipped_model):
    return shipped_model[1]


def points(problem, model, M=5, seed=0):
    """M points near the sketch, 1 cm or more outside every obstacle (where a barrier has
    its jet, and not so steep that differences lose it: the noise can carry a robot's tool
    into panda_scene's box, 6 mm from its sketch, or to 1 mm of it)."""
    rng = np.random.default_rng(seed)
    if not problem.obstacles:  # the points every model was held to before scenes
        return problem.sketch(rng.uniform(0.05, 0.95, M)) \
            + 0.03 * rng.standard_normal((M, model.n))
    x = problem.sketch(rng.uniform(0.05, 0.95, 8 * M)) \
        + 0.03 * rng.standard_normal((8 * M, model.n))
    return x[min_clearance(problem.obstacles, x) > 0.01][:M]


def along(f, x, axes):
    """Central differences of f along each state in ``axes``: derivative axis after the
    batch axis, as the protocol lays jets out."""
    out = []
    for i in axes:
        e = np.zeros(x.shape[-1])
        e[i] = EPS
        out.append((f(x + e) - f(x - e)) / (2 * EPS))
    if not out:  # a constant quantity (the double integrator's metric): no axes
        value = f(x)
        return np.zeros((value.shape[0], 0, *value.shape[1:]))
    return np.stack(out, axis=1)


def close(actual, expected, rtol=1e-6):
    assert actual.shape == expected.shape
    if not expected.size:  # no derivative axes: nothing to compare
        return
    scale = max(np.abs(expected).max(), 1e-300)
    assert np.abs(actual - expected).max() <= rtol * scale


def test_it_is_a_model(problem, model):
    assert isinstance(model, Model)
    # exact to order 2 (generated code) or to order 1 with order 2 by the documented
    # differences (Pinocchio); either way every order is checked against differences below
    assert model.max_order >= 1
    assert len(model.state_names) == model.n and len(model.field_names) == model.p
    assert model.m + model.p == model.n or model.p == 0  # square F, or covectors alone


def test_frame_jet(problem, model):
    x = points(problem, model)
    F, dF, ddF = model.frame(x, order=2)
    n, cols = model.n, model.m + model.p
    assert F.shape == (len(x), n, cols) and dF.shape == (len(x), n, n, cols)
    assert ddF.shape == (len(x), n, n, n, cols)
    np.testing.assert_array_equal(model.frame(x)[0], F)
    close(dF, along(lambda y: model.frame(y)[0], x, range(n)))
    close(ddF, along(lambda y: model.frame(y, 1)[1], x, range(n)))


def test_drift_jet(problem, model):
    """f0's jet (issue 12) against differences, its inactive states really inactive; a
    driftless model's drift is zero with no active states."""
    x = points(problem, model, seed=5)
    (f, df, ddf), active = model.drift(x, order=2)
    n, r = model.n, len(active)
    assert f.shape == (len(x), n) and df.shape == (len(x), r, n)
    assert ddf.shape == (len(x), r, r, n)
    if not model.has_drift:
        assert r == 0 and not np.abs(f).any()
        return
    np.testing.assert_allclose(model.drift(x)[0][0], f, rtol=1e-13, atol=1e-13)
    close(df, along(lambda y: model.drift(y)[0][0], x, active))
    close(ddf, along(lambda y: model.drift(y, 1)[0][1], x, active))
    inactive = [i for i in range(n) if i not in set(active)]
    if inactive:
        assert np.abs(along(lambda y: model.drift(y)[0][0], x, inactive)).max() < 1e-8


def test_covector_jet(problem, model):
    x = points(problem, model, seed=1)
    (A, dA, ddA), active = model.covectors(x, order=2)
    assert A.shape == (len(x), model.n, model.m)
    np.testing.assert_allclose(A, model.frame(x)[0][..., : model.m], rtol=1e-14, atol=1e-14)
    close(dA, along(lambda y: model.covectors(y)[0][0], x, active))
    close(ddA, along(lambda y: model.covectors(y, 1)[0][1], x, active))
    inactive = [i for i in range(model.n) if i not in set(active)]
    if inactive:
        assert np.abs(along(lambda y: model.covectors(y)[0][0], x, inactive)).max() < 1e-9


def test_metric_jet(problem, model):
    x = points(problem, model, seed=2)
    (G, dG, ddG), active = model.metric(x, K, order=2)
    n, r = model.n, len(active)
    assert G.shape == (len(x), n, n) and dG.shape == (len(x), r, n, n)
    assert ddG.shape == (len(x), r, r, n, n)
    np.testing.assert_allclose(G, np.swapaxes(G, -1, -2), rtol=0, atol=1e-12 * np.abs(G).max())
    assert np.all(np.linalg.eigvalsh(G) > 0)
    close(dG, along(lambda y: model.metric(y, K)[0][0], x, active))
    close(ddG, along(lambda y: model.metric(y, K, 1)[0][1], x, active))
    inactive = [i for i in range(n) if i not in set(active)]
    if inactive:  # left out because G really does not depend on them
        assert np.abs(along(lambda y: model.metric(y, K)[0][0], x, inactive)).max() < 1e-8
    # k is an argument: G is affine in it
    G1, G2 = model.metric(x, 1.0)[0][0], model.metric(x, 2.0)[0][0]
    np.testing.assert_allclose(G, G1 + (K - 1) * (G2 - G1), rtol=1e-9, atol=1e-9)


def test_barrier_jet(problem, model):
    """The obstacle factor's jet (the optional ``barrier(x)``, over all n states) against
    differences, and the metric it multiplies: G_b = beta G."""
    if not model.has_barrier:
        return
    x = points(problem, model, seed=6)
    b, db, ddb = model.barrier(x)
    n = model.n
    assert b.shape == (len(x),) and db.shape == (len(x), n) and ddb.shape == (len(x), n, n)
    assert np.all(b >= 1) and np.isfinite(ddb).all()
    close(db, along(lambda y: model.barrier(y)[0], x, range(n)))
    close(ddb, along(lambda y: model.barrier(y)[1], x, range(n)))


def test_constraints_and_brackets(problem, model):
    x = points(problem, model, seed=3)
    assert model.q(x).shape == (len(x), model.n_holonomic)
    B = model.brackets(x)
    assert B.shape[:2] == (len(x), model.n) and B.shape[2] == len(model.bracket_depths)
    assert all(0 <= d <= model.lie_depth for d in model.bracket_depths)


def test_the_second_derivative_fallback_matches_the_exact_jet(problem, model):
    x = points(problem, model, seed=4)
    (_, _, ddG), active = model.metric(x, K, order=2)
    filled = second_by_differences(lambda y: model.metric(y, K, 1)[0], x, active)
    close(filled, ddG, rtol=1e-6)


def test_the_contract_catches_a_wrong_jet():
    """A model whose first derivatives are off by 1 % fails the metric check."""
    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    compiled = build(problem)

    class Skewed:
        def __getattr__(self, name):
            return getattr(compiled, name)

        def metric(self, x, k, order=0):
            jet, active = compiled.metric(x, k, order)
            return (jet[0], *(1.01 * d for d in jet[1:])), active

    with pytest.raises(AssertionError):
        test_metric_jet(problem, Skewed())
