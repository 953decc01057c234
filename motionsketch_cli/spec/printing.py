"""Arrays of sympy expressions -> the text of vectorised numpy functions (sympy only).

The generated code's one shape, shared by the sketch (:mod:`spec.sketch`) and the symbolic
backend's modules (:mod:`backends.symbolic.codegen`): every distinct non-zero expression of
the outputs is evaluated once, after ``sympy.cse``, into a table ``_u`` over the points
(slot 0 holds zero), and the outputs are gathered from it with constant index arrays.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.lazy import library

if TYPE_CHECKING:
    import sympy as sp
else:
    sp = library("sympy")
_numpy_printing = library("sympy.printing.numpy")


def numpy_printer() -> Any:
    """sympy's numpy printer as the generated code uses it (``numpy.`` qualified, no unknown
    function printed)."""
    return _numpy_printing.NumPyPrinter({"fully_qualified_modules": True,
                                         "allow_unknown_functions": False})


def slot_indices(outputs: Sequence[np.ndarray], slots: dict[sp.Expr, int]) -> list[np.ndarray]:
    """Index arrays into the table of distinct non-zero expressions (slot 0 is zero)."""
    indices = []
    for arr in outputs:
        idx = np.zeros(arr.shape, dtype=np.intp)
        for index in itertools.product(*map(range, arr.shape)):
            e = sp.sympify(arr[index])
            if e != 0:
                idx[index] = slots.setdefault(e, len(slots) + 1)
        indices.append(idx)
    return indices


def index_constant(name: str, idx: np.ndarray) -> str:
    """``name = numpy.array([...]).reshape(...)``: an index array of the generated code."""
    return (f"{name} = numpy.array({idx.ravel().tolist()!r}, dtype=numpy.intp)"
            f".reshape({idx.shape!r})")


def common_subexpressions(unique: Sequence[sp.Expr]) -> tuple[list, list]:
    """The common subexpressions of ``unique`` (``_c0``, ``_c1``, ...) and what is left."""
    return sp.cse(list(unique), symbols=sp.numbered_symbols("_c"), optimizations="basic")


def table_lines(arg: str, symbols: Sequence[sp.Symbol], unique: Sequence[sp.Expr],
                 signature: str, cse: tuple[list, list] | None = None) -> list[str]:
    """``def signature:`` up to the table ``_u`` of the ``unique`` expressions (cse'd, or
    ``cse`` given)."""
    printer = numpy_printer()
    replacements, reduced = common_subexpressions(unique) if cse is None else cse
    lines = [f"def {signature}:", f"    {arg} = numpy.asarray({arg}, dtype=float)",
             f"    _b = {arg}.shape[:-1]"]
    for i, sym in enumerate(symbols):
        lines.append(f"    {sym} = {arg}[..., {i}]")
    for sym, expr in replacements:
        lines.append(f"    {sym} = {printer.doprint(expr)}")
    lines.append(f"    _u = numpy.empty(_b + ({len(unique) + 1},))")
    lines.append("    _u[..., 0] = 0.0")
    for j, expr in enumerate(reduced, start=1):
        lines.append(f"    _u[..., {j}] = {printer.doprint(expr)}")
    return lines


def function_source(
    name: str, arg: str, symbols: Sequence[sp.Symbol], outputs: Sequence[tuple[str, np.ndarray]],
    native: str | None = None,
    table: Callable[[Sequence[sp.Symbol], tuple[list, list]], str | None] | None = None,
    shared: bool = True,
) -> str:
    """Source of ``def name(arg)`` returning arrays of sympy expressions, vectorised.

    ``outputs`` are (label, object ndarray of expressions); each is returned as
    a float array of shape ``arg.shape[:-1] + expr_array.shape``.  Each distinct
    expression is evaluated once into a buffer (slot 0 holds zero) and the
    outputs are gathered from it with constant index arrays, so symmetric
    entries (G_ij = G_ji, d_m d_l = d_l d_m) and zeros cost nothing.  With ``native``,
    also ``def native():`` returning the same table in C (``table(symbols, cse)``: the
    symbolic backend's C printer), its size and the index arrays, for :mod:`native`.
    Without ``shared`` the expressions are printed as they are, no common subexpressions
    taken out (a sketch's few: sympy's ``cse`` takes 28 ms on a 7-joint straight line).
    """
    slots: dict[sp.Expr, int] = {}
    indices = slot_indices([arr for _, arr in outputs], slots)
    labels = [label for label, _ in outputs]
    lines = [index_constant(f"_{name}_{label}", idx) for label, idx in zip(labels, indices,
                                                                       strict=True)]
    cse = common_subexpressions(list(slots)) if shared else ([], list(slots))
    lines += table_lines(arg, symbols, list(slots), f"{name}({arg})", cse)
    for label in labels:
        lines.append(f"    {label} = _u[..., _{name}_{label}]")
    lines.append(f"    return {', '.join(labels)}")
    text = table(symbols, cse) if native and table is not None else None
    if text is not None:
        gathers = ", ".join(f"_{name}_{label}" for label in labels)
        lines += ["", "", f"def {native}():",
                  f"    return ({text!r}, {len(slots) + 1}, {gathers})"]
    return "\n".join(lines) + "\n"
