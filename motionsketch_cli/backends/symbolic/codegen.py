"""Symbolic geometry -> the text of a numpy module (sympy only).

The generated module holds, for x of shape (..., n):

* ``F(x)``   -> (..., n, n)            F = [F_c F_f] (eq. 7)
* ``jet1(x)`` -> F, dF                 dF[..., m, i, j] = dF_ij / dx_m
* ``jet2(x)`` -> F, dF, ddF            ddF[..., m, l, i, j] = d^2 F_ij / dx_m dx_l
* ``metric0/1/2(x, k)`` -> G, dG, ddG  the jet of G = k A + B (A = F_c F_c^T,
                                       B = F_f F_f^T in the seed form; see
                                       :func:`_metric_parts`), derivative axes
                                       over ``active()`` only
* ``covectors0/1/2(x)`` -> A, dA, ddA  the jet of F_c, derivative axes over
                                       ``active()`` (projector form, instead of
                                       ``metric0/1/2``)
* ``active()`` -> tuple of int         the states G (and the barrier) depend on
* ``metric_form()`` -> str             the form (seed, energy) of ``metric0/1/2``
* ``q(x)``   -> (..., n_q)             the holonomic constraints
* ``barrier(x)`` -> b, db, ddb         the obstacle factor beta(x) and its derivatives
* ``brackets(x)`` -> (..., n, nb)      F_f's fields and their Lie brackets (eq. 2)
* ``guards(x)`` -> (..., ng)           expressions that must stay positive / non-zero

with common subexpressions eliminated (``sympy.cse``), each distinct entry
evaluated once, and structural zeros skipped.  k is an argument, not a
constant, so one compilation serves every penalty.  The text is executed by
:func:`generated.load_source`, which needs no sympy -- hence the compile cache.  The
sketch is not here: it is the problem's own (:mod:`spec.sketch`).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.backends.symbolic.geometry import Geometry, derivative, expand
from motionsketch_cli.lazy import library
from motionsketch_cli.spec.printing import (
    common_subexpressions,
    function_source,
    index_constant,
    slot_indices,
    table_lines,
)

if TYPE_CHECKING:
    import sympy as sp
else:
    sp = library("sympy")
_c_printing = library("sympy.printing.c")
_code_printing = library("sympy.printing.codeprinter")


def _metric_source(name: str, symbols: Sequence[sp.Symbol], A: Sequence[np.ndarray],
                   B: Sequence[np.ndarray], active: Sequence[int]) -> str:
    """Source of ``def name(x, k)`` returning the jet of G = k A + B (:func:`_metric_parts`).

    ``A`` and ``B`` are the jets (value, first and second derivatives, derivative
    axes first) up to the order wanted.  k is applied once per distinct pair of
    entries (a_e, b_e), before the outputs are gathered, and the derivative axes
    of the outputs run over the ``active`` states only (those G depends on): the
    others are structural zeros.
    """
    act = np.asarray(active, dtype=np.intp)
    slots: dict[sp.Expr, int] = {}
    idx_A = slot_indices(A, slots)
    idx_B = slot_indices(B, slots)
    pairs: dict[tuple[int, int], int] = {(0, 0): 0}
    gathers = []
    for order, (ia, ib) in enumerate(zip(idx_A, idx_B, strict=True)):
        pair = np.vectorize(lambda a, b: pairs.setdefault((int(a), int(b)), len(pairs)),
                            otypes=[np.intp])(ia, ib)
        if order == 1:  # keep only the active derivative axes
            pair = pair[act]
        elif order == 2:
            pair = pair[act][:, act]
        gathers.append(pair)
    first = np.array([a for a, _ in pairs], dtype=np.intp)
    second = np.array([b for _, b in pairs], dtype=np.intp)
    labels = ("G", "dG", "ddG")[: len(A)]
    lines = [index_constant(f"_{name}_kA", first), index_constant(f"_{name}_B", second)]
    lines += [index_constant(f"_{name}_{label}", idx) for label, idx in zip(labels, gathers,
                                                                       strict=True)]
    cse = common_subexpressions(list(slots))
    lines += table_lines("x", symbols, list(slots), f"{name}(x, k)", cse)
    lines.append(f"    _w = k * _u[..., _{name}_kA] + _u[..., _{name}_B]")
    for label in labels:
        lines.append(f"    {label} = _w[..., _{name}_{label}]")
    lines.append(f"    return {', '.join(labels)},")  # always a tuple
    table = _native_table(symbols, cse) if len(A) == 3 else None
    if table is not None:  # the same table in C, for :mod:`native`
        lines += ["", "", "def native_metric():",
                  f"    return ({table!r}, {len(slots) + 1}, _{name}_kA, _{name}_B, "
                  f"_{name}_G, _{name}_dG, _{name}_ddG)"]
    return "\n".join(lines) + "\n"


@functools.cache
def _c_printer_class() -> type:
    """sympy's strict C99 printer, with x**(1/3) as pow(x, 1.0/3.0): its cbrt is the real
    cube root where x < 0, where numpy's power -- the numpy path -- gives nan, and both
    paths must give the same numbers (a plan through that domain fails on both).  Made at
    first use (sympy is imported then)."""

    class CPrinter(_c_printing.C99CodePrinter):
        def _print_Pow(self, expr: sp.Pow) -> str:
            if expr.exp == sp.Rational(1, 3):
                return f"pow({self._print(expr.base)}, 1.0/3.0)"
            return super()._print_Pow(expr)

    return CPrinter


def _native_table(symbols: Sequence[sp.Symbol], cse: tuple[list, list]) -> str | None:
    """The C99 text of ``table(x, u)``: the table ``_u`` of :func:`spec.printing.table_lines` at one
    point, from the same common subexpressions (:mod:`native` compiles it); None where an
    expression has no C form (sympy's printer is strict: nothing is printed partially)."""
    printer = _c_printer_class()({"strict": True})
    replacements, reduced = cse
    used = set().union(*(sp.sympify(e).free_symbols for _, e in replacements),
                       *(sp.sympify(e).free_symbols for e in reduced))
    lines = ["static void table(const double *restrict x, double *restrict u)", "{"]
    try:  # the states the table reads (no unused variable: it compiles under -Wall)
        lines += [f"    const double {sym} = x[{i}];" for i, sym in enumerate(symbols)
                  if sym in used]
        lines += [f"    const double {sym} = {printer.doprint(expr)};"
                  for sym, expr in replacements]
        lines.append("    u[0] = 0.0;")
        lines += [f"    u[{j}] = {printer.doprint(expr)};"
                  for j, expr in enumerate(reduced, start=1)]
    except _code_printing.PrintMethodNotImplementedError:
        return None
    if getattr(printer, "_not_supported", ()):  # set by doprint: none on an empty table
        return None
    return "\n".join(lines) + "\n}\n"


def _source(name: str, arg: str, symbols: Sequence[sp.Symbol],
            outputs: Sequence[tuple[str, np.ndarray]], native: str | None = None) -> str:
    """:func:`spec.printing.function_source` with this backend's C table (``native``)."""
    return function_source(name, arg, symbols, outputs, native, _native_table)


def _derivatives(M: np.ndarray, xs: Sequence[sp.Symbol]) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives of the object array ``M`` (derivative axes first),
    the second computed once per unordered pair (d_m d_l = d_l d_m)."""
    n = len(xs)
    dM = np.empty((n, *M.shape), dtype=object)
    ddM = np.empty((n, n, *M.shape), dtype=object)
    for m in range(n):
        dM[m] = np.vectorize(lambda e, m=m: derivative(e, xs[m]), otypes=[object])(M)
    for m, l in itertools.product(range(n), repeat=2):
        ddM[m, l] = ddM[l, m] if l < m else np.vectorize(
            lambda e, l=l: derivative(e, xs[l]), otypes=[object])(dM[m])
    return dM, ddM


def _array(expr_matrix: sp.Matrix) -> np.ndarray:
    return np.array(expr_matrix.tolist(), dtype=object).reshape(expr_matrix.shape)


#: The energy form's G = F^-T D F^-1 is generated symbolically up to this many states (the
#: inverse of F grows quickly with n); beyond, it is computed from F's jet point by point.
ENERGY_SYMBOLIC_MAX = 4


def _metric_parts(geometry: Geometry) -> tuple[sp.Matrix, sp.Matrix] | None:
    """(A, B) with G = k A + B, or None where G is left to the numeric path.

    Seed form: A = F_c F_c^T, B = F_f F_f^T (eq. 8).  Energy form: with H = F^-1
    split into its first m rows H_c and the rest H_f, A = H_c^T H_c and B = H_f^T H_f.
    The projector form is computed from the covectors' jet instead (:mod:`model.projector`).
    A mechanical system gives its own (:mod:`mechanics`).  Where F_c is orthogonal to F_f
    (the complement of a drift system's fields) F^-1 needs no inverse of F:
    H_c = (F_c^T F_c)^-1 F_c^T and H_f = (F_f^T F_f)^-1 F_f^T.
    """
    if geometry.parts is not None:
        return geometry.parts
    if geometry.form == "seed":
        return geometry.Fc * geometry.Fc.T, geometry.Ff * geometry.Ff.T
    if geometry.form == "projector" or (len(geometry.x) > ENERGY_SYMBOLIC_MAX
                                        and geometry.f0 is None):
        return None
    m = geometry.Fc.shape[1]
    Fc, Ff = geometry.Fc, geometry.Ff
    if geometry.f0 is not None and (Fc.T * Ff).applyfunc(sp.cancel).is_zero_matrix:
        Hc = ((Fc.T * Fc).inv(method="LU") * Fc.T).applyfunc(sp.cancel)
        Hf = ((Ff.T * Ff).inv(method="LU") * Ff.T).applyfunc(sp.cancel)
        return (Hc.T * Hc).applyfunc(sp.cancel), (Hf.T * Hf).applyfunc(sp.cancel)
    H = geometry.F.inv(method="LU").applyfunc(sp.cancel)
    Hc, Hf = H[:m, :], H[m:, :]
    return (Hc.T * Hc).applyfunc(sp.cancel), (Hf.T * Hf).applyfunc(sp.cancel)


def generate_source(
    geometry: Geometry, brackets: Sequence[sp.Matrix] = (), guards: Sequence[sp.Expr] = (),
) -> str:
    """The numpy module (as text) for ``geometry``, the bracket fields and the domain guards
    (expressions that must stay positive or non-zero)."""
    n = len(geometry.x)
    # the generated code names the states x0, x1, ... whatever the user called them; the
    # renaming is one simultaneous xreplace, so that a user's own `x1` cannot chain into
    # another state (sequential subs would turn x1 -> x0 -> ... )
    xs = sp.symbols(f"x0:{n}", real=True)
    sub = dict(zip(geometry.x, xs, strict=True))
    F = _array(geometry.F.xreplace(sub))
    dF, ddF = _derivatives(F, xs)
    q = np.array([e.xreplace(sub) for e in geometry.q], dtype=object)
    beta = sp.Integer(1) if geometry.beta is None else geometry.beta.xreplace(sub)
    b = np.array(beta, dtype=object)
    db = np.array([derivative(beta, xi) for xi in xs], dtype=object)
    ddb = np.array([[derivative(e, xj) for xj in xs] for e in db], dtype=object)
    B = np.empty((n, len(brackets)), dtype=object)
    for j, f in enumerate(brackets):
        B[:, j] = [e.xreplace(sub) for e in f]
    seed = []
    parts_of_G = _metric_parts(geometry)
    if geometry.form == "projector":
        # G = k Q + P is computed from the covectors' jet (:mod:`model.projector`): generate that
        # jet with derivative axes over the states F_c (and the barrier) depend on
        m = geometry.Fc.shape[1]
        A0 = F[:, :m]
        free = set().union(*(sp.sympify(e).free_symbols for e in A0.ravel()),
                           sp.sympify(beta).free_symbols)
        active = [i for i, xi in enumerate(xs) if xi in free]
        act = np.asarray(active, dtype=np.intp)
        A1, A2 = dF[act][..., :m], ddF[act][:, act][..., :m]
        seed = [
            _source("covectors0", "x", xs, [("A", A0)]),
            _source("covectors1", "x", xs, [("A", A0), ("dA", A1)]),
            _source("covectors2", "x", xs, [("A", A0), ("dA", A1), ("ddA", A2)],
                             native="native_covectors"),
            f"def active():\n    return {tuple(active)!r}\n",
            f"def metric_form():\n    return {geometry.form!r}\n",
        ]
    elif parts_of_G is not None:
        # G = k A + B: the jets of A and B are k-free, far cheaper to evaluate than the
        # product rule on F's jet (and, in the energy form, than inverting F at every point)
        jets = []
        for M in parts_of_G:
            M0 = _array(M.xreplace(sub).applyfunc(expand if geometry.form == "seed"
                                                  else sp.cancel))
            jets.append((M0, *_derivatives(M0, xs)))
        (A0, A1, A2), (B0, B1, B2) = jets
        free = set().union(*(sp.sympify(e).free_symbols for M in (A0, B0) for e in M.ravel()),
                           sp.sympify(beta).free_symbols)
        active = [i for i, xi in enumerate(xs) if xi in free]
        seed = [
            _metric_source("metric0", xs, [A0], [B0], active),
            _metric_source("metric1", xs, [A0, A1], [B0, B1], active),
            _metric_source("metric2", xs, [A0, A1, A2], [B0, B1, B2], active),
            f"def active():\n    return {tuple(active)!r}\n",
            f"def metric_form():\n    return {geometry.form!r}\n",
        ]
    if geometry.f0 is not None:
        # the drift's jet, derivative axes over the states it depends on (:mod:`lagrangian`)
        f = np.array([e.xreplace(sub) for e in geometry.f0], dtype=object)
        free = set().union(*(sp.sympify(e).free_symbols for e in f))
        moving = np.asarray([i for i, xi in enumerate(xs) if xi in free], dtype=np.intp)
        df, ddf = _derivatives(f, xs)
        seed += [
            _source("drift0", "x", xs, [("f", f)]),
            _source("drift1", "x", xs, [("f", f), ("df", df[moving])]),
            _source("drift2", "x", xs, [("f", f), ("df", df[moving]),
                                                 ("ddf", ddf[moving][:, moving])]),
            f"def drift_active():\n    return {tuple(int(i) for i in moving)!r}\n",
        ]
    fields = F[:, geometry.Fc.shape[1]:]
    if fields.shape[1]:
        # f0 (zero without drift) and the fields B = F[:, m:] together, with their table in
        # C: the velocity at a point and the controls' replay (:mod:`native.replay`)
        f0 = (np.array([e.xreplace(sub) for e in geometry.f0], dtype=object)
              if geometry.f0 is not None else np.full(n, sp.Integer(0), dtype=object))
        seed.append(_source("velocity", "x", xs, [("f", f0), ("B", fields)],
                            native="native_velocity"))
    if geometry.mass is not None:  # M(q), for the check that it is positive definite
        seed.append(_source("mass", "x", xs, [("M", _array(geometry.mass.xreplace(sub)))]))
    parts = [
        "# generated by motionsketch_cli.backends.symbolic.codegen; do not edit",
        "import numpy",
        "",
        *seed,
        _source("F", "x", xs, [("F", F)]),
        _source("jet1", "x", xs, [("F", F), ("dF", dF)]),
        _source("jet2", "x", xs, [("F", F), ("dF", dF), ("ddF", ddF)]),
        _source("q", "x", xs, [("q", q)]),
        _source("barrier", "x", xs, [("b", b), ("db", db), ("ddb", ddb)]),
        _source("brackets", "x", xs, [("B", B)]),
        _source("guards", "x", xs, [("g", np.array(
            [sp.sympify(g).xreplace(sub) for g in guards], dtype=object
        ).reshape(len(guards)))]),
    ]
    return "\n".join(parts)
