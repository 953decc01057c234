"""The symbolic geometry of a problem (sympy only): F_c, F_f, G and its Christoffel symbols.

Notation of the seed (section II.B):

* F_c(x), shape (n, m): the inadmissible covectors, as columns -- gradients of
  the holonomic constraints q_j(x) and the non-holonomic covectors w_j(x).
* F_f(x), shape (n, p): admissible directions, F_f^T F_c = 0 (eq. 7).
* F = [F_c F_f], D = diag(k, ..., k, 1, ..., 1) with m k's and p ones.
* G = F D F^T (eq. 8, the seed's form) or G = F^-T D F^-1 (the energy form of
  the AGHF, in which v_t^T G v_t = k |a_c|^2 + |u|^2 for v_t = F_c a_c + F_f u).
* Gamma^i_jk = 1/2 g^il (d_k g_lj + d_j g_lk - d_l g_jk) (eq. 10).

Nothing here is evaluated numerically; :mod:`backends.symbolic.codegen` turns these
expressions into numpy code.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from motionsketch_cli.errors import GeometryError
from motionsketch_cli.lazy import library
from motionsketch_cli.spec.expressions import guards
from motionsketch_cli.spec.obstacles import Obstacle
from motionsketch_cli.spec.problem import Problem

if TYPE_CHECKING:
    import sympy as sp

    from motionsketch_cli.backends.symbolic.spec import SymbolicSystem
else:
    sp = library("sympy")


@dataclass(frozen=True)
class Geometry:
    """The symbolic objects of one problem.

    Attributes
    ----------
    x : tuple of sympy.Symbol, length n
    Fc : sympy.Matrix, shape (n, m)
        Inadmissible covectors as columns.
    Ff : sympy.Matrix, shape (n, p)
        Admissible fields as columns.
    field_names : tuple of str, length p
        Names of the controls (the keys of ``vector_fields`` or ``u1..up``).
    Ff_given : bool
        Whether F_f came from the problem file (else it was derived).
    q : tuple of sympy.Expr
        The holonomic constraints.
    beta : sympy.Expr or None
        The obstacle barrier's factor.
    f0 : sympy.Matrix or None, shape (n, 1)
        The drift of xdot = f0 + F_f u (the affine GHF; F_f are then the actuated fields
        F_d and F_c their complement), None for a driftless system.
    parts : (sympy.Matrix, sympy.Matrix) or None
        G = k A + B given explicitly (a mechanical system's, :mod:`mechanics`), else derived
        from F and the form.
    mass : sympy.Matrix or None
        A mechanical system's M(q) (its positive definiteness is checked numerically).
    """

    x: tuple[sp.Symbol, ...]
    Fc: sp.Matrix
    Ff: sp.Matrix
    field_names: tuple[str, ...]
    Ff_given: bool
    form: str
    q: tuple[sp.Expr, ...]
    beta: sp.Expr | None = None
    f0: sp.Matrix | None = None
    parts: tuple[sp.Matrix, sp.Matrix] | None = None
    mass: sp.Matrix | None = None

    @property
    def F(self) -> sp.Matrix:
        """F = [F_c F_f] (eq. 7)."""
        return self.Fc.row_join(self.Ff)

    def metric(self, k: sp.Expr | float | None = None) -> sp.Matrix:
        """G of eq. (8) (or the energy or projector form), symbolic in ``k`` unless a value is
        given (the projector form's inverse Gram matrix makes it large: for inspection)."""
        k = sp.Symbol("k", positive=True) if k is None else sp.nsimplify(k)
        if self.parts is not None:
            G = k * self.parts[0] + self.parts[1]
        else:
            G = metric(self.F, self.Fc.shape[1], k, self.form)
        return G if self.beta is None else self.beta * G


#: Expand an expression only if that gives at most this many terms (estimated beforehand):
#: (1 + x)**32 (1 + y)**32 (1 + z)**32 would give 35,937 and its products in G far more.
EXPAND_MAX_TERMS = 2000


def expanded_terms(expr: sp.Expr, cap: int = EXPAND_MAX_TERMS + 1) -> int:
    """An upper estimate (capped at ``cap``) of the number of terms of ``expand(expr)``."""
    if expr.is_Add:
        return min(cap, sum(expanded_terms(a, cap) for a in expr.args))
    if expr.is_Mul:
        total = 1
        for a in expr.args:
            total = min(cap, total * expanded_terms(a, cap))
        return total
    if expr.is_Pow and expr.exp.is_Integer and expr.exp > 0 and expr.base.is_Add:
        t = expanded_terms(expr.base, cap)
        return min(cap, math.comb(int(expr.exp) + t - 1, t - 1)) if t < cap else cap
    return 1


def expand(expr: sp.Expr) -> sp.Expr:
    """``sympy.expand``, unless that would give more than EXPAND_MAX_TERMS terms (then as is)."""
    return sp.expand(expr) if expanded_terms(expr) <= EXPAND_MAX_TERMS else expr


def derivative(expr: sp.Expr, xi: sp.Symbol) -> sp.Expr:
    """d expr / d xi where expr is smooth: the derivative of sign (and so the second of abs)
    is 0 there (sympy's DiracDelta), since the domain guards keep their arguments off zero."""
    d = sp.diff(expr, xi)
    return d.replace(sp.DiracDelta, lambda *args: sp.Integer(0)) if d.has(sp.DiracDelta) else d


def gradient(expr: sp.Expr, x: tuple[sp.Symbol, ...]) -> sp.Matrix:
    """Column vector dq/dx, shape (n, 1)."""
    return sp.Matrix([derivative(expr, xi) for xi in x])


def jacobian(f: sp.Matrix, x: tuple[sp.Symbol, ...]) -> sp.Matrix:
    """df/dx, shape (len(f), n), with :func:`derivative`."""
    return sp.Matrix([[derivative(e, xi) for xi in x] for e in f])


def clear_denominators(v: sp.Matrix) -> sp.Matrix:
    """Scale ``v`` by the common denominator of its entries.

    A null-space basis from row reduction divides by its pivots (for the
    vertical arm by sin th1); scaling by the denominator keeps the same
    direction where both are defined and makes the field smooth everywhere.
    Where the denominator vanishes the field vanishes too, which shows up as a
    rank loss of F instead of as a division by zero.
    """
    entries = [sp.factor(sp.together(e)) for e in v]
    dens = [sp.denom(e) for e in entries]
    common = sp.lcm_list(dens) if dens else sp.Integer(1)
    return sp.Matrix([sp.factor(sp.cancel(e * common)) for e in entries])


def complement_basis(A: sp.Matrix, n: int) -> list[sp.Matrix]:
    """A smooth basis of the vectors orthogonal to the columns of ``A`` (shape (n, r)).

    Row reduction pivots on the first non-zero entry of each row, and a pivot
    that vanishes somewhere makes the basis singular there (for the covector
    (-y, x, 1, 0) sympy would pivot on -y, and the cleared basis loses rank at
    y = 0, although (1, 0, y, 0), (0, 1, -x, 0), (0, 0, 0, 1) is smooth).  So the
    coordinates whose entries in A are all constant come first: a constant
    non-zero pivot never vanishes.
    """
    if A.shape[1] == 0:
        return [sp.eye(n)[:, i] for i in range(n)]
    constant = [all(sp.sympify(e).is_number for e in A.row(i)) for i in range(n)]
    order = sorted(range(n), key=lambda i: not constant[i])  # stable: keeps the given order
    basis = A.T[:, order].nullspace(simplify=True)
    back = [order.index(i) for i in range(n)]
    return [clear_denominators(sp.Matrix([v[j] for j in back])) for v in basis]


def columns(vectors: list[sp.Matrix] | tuple, n: int) -> sp.Matrix:
    """Stack column vectors into a matrix; an empty list gives shape (n, 0)."""
    if not vectors:
        return sp.zeros(n, 0)
    return sp.Matrix.hstack(*[sp.Matrix(v) for v in vectors])


def inadmissible_covectors(system: SymbolicSystem) -> sp.Matrix:
    """F_c, shape (n, m): holonomic gradients, then non-holonomic covectors.

    With neither but with ``vector_fields``, F_c is a basis of the orthogonal
    complement of span{f_i}.
    """
    x, n = system.state, len(system.state)
    cols = [gradient(q, x) for q in system.holonomic]
    cols += [sp.Matrix(w) for w in system.nonholonomic]
    if not cols and system.vector_fields:
        fields = columns([f for _, f in system.vector_fields], n)
        return columns(complement_basis(fields, n), n)
    return columns(cols, n)


def metric(F: sp.Matrix, m: int, k: sp.Expr, form: str = "seed") -> sp.Matrix:
    """The Riemannian metric G, shape (n, n).

    ``seed``: G = F D F^T (eq. 8); ``energy``: G = F^-T D F^-1;
    ``projector``: G = I + (k - 1) F_c (F_c^T F_c)^-1 F_c^T (:mod:`model.projector`).
    D = diag(k, ..., k, 1, ..., 1) with ``m`` entries k.
    """
    n = F.shape[0]
    if form == "projector":
        A = F[:, :m]
        Q = A * (A.T * A).inv() * A.T if m else sp.zeros(n, n)
        return (sp.eye(n) + (k - 1) * Q).applyfunc(sp.cancel)
    D = sp.diag(*([k] * m + [sp.Integer(1)] * (n - m)))
    if form == "seed":
        G = F * D * F.T
    elif form == "energy":
        H = F.inv(method="ADJ")
        G = H.T * D * H
    else:
        raise ValueError(f"unknown metric form {form!r}")
    return G.applyfunc(expand)


def christoffel_symbols(G: sp.Matrix, x: tuple[sp.Symbol, ...]) -> list:
    """Gamma[i][j][k] = 1/2 g^il (d_k g_lj + d_j g_lk - d_l g_jk) (eq. 10).

    Symbolic and O(n^4): for inspection and tests.  The solver never inverts G
    symbolically: :mod:`model.connection` contracts the same formula numerically.
    """
    n = len(x)
    Ginv = G.inv()
    dG = [G.diff(xi) for xi in x]
    return [[[sp.cancel(sum(
        Ginv[i, l] * (dG[k][l, j] + dG[j][l, k] - dG[l][j, k]) for l in range(n)) / 2)
        for k in range(n)] for j in range(n)] for i in range(n)]


def lie_bracket(f: sp.Matrix, g: sp.Matrix, x: tuple[sp.Symbol, ...],
                simplify: bool = True) -> sp.Matrix:
    """[f, g] = (dg/dx) f - (df/dx) g, simplified (cancelled) unless not ``simplify``."""
    bracket = jacobian(g, x) * f - jacobian(f, x) * g
    return bracket.applyfunc(lambda e: sp.cancel(expand(e))) if simplify else bracket


def lie_brackets(
    Ff: sp.Matrix, names: tuple[str, ...], x: tuple[sp.Symbol, ...], depth: int,
    simplify: bool = True, enough: Callable[[list[sp.Matrix]], bool] | None = None,
) -> list[tuple[str, int, sp.Matrix]]:
    """The fields spanning Delta_0 ... Delta_depth of eq. (2), as (label, depth, field).

    Delta_0 = span{f_i}; Delta_d adds [f_i, X] for every f_i and every X added
    at depth d - 1 (these span the same distributions as all brackets of
    Delta_{d-1}, by the Jacobi identity).  Brackets that vanish are dropped (without
    ``simplify``, only those that vanish structurally: the rank test is numeric anyway,
    and cancelling a mechanical system's rational brackets costs seconds each).
    ``enough(fields)`` is asked after each depth whether the fields so far suffice (then
    no deeper bracket is formed).
    """
    base = [(names[i], 0, Ff[:, i]) for i in range(Ff.shape[1])]
    out, previous = list(base), base
    for d in range(1, depth + 1):
        if enough is not None and enough([f for _, _, f in out]):
            break
        new = []
        for i, (fname, _, f) in enumerate(base):
            for j, (xname, _, X) in enumerate(previous):
                if d == 1 and j <= i:
                    continue  # [f_i, f_j] = -[f_j, f_i], [f, f] = 0
                bracket = lie_bracket(f, X, x, simplify)
                if any(e != 0 for e in bracket):
                    new.append((f"[{fname},{xname}]", d, bracket))
        out += new
        previous = new
    return out


def domain_guards(system: SymbolicSystem) -> list[tuple[str, str, sp.Expr, str]]:
    """(field path, kind, g, what) for every expression of the system's geometry.

    Checked along the sketch after compilation (:func:`checks.verify`), so that
    e.g. tan(theta) at theta = pi/2 is refused instead of producing a huge metric.
    """
    names = [s.name for s in system.state]
    exprs = [(f"constraints.holonomic[{i}]", q) for i, q in enumerate(system.holonomic)]
    exprs += [(f"constraints.nonholonomic[{i}]", e) for i, w in enumerate(system.nonholonomic)
              for e in w]
    exprs += [(f"vector_fields.{name}", e) for name, f in system.vector_fields for e in f]
    exprs += [(f"drift.{name}", e) for name, e in zip(names, system.drift, strict=False)]
    if system.mechanics is not None:
        exprs += [("mechanics", e) for row in system.mechanics.mass for e in row]
        exprs += [("mechanics.potential", system.mechanics.potential)]
    return [(path, kind, g, what) for path, expr in exprs for kind, g, what in guards(expr)]


def barrier_functions(x: Sequence[sp.Symbol], obstacles: Sequence[Obstacle]) -> list[sp.Expr]:
    """g_j(x) > 0 outside obstacle j, in the state symbols ``x`` (:meth:`Obstacle.g`)."""
    return [o.g([x[i] for i in o.coords], sp.Float) for o in obstacles]


def barrier_factor(x: Sequence[sp.Symbol], problem: Problem) -> sp.Expr | None:
    """beta(x) = 1 + sum_j c / g_j(x)^p, the factor of the barrier metric beta G; None if none.

    It grows without bound at each obstacle's boundary, so a finite-length curve
    in beta G cannot cross it (the form of the public AGHF code).
    """
    c, p = problem.barrier
    if not problem.obstacles or c == 0:
        return None
    return 1 + sp.Add(*[sp.Float(c) / g ** sp.nsimplify(p)
                        for g in barrier_functions(x, problem.obstacles)])


def build_geometry(system: SymbolicSystem, problem: Problem) -> Geometry:
    """F_c and F_f of the symbolic ``system`` of ``problem`` (eq. 7); G follows from them and
    k (eq. 8)."""
    x, n = system.state, len(system.state)
    beta = barrier_factor(x, problem)
    if system.mechanics is not None:  # its own frame and metric (:mod:`mechanics`)
        f0, Ff, Fc, A, B = system.mechanics.symbolic(x)
        return Geometry(x=x, Fc=Fc, Ff=Ff, field_names=system.mechanics.input_names,
                        Ff_given=True, form=problem.form, q=(), beta=beta, f0=f0, parts=(A, B),
                        mass=sp.Matrix(system.mechanics.mass))
    Fc = inadmissible_covectors(system)
    if system.vector_fields:
        names = tuple(name for name, _ in system.vector_fields)
        Ff = columns([f for _, f in system.vector_fields], n)
        given = True
    elif problem.form == "projector":  # G = k Q + P needs no admissible basis
        return Geometry(x=x, Fc=Fc, Ff=sp.zeros(n, 0), field_names=(), Ff_given=False,
                        form=problem.form, q=system.holonomic, beta=beta)
    else:
        basis = complement_basis(Fc, n)
        names = tuple(f"u{i + 1}" for i in range(len(basis)))
        Ff = columns(basis, n)
        given = False
    m, p = Fc.shape[1], Ff.shape[1]
    if given and not system.holonomic and not system.nonholonomic and m + p > n:
        raise GeometryError(
            f"the {p} vector fields are linearly dependent: they span only {n - m} "
            "directions; drop the redundant ones",
            source=problem.source, field="vector_fields", line=problem.line_of("vector_fields"),
        )
    if m + p != n:
        where = "vector_fields" if given else "constraints"
        raise GeometryError(
            f"F = [F_c F_f] must be square: {m} inadmissible covectors and {p} admissible "
            f"fields for {n} states; give {n - m} vector fields or drop some",
            source=problem.source, field=where, line=problem.line_of(where),
        )
    return Geometry(x=x, Fc=Fc, Ff=Ff, field_names=names, Ff_given=given, form=problem.form,
                    q=system.holonomic, beta=beta,
                    f0=sp.Matrix(system.drift) if system.drift else None)
