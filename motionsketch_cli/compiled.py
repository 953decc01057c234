"""Symbolic geometry -> numpy code that acts on every grid point at once.

The generated module holds, for x of shape (..., n):

* ``F(x)``   -> (..., n, n)            F = [F_c F_f] (eq. 7)
* ``jet1(x)`` -> F, dF                 dF[..., m, i, j] = dF_ij / dx_m
* ``jet2(x)`` -> F, dF, ddF            ddF[..., m, l, i, j] = d^2 F_ij / dx_m dx_l
* ``q(x)``   -> (..., n_q)             the holonomic constraints
* ``sketch(t)`` -> (len(t), n)         the initial curve
* ``barrier(x)`` -> b, db, ddb         the obstacle factor beta(x) and its derivatives
* ``brackets(x)`` -> (..., n, nb)      F_f's fields and their Lie brackets (eq. 2)

with common subexpressions eliminated (``sympy.cse``) and structural zeros
skipped.  k does not appear: G, its derivatives and the Christoffel terms are
formed numerically from this jet (:mod:`connection`), so one compilation
serves every penalty k and both metric forms, and nothing symbolic is ever
inverted.  The source is kept on the :class:`CompiledProblem` so that it can be
shown, cached and re-executed without sympy.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import sympy as sp
from sympy.printing.numpy import NumPyPrinter

from . import connection
from .errors import GeometryError
from .geometry import Geometry, build_geometry, domain_guards, lie_brackets
from .obstacles import Obstacle
from .problem import Problem

#: The functions of a generated module.
FUNCTIONS = ("F", "jet1", "jet2", "q", "sketch", "barrier", "brackets", "guards",
             "seed0", "seed1", "seed2")
#: The sketch is checked against the domain guards on this many times its grid points.
GUARD_REFINE = 8
#: A guard within this of zero counts as zero (cos(pi/2) is 6e-17 in floating point).
GUARD_TOL = 1e-9
#: Default depth of the Lie brackets of the controllability check (eq. 2).
LIE_DEPTH = 3
#: Smallest |det F| / prod |F columns| accepted along a curve (F of full rank).
RANK_TOL = 1e-9
#: Largest |F_f^T F_c| relative to the column norms accepted along the sketch.
ORTHO_TOL = 1e-8


def _printer() -> NumPyPrinter:
    return NumPyPrinter({"fully_qualified_modules": True, "allow_unknown_functions": False})


def _function_source(
    name: str, arg: str, symbols: Sequence[sp.Symbol], outputs: Sequence[tuple[str, np.ndarray]]
) -> str:
    """Source of ``def name(arg)`` returning arrays of sympy expressions, vectorised.

    ``outputs`` are (label, object ndarray of expressions); each is returned as
    a float array of shape ``arg.shape[:-1] + expr_array.shape``.  Each distinct
    expression is evaluated once into a buffer (slot 0 holds zero) and the
    outputs are gathered from it with constant index arrays, so symmetric
    entries (G_ij = G_ji, d_m d_l = d_l d_m) and zeros cost nothing.
    """
    printer = _printer()
    slots: dict[sp.Expr, int] = {}
    indices = []
    for _, arr in outputs:
        idx = np.zeros(arr.shape, dtype=np.intp)
        for index in itertools.product(*map(range, arr.shape)):
            e = sp.sympify(arr[index])
            if e != 0:
                idx[index] = slots.setdefault(e, len(slots) + 1)
        indices.append(idx)
    unique = list(slots)
    replacements, reduced = sp.cse(unique, symbols=sp.numbered_symbols("_c"),
                                   optimizations="basic")
    consts = [f"_{name}_{label} = numpy.array({idx.ravel().tolist()!r}, dtype=numpy.intp)"
              f".reshape({idx.shape!r})" for (label, _), idx in zip(outputs, indices, strict=True)]
    lines = [*consts, f"def {name}({arg}):", f"    {arg} = numpy.asarray({arg}, dtype=float)",
             f"    _b = {arg}.shape[:-1]"]
    for i, sym in enumerate(symbols):
        lines.append(f"    {sym} = {arg}[..., {i}]")
    for sym, expr in replacements:
        lines.append(f"    {sym} = {printer.doprint(expr)}")
    lines.append(f"    _u = numpy.empty(_b + ({len(unique) + 1},))")
    lines.append("    _u[..., 0] = 0.0")
    for j, expr in enumerate(reduced, start=1):
        lines.append(f"    _u[..., {j}] = {printer.doprint(expr)}")
    labels = [label for label, _ in outputs]
    for label in labels:
        lines.append(f"    {label} = _u[..., _{name}_{label}]")
    lines.append(f"    return {', '.join(labels)}")
    return "\n".join(lines) + "\n"


def _array(expr_matrix: sp.Matrix) -> np.ndarray:
    return np.array(expr_matrix.tolist(), dtype=object).reshape(expr_matrix.shape)


def generate_source(
    geometry: Geometry, sketch: Sequence[sp.Expr], brackets: Sequence[sp.Matrix] = (),
    guards: Sequence[sp.Expr] = (),
) -> str:
    """The numpy module (as text) for ``geometry``, the sketch, the bracket fields and the
    domain guards (expressions that must stay positive or non-zero)."""
    n = len(geometry.x)
    xs = sp.symbols(f"x0:{n}", real=True)
    sub = dict(zip(geometry.x, xs, strict=True))
    F = _array(geometry.F.subs(sub))
    dF = np.empty((n, n, n), dtype=object)
    ddF = np.empty((n, n, n, n), dtype=object)
    for m in range(n):
        dF[m] = np.vectorize(lambda e, m=m: sp.diff(e, xs[m]), otypes=[object])(F)
    for m, l in itertools.product(range(n), repeat=2):
        ddF[m, l] = ddF[l, m] if l < m else np.vectorize(
            lambda e, l=l: sp.diff(e, xs[l]), otypes=[object])(dF[m])
    q = np.array([e.subs(sub) for e in geometry.q], dtype=object)
    beta = sp.Integer(1) if geometry.beta is None else geometry.beta.subs(sub)
    b = np.array(beta, dtype=object)
    db = np.array([sp.diff(beta, xi) for xi in xs], dtype=object)
    ddb = np.array([[sp.diff(e, xj) for xj in xs] for e in db], dtype=object)
    B = np.empty((n, len(brackets)), dtype=object)
    for j, f in enumerate(brackets):
        B[:, j] = [e.subs(sub) for e in f]
    t = sp.Symbol("t", real=True)
    tt = sp.Symbol("t_")
    sk = np.array([sp.sympify(e).subs(t, tt) for e in sketch], dtype=object)
    seed = []
    if geometry.form == "seed":
        # G = k A + B with A = F_c F_c^T, B = F_f F_f^T: their jets are k-free polynomials
        # in F's entries, far cheaper to evaluate than the product rule on F's jet
        jets = []
        for M in (geometry.Fc * geometry.Fc.T, geometry.Ff * geometry.Ff.T):
            M0 = _array(M.subs(sub).applyfunc(sp.expand))
            M1 = np.array([np.vectorize(lambda e, m=m: sp.diff(e, xs[m]), otypes=[object])(M0)
                           for m in range(n)], dtype=object)
            M2 = np.empty((n, n, n, n), dtype=object)
            for m, l in itertools.product(range(n), repeat=2):
                M2[m, l] = M2[l, m] if l < m else np.vectorize(
                    lambda e, l=l: sp.diff(e, xs[l]), otypes=[object])(M1[m])
            jets.append((M0, M1, M2))
        (A0, A1, A2), (B0, B1, B2) = jets
        seed = [
            _function_source("seed0", "x", xs, [("A", A0), ("B", B0)]),
            _function_source("seed1", "x", xs, [("A", A0), ("B", B0), ("dA", A1), ("dB", B1)]),
            _function_source("seed2", "x", xs, [("A", A0), ("B", B0), ("dA", A1), ("dB", B1),
                                                ("ddA", A2), ("ddB", B2)]),
        ]
    parts = [
        "# generated by motionsketch_cli.compiled; do not edit",
        "import numpy",
        "",
        *seed,
        _function_source("F", "x", xs, [("F", F)]),
        _function_source("jet1", "x", xs, [("F", F), ("dF", dF)]),
        _function_source("jet2", "x", xs, [("F", F), ("dF", dF), ("ddF", ddF)]),
        _function_source("q", "x", xs, [("q", q)]),
        _function_source("barrier", "x", xs, [("b", b), ("db", db), ("ddb", ddb)]),
        _function_source("brackets", "x", xs, [("B", B)]),
        _function_source("guards", "x", xs, [("g", np.array(
            [sp.sympify(g).subs(sub) for g in guards], dtype=object
        ).reshape(len(guards)))]),
        _function_source("sketch", "t", [tt], [("v", sk)]).replace(
            "t = numpy.asarray(t, dtype=float)", "t = numpy.asarray(t, dtype=float)[..., None]"),
    ]
    return "\n".join(parts)


def load_source(source: str) -> dict[str, Callable]:
    """Execute generated ``source`` and return its functions (no sympy needed)."""
    namespace: dict = {}
    exec(compile(source, "<motionsketch generated>", "exec"), namespace)
    return {name: namespace[name] for name in FUNCTIONS if name in namespace}


@dataclass(frozen=True)
class CompiledProblem:
    """Everything the numeric stages need, as numpy callables over grid points.

    Attributes
    ----------
    n, m, p : int
        States, inadmissible covectors (columns of F_c), controls (columns of F_f).
    k : float
        The penalty of the problem (overridable per solve).
    form : str
        ``seed`` (G = F D F^T) or ``energy`` (G = F^-T D F^-1).
    source : str
        The generated numpy module.
    compile_time_s : float
        Wall time of :func:`compile_problem` (geometry, code generation, checks).
    """

    name: str
    state_names: tuple[str, ...]
    field_names: tuple[str, ...]
    n: int
    m: int
    p: int
    n_holonomic: int
    k: float
    form: str
    start: np.ndarray
    goal: np.ndarray
    source: str
    functions: dict[str, Callable] = field(repr=False, compare=False)
    compile_time_s: float = 0.0
    obstacles: tuple[Obstacle, ...] = ()
    has_barrier: bool = False
    bracket_labels: tuple[str, ...] = ()
    bracket_depths: tuple[int, ...] = ()
    lie_depth: int = LIE_DEPTH
    guards: tuple[tuple[str, str, str], ...] = ()

    def with_k(self, k: float | None) -> CompiledProblem:
        """The same compiled problem with penalty ``k`` (no recompilation)."""
        return self if k is None else replace(self, k=float(k))

    # ---- evaluations over grid points (x: shape (..., n)) ----------------
    def F(self, x: np.ndarray) -> np.ndarray:
        """F = [F_c F_f], shape (..., n, n) (eq. 7)."""
        return self.functions["F"](x)

    def Fc(self, x: np.ndarray) -> np.ndarray:
        """Inadmissible covectors as columns, shape (..., n, m)."""
        return self.F(x)[..., : self.m]

    def Ff(self, x: np.ndarray) -> np.ndarray:
        """Admissible fields as columns, shape (..., n, p)."""
        return self.F(x)[..., self.m :]

    def q(self, x: np.ndarray) -> np.ndarray:
        """Holonomic constraint values, shape (..., n_holonomic)."""
        return self.functions["q"](x)

    def sketch(self, t: np.ndarray) -> np.ndarray:
        """The sketch v(t, 0), shape (len(t), n)."""
        t = np.asarray(t, dtype=float)
        return self.functions["sketch"](t)

    def metric(self, x: np.ndarray, order: int = 0) -> tuple[np.ndarray, ...]:
        """(G,), (G, dG) or (G, dG, ddG) at x (eq. 8), for ``order`` 0, 1, 2."""
        if "seed0" in self.functions and self.form == "seed":
            parts = self.functions[f"seed{order}"](x)
            G = tuple(self.k * a + b for a, b in zip(parts[::2], parts[1::2], strict=True))
        else:
            fn = (self.functions["F"], self.functions["jet1"], self.functions["jet2"])[order]
            jet = fn(x)
            jet = (jet,) if order == 0 else jet
            G = connection.metric_jet(*jet, k=self.k, m=self.m, form=self.form)
        if self.has_barrier:
            G = connection.conformal(G, self.functions["barrier"](x))
        return G

    def brackets(self, x: np.ndarray) -> np.ndarray:
        """F_f's fields and their Lie brackets as columns, shape (..., n, nb) (eq. 2)."""
        return self.functions["brackets"](x)

    def G(self, x: np.ndarray) -> np.ndarray:
        """The metric G, shape (..., n, n)."""
        return self.metric(x)[0]

    def acceleration(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Gamma(x)(p, p), the Christoffel term of eq. (9), shape (..., n)."""
        G, dG = self.metric(x, order=1)
        return connection.acceleration(G, dG, p)

    def christoffel(self, x: np.ndarray) -> np.ndarray:
        """Gamma^i_jk(x) (eq. 10), shape (..., n, n, n), by polarisation of Gamma(p, p)."""
        G, dG = self.metric(x, order=1)
        return connection.christoffel(G, dG)


def check_along(compiled: CompiledProblem, v: np.ndarray, t: np.ndarray) -> str | None:
    """Why F is unusable along the curve ``v`` (shape (N, n)), or None if it is fine.

    F must be finite and of full rank (|det F| / prod |columns| > RANK_TOL).
    """
    F = compiled.F(v)
    bad = ~np.isfinite(F).all(axis=(-2, -1))
    if bad.any():
        i = int(np.argmax(bad))
        return f"F = [F_c F_f] is not finite at t={t[i]:.4g} (x = {np.round(v[i], 6).tolist()})"
    rank = connection.rank_measure(F)
    if (rank < RANK_TOL).any():
        i = int(np.argmin(rank))
        return (f"F = [F_c F_f] loses rank at t={t[i]:.4g} (x = {np.round(v[i], 6).tolist()}, "
                f"|det F|/prod|F_i| = {rank[i]:.2g})")
    return None


def verify(compiled: CompiledProblem, problem: Problem, geometry: Geometry) -> None:
    """Checks of meaning on the sketch: F finite and of full rank, F_f^T F_c = 0.

    Raises
    ------
    GeometryError
        Naming the field (``vector_fields`` or ``constraints``) and the t where
        the check fails.
    """
    t = np.linspace(0.0, 1.0, problem.solver.points)
    v = compiled.sketch(t)
    where = "vector_fields" if geometry.Ff_given else "constraints"

    def fail(message: str, field_path: str = where) -> GeometryError:
        return GeometryError(message, source=problem.source, field=field_path,
                             line=problem.line_of(field_path))

    if not np.isfinite(v).all():
        i = int(np.argmax(~np.isfinite(v).all(axis=1)))
        raise fail(f"the sketch is not finite at t={t[i]:.4g}", "sketch")
    if compiled.guards:
        dense = np.linspace(0.0, 1.0, GUARD_REFINE * (len(t) - 1) + 1)
        g = compiled.functions["guards"](compiled.sketch(dense))
        for j, (path, kind, what) in enumerate(compiled.guards):
            gj = g[:, j]
            bad = ~(gj > GUARD_TOL) if kind == "positive" else ~(np.abs(gj) > GUARD_TOL)
            if kind == "nonzero":
                bad[1:] |= np.sign(gj[1:]) != np.sign(gj[:-1])
            if bad.any():
                i = int(np.argmax(bad))
                raise fail(f"{what} on the sketch at t={dense[i]:.4g} "
                           f"(x = {np.round(compiled.sketch(dense[i:i + 1])[0], 6).tolist()}); "
                           "change the sketch or the expression", path)
    why = check_along(compiled, v, t)
    if why:
        raise fail(f"on the sketch: {why}; choose other fields or another sketch")
    F = compiled.F(v)
    Fc, Ff = F[..., : compiled.m], F[..., compiled.m :]
    cross = np.abs(np.swapaxes(Ff, -1, -2) @ Fc)
    scale = np.linalg.norm(Ff, axis=-2)[..., :, None] * np.linalg.norm(Fc, axis=-2)[..., None, :]
    rel = cross / np.maximum(scale, 1e-300)
    if rel.size and rel.max() > ORTHO_TOL:
        i, a, _ = np.unravel_index(np.argmax(rel), rel.shape)
        name = compiled.field_names[a]
        field_path = f"vector_fields.{name}" if geometry.Ff_given else "constraints"
        raise fail(
            f"field `{name}` is not admissible: |f^T F_c| / (|f||F_c|) = {rel.max():.2g} at "
            f"t={t[i]:.4g}; every field must be orthogonal to every constraint covector", field_path
        )


def compile_problem(
    problem: Problem, *, check: bool = True, geometry: Geometry | None = None,
    lie_depth: int = LIE_DEPTH,
) -> CompiledProblem:
    """Build the geometry of ``problem`` and generate its numpy code (eq. 2, 7-10).

    With ``check`` the result is verified on the sketch (:func:`verify`).
    ``geometry`` may be passed if it was built already; ``lie_depth`` is the
    deepest Lie bracket compiled for the controllability check.
    """
    begin = time.perf_counter()
    geometry = build_geometry(problem) if geometry is None else geometry
    brackets = lie_brackets(geometry.Ff, geometry.field_names, geometry.x, lie_depth)
    guards = domain_guards(problem)
    source = generate_source(geometry, problem.sketch, [f for _, _, f in brackets],
                             [g for _, _, g, _ in guards])
    compiled = CompiledProblem(
        name=problem.name, state_names=problem.state_names, field_names=geometry.field_names,
        n=problem.n, m=geometry.Fc.shape[1], p=geometry.Ff.shape[1],
        n_holonomic=len(problem.holonomic), k=problem.k, form=problem.form,
        start=problem.start, goal=problem.goal, source=source, functions=load_source(source),
        obstacles=problem.obstacles, has_barrier=geometry.beta is not None,
        bracket_labels=tuple(label for label, _, _ in brackets),
        bracket_depths=tuple(depth for _, depth, _ in brackets), lie_depth=lie_depth,
        guards=tuple((path, kind, what) for path, kind, _, what in guards),
    )
    if check:
        verify(compiled, problem, geometry)
    return replace(compiled, compile_time_s=time.perf_counter() - begin)
