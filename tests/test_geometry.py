"""Symbolic checks of :mod:`motionsketch_cli.backends.symbolic.geometry` against closed forms.

The expected objects are typed in from the seed (eq. 16, 17) or come from
sympy's own differential geometry (``sympy.diffgeom``), never from running the
package.
"""

from pathlib import Path

import pytest
import sympy as sp
from sympy.diffgeom import CoordSystem, Manifold, Patch, TensorProduct, metric_to_Christoffel_2nd

from motionsketch_cli import load_problem
from motionsketch_cli.backends.symbolic import geometry

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


def _zero(M: sp.Matrix) -> bool:
    return sp.simplify(M) == sp.zeros(*M.shape)


def _benchmark():
    problem = load_problem(PROBLEMS / "two_link_benchmark.yaml")
    return problem, geometry.build_geometry(problem.system, problem)


def test_benchmark_fields_are_orthogonal():
    # eq. (7): F_f^T F_c = 0 identically, not only on the sketch
    _, geo = _benchmark()
    assert geo.Fc.shape == (4, 2)
    assert geo.Ff.shape == (4, 2)
    assert _zero(geo.Ff.T * geo.Fc)


def test_benchmark_fields_match_seed_eq16():
    # The seed's state order is (x, y, th1, th2), the package's too.  The seed's F_c in (16)
    # is minus the gradient of q1, q2 (14); F_f is the same.
    problem, geo = _benchmark()
    assert tuple(s.name for s in geo.x) == ("x", "y", "th1", "th2")
    _, _, th1, th2 = geo.x
    Fc16 = sp.Matrix(
        [
            [1, 0],
            [0, 1],
            [sp.sin(th1), -sp.cos(th1)],
            [sp.sin(th2), -sp.cos(th2)],
        ]
    )
    Ff16 = sp.Matrix(
        [
            [-sp.sin(th1), -sp.sin(th2)],
            [sp.cos(th1), sp.cos(th2)],
            [1, 0],
            [0, 1],
        ]
    )
    assert _zero(geo.Fc + Fc16)
    assert _zero(geo.Ff - Ff16)
    assert not geo.Ff_given


@pytest.mark.slow
def test_benchmark_metric_matches_seed_eq17():
    _, geo = _benchmark()
    _, _, th1, th2 = geo.x
    k = sp.Symbol("k", positive=True)
    s1, s2, c1, c2 = sp.sin(th1), sp.sin(th2), sp.cos(th1), sp.cos(th2)
    off = -sp.sin(2 * th1) / 2 - sp.sin(2 * th2) / 2
    # eq. (17) as printed, except entry (4, 3), printed "k cos th1 - th2": the matrix is
    # symmetric and entry (3, 4) reads k cos(th1 - th2).
    G17 = sp.Matrix(
        [
            [s1**2 + s2**2 + k, off, (k - 1) * s1, (k - 1) * s2],
            [off, c1**2 + c2**2 + k, -(k - 1) * c1, -(k - 1) * c2],
            [(k - 1) * s1, -(k - 1) * c1, k + 1, k * sp.cos(th1 - th2)],
            [(k - 1) * s2, -(k - 1) * c2, k * sp.cos(th1 - th2), k + 1],
        ]
    )
    G = geo.metric()
    assert G.free_symbols == set(geo.x[2:]) | {k}
    assert sp.simplify(G - G17) == sp.zeros(4, 4)
    # a numeric k gives the same matrix with k substituted
    assert sp.simplify(geo.metric(300) - G17.subs(k, 300)) == sp.zeros(4, 4)


@pytest.mark.slow
def test_benchmark_metric_is_not_the_seed_with_k_and_one_swapped():
    # guards the test above against a D with the weights in the wrong order: G = F D' F^T with
    # D' = diag(1, 1, k, k) differs from eq. (17)
    _, geo = _benchmark()
    k = sp.Symbol("k", positive=True)
    wrong = geometry.metric(geo.Ff.row_join(geo.Fc), 2, k)
    assert not _zero(wrong - geo.metric())


def _diffgeom_christoffel(coords: tuple, G: sp.Matrix) -> sp.Array:
    """Gamma^i_jk as [i][j][k] from sympy.diffgeom for the metric matrix ``G``."""
    manifold = Manifold("M", len(coords))
    patch = Patch("P", manifold)
    cs = CoordSystem("c", patch, list(coords))
    fields = cs.coord_functions()
    forms = cs.base_oneforms()
    to_fields = dict(zip(coords, fields, strict=True))
    n = len(coords)
    g = sum(
        (
            G[i, j].xreplace(to_fields) * TensorProduct(forms[i], forms[j])
            for i in range(n)
            for j in range(n)
        ),
        sp.Integer(0),
    )
    gamma = metric_to_Christoffel_2nd(g)
    return gamma.xreplace(dict(zip(fields, coords, strict=True)))


def _compare_christoffel(coords, G):
    ours = geometry.christoffel_symbols(G, coords)
    reference = _diffgeom_christoffel(coords, G)
    n = len(coords)
    for i in range(n):
        for j in range(n):
            for k in range(n):
                assert sp.simplify(ours[i][j][k] - reference[i, j, k]) == 0, (i, j, k)
    return ours


def test_christoffel_polar_coordinates():
    r, th = sp.symbols("r theta", positive=True)
    ours = _compare_christoffel((r, th), sp.diag(1, r**2))
    # the closed form, which also pins the index convention Gamma[i][j][k] = Gamma^i_jk:
    # Gamma^r_thth = -r, Gamma^th_rth = Gamma^th_thr = 1/r, all else 0
    expected = {(0, 1, 1): -r, (1, 0, 1): 1 / r, (1, 1, 0): 1 / r}
    for i in range(2):
        for j in range(2):
            for k in range(2):
                assert sp.simplify(ours[i][j][k] - expected.get((i, j, k), 0)) == 0


def test_christoffel_hyperbolic_half_plane():
    x, y = sp.symbols("x y", positive=True)
    ours = _compare_christoffel((x, y), sp.diag(1 / y**2, 1 / y**2))
    # Gamma^x_xy = -1/y, Gamma^y_xx = 1/y, Gamma^y_yy = -1/y
    assert sp.simplify(ours[0][0][1] + 1 / y) == 0
    assert sp.simplify(ours[1][0][0] - 1 / y) == 0
    assert sp.simplify(ours[1][1][1] + 1 / y) == 0
    assert ours[0][0][0] == 0


def test_christoffel_non_diagonal_metric():
    # a non-diagonal metric catches a swapped j, k or l in eq. (10), which a diagonal one
    # with a single non-constant entry may not
    x, y = sp.symbols("x y", real=True)
    G = sp.Matrix([[1 + y**2, x], [x, 2 + x * y]])
    ours = _compare_christoffel((x, y), G)
    # torsion free: Gamma^i_jk = Gamma^i_kj
    for i in range(2):
        assert sp.simplify(ours[i][0][1] - ours[i][1][0]) == 0


def test_clear_denominators_vertical_null_space():
    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    Fc = geometry.inadmissible_covectors(problem.system)
    assert Fc.shape == (4, 3)
    (raw,) = Fc.T.nullspace(simplify=True)
    # the test is only worth something if the raw basis has a denominator to clear
    assert any(sp.denom(sp.together(e)) != 1 for e in raw)
    w = geometry.clear_denominators(raw)
    assert all(sp.denom(sp.together(e)) == 1 for e in w)
    assert _zero(Fc.T * w)
    # the same direction as the raw basis: w = c(x) raw with one scalar c
    assert _zero(w * raw.T - raw * w.T)
    assert not _zero(w)
    # and (up to trigonometric identities) the field shipped in the problem file
    _, shipped = problem.system.vector_fields[0]
    assert sp.simplify(w - sp.Matrix(shipped)) == sp.zeros(4, 1)


def test_complement_basis_without_constraints_is_identity():
    assert geometry.complement_basis(sp.zeros(3, 0), 3) == [sp.eye(3)[:, i] for i in range(3)]


def test_complement_basis_pivots_on_constant_entries():
    # sympy alone pivots on -y: its cleared basis (x, y, 0, 0), (1, 0, y, 0), ... is singular
    # at y = 0; pivoting on the constant 1 gives a basis of full rank everywhere
    x, y = sp.symbols("x y", real=True)
    w = sp.Matrix([-y, x, 1, 0])
    basis = geometry.complement_basis(w, 4)
    B = sp.Matrix.hstack(*basis)
    assert B.shape == (4, 3)
    assert sp.simplify(w.T * B) == sp.zeros(1, 3)
    F = sp.Matrix.hstack(w, B)
    assert sp.simplify(F.det() - (x**2 + y**2 + 1)) == 0  # never singular
    naive = sp.Matrix.hstack(*[geometry.clear_denominators(v) for v in w.T.nullspace()])
    assert sp.Matrix.hstack(w, naive).det().subs(y, 0) == 0  # what sympy's pivot gives
