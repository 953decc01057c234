"""The expression language of problem files: a whitelist walked over Python's ``ast``.

An expression is text such as ``L1*cos(th1) + L2*cos(th2) - x``.  It is parsed by
:func:`ast.parse` (which only parses) and the tree is walked here, node by node,
building sympy objects directly; user text never reaches ``sympify``,
``parse_expr``, ``eval`` or ``exec``.  The grammar::

    expr   := number | name | expr op expr | -expr | +expr | (expr)
            | function(expr [, expr])
    op     := + | - | * | / | **
    name   := a state, a parameter, ``t`` (in the sketch), ``pi`` or ``E``
    function := sin cos tan cot asin acos atan atan2 sinh cosh tanh exp log
                sqrt abs Abs sign

Anything else -- attributes, subscripts, strings, keywords, comparisons,
lambdas, comprehensions, unknown names or functions -- is refused with the
offending piece.  Size and cost are bounded *before* sympy computes anything
(:data:`MAX_LENGTH`, :data:`MAX_DEPTH`, :data:`MAX_NODES`): every constant
sub-expression is tracked as a float alongside its sympy form, so that a power
whose result would exceed :data:`MAX_LOG10` decimal orders (``9**9**9**9``, an
exponent tower, ``exp(exp(100))``) is refused instead of computed, and a
division by an expression that is identically zero (``1/(x - x)``,
``1/(sin(x)**2 + cos(x)**2 - 1)``) is refused instead of producing ``zoo``.
"""

from __future__ import annotations

import ast
import math
import random
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from motionsketch_cli.errors import shorten
from motionsketch_cli.lazy import library

if TYPE_CHECKING:
    import mpmath
    import sympy as sp
else:  # imported at first use: a problem from the compile cache is solved without them
    mpmath = library("mpmath")
    sp = library("sympy")

#: Longest expression text accepted (characters).
MAX_LENGTH = 10_000
#: Deepest nesting of operations, calls and parentheses in one expression.
MAX_DEPTH = 100
#: Most syntax-tree nodes (numbers, names, operations, calls) in one expression.
MAX_NODES = 2_000
#: Largest decimal order of any constant: |c| <= 10**MAX_LOG10 (a float's range is 1e308).
MAX_LOG10 = 300
#: Largest |exponent| of a constant power of an expression in the variables, e.g. x**32:
#: beyond, expanding the metric's products (degree 2 MAX_EXPONENT) gets slow.
MAX_EXPONENT = 32
#: A denominator smaller than this, relative to the sum of its terms' sizes, at every probe
#: point counts as identically zero.
ZERO_TOL = 1e-10

#: The functions of the language: name -> (sympy's function's name, allowed numbers of
#: arguments).
FUNCTIONS: dict[str, tuple[str, tuple[int, ...]]] = {
    "sin": ("sin", (1,)), "cos": ("cos", (1,)), "tan": ("tan", (1,)),
    "cot": ("cot", (1,)), "asin": ("asin", (1,)), "acos": ("acos", (1,)),
    "atan": ("atan", (1,)), "atan2": ("atan2", (2,)), "sinh": ("sinh", (1,)),
    "cosh": ("cosh", (1,)), "tanh": ("tanh", (1,)), "exp": ("exp", (1,)),
    "log": ("log", (1, 2)), "sqrt": ("sqrt", (1,)), "abs": ("Abs", (1,)),
    "Abs": ("Abs", (1,)), "sign": ("sign", (1,)),
}  # fmt: skip
#: The named constants of the language: name -> sympy's name.
CONSTANTS: dict[str, str] = {"pi": "pi", "E": "E"}
#: Every name an expression may use besides the problem's own (reserved for those).
RESERVED = frozenset(FUNCTIONS) | frozenset(CONSTANTS)

#: Largest argument of exp, sinh and cosh in a constant: exp(690) ~ 1e300.
_EXP_MAX = MAX_LOG10 * math.log(10)
_BINARY = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_CHAIN = {ast.Add: "sum", ast.Sub: "sum", ast.Mult: "product", ast.Div: "product"}
_REFUSED_OPS = {ast.BitXor: "`^` (write powers as `**`)", ast.FloorDiv: "`//`",
                ast.Mod: "`%`", ast.MatMult: "`@`", ast.BitAnd: "`&`", ast.BitOr: "`|`",
                ast.LShift: "`<<`", ast.RShift: "`>>`"}
_MATH: dict[str, Callable[..., float]] = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "cot": lambda a: 1 / math.tan(a),
    "asin": math.asin, "acos": math.acos, "atan": math.atan, "atan2": math.atan2,
    "sinh": math.sinh, "cosh": math.cosh, "tanh": math.tanh, "exp": math.exp,
    "log": lambda a, b=math.e: math.log(a) / math.log(b), "sqrt": math.sqrt, "abs": abs,
    "Abs": abs, "sign": lambda a: float((a > 0) - (a < 0)),
}  # fmt: skip


class ExpressionError(ValueError):
    """An expression that is not in the language, too large, or undefined.

    ``piece`` is the offending part of the text (the whole text if unknown).
    """

    def __init__(self, message: str, piece: str = "") -> None:
        super().__init__(message)
        self.message = message
        self.piece = piece


def parse(text: Any, names: Mapping[str, sp.Expr]) -> sp.Expr:
    """The sympy expression of ``text`` (a str, or an int or float from YAML).

    ``names`` maps the names the expression may use (states, parameters, ``t``)
    to sympy objects; :data:`FUNCTIONS` and :data:`CONSTANTS` are always known.

    Raises
    ------
    ExpressionError
        Naming what is wrong and the offending piece of ``text``.
    """
    if isinstance(text, bool) or not isinstance(text, (str, int, float)):
        raise ExpressionError(f"expected an expression, got {_kind(text)} `{_short(text)}`")
    if not isinstance(text, str):
        return _Walker(str(text), names).number(text, str(text))[0]
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"the expression has {len(text)} characters; at most "
                              f"{MAX_LENGTH} are accepted", _short(text))
    text = " ".join(text.split())  # an expression may span lines (a YAML block scalar)
    _check_brackets(text)
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse `{_short(text)}`: {exc.msg}", _short(text)) from None
    except (ValueError, RecursionError, MemoryError):
        raise ExpressionError(f"cannot parse `{_short(text)}`", _short(text)) from None
    try:
        expr, _ = _Walker(text, names).walk(tree.body, 1)
    except RecursionError:  # not reached within MAX_DEPTH; kept as a last line of defence
        raise ExpressionError(f"`{_short(text)}` is nested too deeply", _short(text)) from None
    return expr


def _check_brackets(text: str) -> None:
    """Refuse nesting beyond MAX_DEPTH before the parser sees it (it recurses)."""
    depth = deepest = 0
    for ch in text:
        if ch in "([{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in ")]}":
            depth -= 1
    if deepest > MAX_DEPTH:
        raise ExpressionError(f"brackets nested {deepest} deep; at most {MAX_DEPTH} levels are "
                              "accepted", _short(text))


def _kind(value: Any) -> str:
    return {list: "a list", dict: "a mapping", type(None): "nothing"}.get(
        type(value), type(value).__name__)


_short = shorten


class _Walker:
    """One walk over one expression's tree: (sympy expr, float value or None if not constant)."""

    def __init__(self, text: str, names: Mapping[str, sp.Expr]) -> None:
        self.text = text
        self.names = names
        self.nodes = 0

    def piece(self, node: ast.AST) -> str:
        return _short(ast.get_source_segment(self.text, node) or self.text)

    def fail(self, node: ast.AST, message: str) -> ExpressionError:
        return ExpressionError(message, self.piece(node))

    def count(self, node: ast.AST) -> None:
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise self.fail(node, f"the expression has more than {MAX_NODES} terms, names and "
                            "operations")

    def walk(self, node: ast.AST, depth: int) -> tuple[sp.Expr, float | None]:
        self.count(node)
        if depth > MAX_DEPTH:
            raise self.fail(node, f"operations nested more than {MAX_DEPTH} deep")
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            expr, value = self.walk(node.operand, depth + 1)
            if isinstance(node.op, ast.UAdd):
                return expr, value
            return -expr, None if value is None else -value
        if isinstance(node, ast.BinOp):
            return self.binary(node, depth)
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        raise self.fail(node, f"`{self.piece(node)}` is not allowed in an expression: use "
                        "numbers, names, + - * / ** and calls of "
                        f"{', '.join(sorted(FUNCTIONS))}")

    # ---- leaves ------------------------------------------------------------
    def constant(self, node: ast.Constant) -> tuple[sp.Expr, float | None]:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(node, f"`{self.piece(node)}` is not a number")
        mantissa = self.piece(node).lower().split("e")[0]
        if value == 0 and any(digit in mantissa for digit in "123456789"):
            raise self.fail(node, f"`{self.piece(node)}` underflows to 0; constants are "
                            f"limited to 1e-{MAX_LOG10} .. 1e{MAX_LOG10} (or 0)")
        return self.number(value, self.piece(node))

    def number(self, value: int | float, piece: str) -> tuple[sp.Expr, float]:
        as_float = literal(value, piece)
        return (sp.Integer(value) if isinstance(value, int) else sp.Float(value)), as_float

    def name(self, node: ast.Name) -> tuple[sp.Expr, float | None]:
        if node.id in self.names:
            expr = self.names[node.id]
            return expr, _value_of(expr)
        if node.id in CONSTANTS:
            value = getattr(sp, CONSTANTS[node.id])
            return value, float(value)
        if node.id in FUNCTIONS:
            raise self.fail(node, f"`{node.id}` is a function: call it, e.g. `{node.id}(x)`")
        known = ", ".join(self.names) or "none"
        raise self.fail(node, f"unknown symbol `{node.id}`; known: {known}")

    # ---- operations ----------------------------------------------------------
    def binary(self, node: ast.BinOp, depth: int) -> tuple[sp.Expr, float | None]:
        op = type(node.op)
        if op not in _BINARY:
            hint = _REFUSED_OPS.get(op, f"`{self.piece(node)}`")
            raise self.fail(node, f"{hint} is not allowed in an expression: use + - * / **")
        if op is ast.Pow:
            (a, va), (b, vb) = self.walk(node.left, depth + 1), self.walk(node.right, depth + 1)
            return self.power(node, a, va, b, vb)
        # a long sum or product is a left-leaning chain: walk its spine without recursing,
        # so that it costs nodes, not depth
        spine = [node]
        while (isinstance(spine[-1].left, ast.BinOp)
               and _CHAIN.get(type(spine[-1].left.op)) == _CHAIN[op]):
            spine.append(spine[-1].left)
            self.count(spine[-1])
        a, va = self.walk(spine[-1].left, depth + 1)
        for link in reversed(spine):
            a, va = self.combine(link, a, va, *self.walk(link.right, depth + 1))
        return a, va

    def combine(self, node: ast.BinOp, a: sp.Expr, va: float | None, b: sp.Expr,
                vb: float | None) -> tuple[sp.Expr, float | None]:
        """a op b for op in + - * / (the op of ``node``)."""
        op = type(node.op)
        if op is ast.Div:
            self.check_denominator(node.right, b, vb)
            expr = a / b
        else:
            expr = {ast.Add: a + b, ast.Sub: a - b, ast.Mult: a * b}[op]
        value = None
        if va is not None and vb is not None:
            value = {ast.Add: va + vb, ast.Sub: va - vb, ast.Mult: va * vb,
                     ast.Div: va / vb if vb else math.inf}[op]
        return self.result(node, expr, value)

    def power(self, node: ast.BinOp, a: sp.Expr, va: float | None, b: sp.Expr,
              vb: float | None) -> tuple[sp.Expr, float | None]:
        if vb is not None and va is None and abs(vb) > MAX_EXPONENT:
            raise self.fail(node, f"the exponent of `{self.piece(node)}` is {vb:.6g}; powers of "
                            f"expressions in the variables are limited to |exponent| <= "
                            f"{MAX_EXPONENT}")
        value = None
        if va is not None and vb is not None:
            if va == 0:
                if vb < 0:
                    raise self.fail(node, f"`{self.piece(node)}` divides by zero")
                value = 0.0 if vb > 0 else 1.0
            else:
                order = vb * math.log10(abs(va))
                if abs(order) > MAX_LOG10:
                    raise self.fail(node, f"`{self.piece(node)}` is about 10**{order:.3g}; "
                                    f"constants are limited to 1e{MAX_LOG10} (and "
                                    f"1e-{MAX_LOG10})")
                if a.is_Integer and b.is_Integer:  # exact: (-1)**(5**1) is -1, 2**5 is 32
                    value = float(sp.Rational(int(a)) ** int(b))
                elif va > 0:
                    value = va**vb
                # a negative base to a fractional power: sympy decides (complex: refused)
        elif vb is not None and vb < 0:
            self.check_denominator(node.left, a, va)
        return self.result(node, a**b, value)

    def call(self, node: ast.Call, depth: int) -> tuple[sp.Expr, float | None]:
        if not isinstance(node.func, ast.Name):
            raise self.fail(node, f"`{self.piece(node)}` is not allowed: only the functions "
                            f"{', '.join(sorted(FUNCTIONS))} can be called, by name")
        if node.func.id not in FUNCTIONS:
            raise self.fail(node, f"unknown function `{node.func.id}`; known: "
                            f"{', '.join(sorted(FUNCTIONS))}")
        name = node.func.id
        function_name, arities = FUNCTIONS[name]
        function = getattr(sp, function_name)
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise self.fail(node, f"`{name}` takes plain arguments, no keywords or `*`")
        if len(node.args) not in arities:
            wanted = " or ".join(map(str, arities))
            raise self.fail(node, f"`{name}` takes {wanted} argument(s), got {len(node.args)}")
        walked = [self.walk(arg, depth + 1) for arg in node.args]
        args = [a for a, _ in walked]
        values = [v for _, v in walked]
        value = None
        if all(v is not None for v in values):
            if name in ("exp", "sinh", "cosh") and abs(values[0]) > _EXP_MAX:
                raise self.fail(node, f"`{self.piece(node)}` exceeds 1e{MAX_LOG10}")
            try:
                value = float(_MATH[name](*values))
            except (ValueError, ZeroDivisionError, OverflowError):
                raise self.fail(node, f"`{self.piece(node)}` is undefined (not a finite real "
                                "number)") from None
        return self.result(node, function(*args), value)

    def result(self, node: ast.AST, expr: sp.Expr,
               value: float | None) -> tuple[sp.Expr, float | None]:
        """Refuse undefined, complex or too large results; else (expr, value).

        A result that sympy made constant although a variable went into it
        (``x - x + 1000``) gets its value here, so that the checks of constants
        apply to it too; numbers that sympy folded into a coefficient
        (``x*1e300*1e300``) and powers it merged (``(x**32)**32``) are checked as well.
        """
        if expr.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
            raise self.fail(node, f"`{self.piece(node)}` is undefined (a division by zero or "
                            "an infinite value)")
        if expr.has(sp.I):
            raise self.fail(node, f"`{self.piece(node)}` is not real")
        if value is None and not expr.free_symbols:
            value = _evaluate(expr)
            if value is None:
                raise self.fail(node, f"`{self.piece(node)}` is not a finite real number")
        if value is not None and not (math.isfinite(value) and _in_range(value)):
            raise self.fail(node, f"`{self.piece(node)}` is beyond the constants' range "
                            f"1e-{MAX_LOG10} .. 1e{MAX_LOG10}")
        why = _folded(expr)
        if why:
            raise self.fail(node, f"`{self.piece(node)}` {why}")
        return expr, value

    def check_denominator(self, node: ast.AST, den: sp.Expr, value: float | None) -> None:
        """Refuse a denominator that is identically zero (numerically, at probe points)."""
        if den == 0 or value == 0.0:
            raise self.fail(node, f"division by zero: `{self.piece(node)}` is zero")
        if value is not None or not den.free_symbols:
            return
        if _identically_zero(den):
            raise self.fail(node, f"division by zero: `{self.piece(node)}` is identically zero")


def plain_number(value: Any) -> bool:
    """Whether ``value`` is a number as YAML gives it (a float, or an int below 2^53: its
    float is the value :func:`parse` and its 17-digit evaluation give) rather than text."""
    return isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool)
                                        and abs(value) < 2**53)


def literal(value: int | float, piece: str) -> float:
    """The float of a number, checked as an expression's numbers are: finite, and 0 or
    within 1e-MAX_LOG10 .. 1e+MAX_LOG10 (:class:`ExpressionError` naming ``piece``
    otherwise); for a :func:`plain_number` the value of its parsed constant, without sympy."""
    try:
        as_float = float(value)
    except OverflowError:
        as_float = math.inf
    if not math.isfinite(as_float) or not _in_range(as_float):
        raise ExpressionError(f"`{piece}` is not a finite number from 1e-{MAX_LOG10} to "
                              f"1e{MAX_LOG10} (or 0)", piece)
    return as_float


def _in_range(value: float) -> bool:
    """0, or 1e-MAX_LOG10 <= |value| <= 1e+MAX_LOG10."""
    return value == 0 or 10.0**-MAX_LOG10 <= abs(value) <= 10.0**MAX_LOG10


def _evaluate(expr: sp.Expr) -> float | None:
    """The float value of a constant expression built from checked parts; None if it is not
    a finite real number."""
    try:
        value = complex(expr.evalf(20))
    except (TypeError, ValueError, OverflowError):
        return None
    return value.real if value.imag == 0 and math.isfinite(value.real) else None


def _log10(number: sp.Number) -> float:
    """log10 |number| (not 0) without converting a huge or tiny number to a float."""
    if number.is_Rational:  # math.log10 takes Python ints of any size
        return math.log10(abs(int(number.p))) - math.log10(int(number.q))
    return float(mpmath.log10(abs(mpmath.mpf(number._mpf_))))


def _folded(expr: sp.Expr) -> str | None:
    """Why the numbers sympy folded into ``expr`` (a coefficient, a merged power) are out of
    bounds, or None.  Looks two levels down: deeper ones were checked when they were built."""
    items = [expr, *expr.args]
    items += [c for a in expr.args if a.is_Mul or a.is_Pow for c in a.args]
    for item in items:
        if item.is_Number and item != 0 and abs(_log10(item)) > MAX_LOG10:
            return (f"folds to the number {shorten(item, 20)}, beyond the constants' range "
                    f"1e-{MAX_LOG10} .. 1e{MAX_LOG10}")
        if (item.is_Pow and item.exp.is_Number and item.base.free_symbols
                and abs(float(item.exp)) > MAX_EXPONENT):
            return (f"makes the power {shorten(item, 30)}; powers of expressions in the "
                    f"variables are limited to |exponent| <= {MAX_EXPONENT}")
    return None


def _value_of(expr: sp.Expr) -> float | None:
    """The float value of a constant name (a parameter), None for a variable."""
    if expr.free_symbols:
        return None
    try:
        return float(expr)
    except (TypeError, ValueError, OverflowError):
        return None


def _identically_zero(den: sp.Expr) -> bool:
    """Whether ``den`` vanishes at three probe points, relative to the size of its terms."""
    rng = random.Random(20170524)
    symbols = sorted(den.free_symbols, key=str)
    for _ in range(3):
        point = {s: rng.uniform(0.3, 1.7) for s in symbols}
        try:
            value = complex(den.evalf(15, subs=point))
            scale = _size(den, point)
        except (TypeError, ValueError, ZeroDivisionError, OverflowError):
            return False
        if not abs(value) <= ZERO_TOL * max(scale, 1e-300):
            return False
    return True


def _size(expr: sp.Expr, point: Mapping[sp.Symbol, float]) -> float:
    """|expr| with every sum replaced by the sum of its terms' sizes (a scale for zero tests)."""
    if isinstance(expr, sp.Add):
        return sum(_size(a, point) for a in expr.args)
    if isinstance(expr, sp.Mul):
        return math.prod(_size(a, point) for a in expr.args)
    return abs(complex(expr.evalf(15, subs=point)))


def guards(expr: sp.Expr) -> list[tuple[str, sp.Expr, str]]:
    """(kind, g, what) for every place where ``expr`` is undefined or not smooth.

    ``positive``: g > 0 is needed (log, sqrt, asin/acos, atan2); ``nonzero``: g
    must not vanish or change sign (denominators, tan, cot, abs, sign).
    """
    out = []
    for node in sp.preorder_traversal(expr):
        if isinstance(node, sp.tan):
            out.append(("nonzero", sp.cos(node.args[0]), f"{node} is undefined"))
        elif isinstance(node, sp.cot):
            out.append(("nonzero", sp.sin(node.args[0]), f"{node} is undefined"))
        elif isinstance(node, (sp.Abs, sp.sign)):
            out.append(("nonzero", node.args[0], f"{node} is not smooth"))
        elif isinstance(node, sp.log):
            out.append(("positive", node.args[0], f"{node} is undefined"))
        elif isinstance(node, (sp.asin, sp.acos)):
            out.append(("positive", 1 - node.args[0] ** 2, f"{node} is not smooth"))
        elif isinstance(node, sp.atan2):
            # zero exactly on the branch cut {y = 0, x <= 0}, where atan2(y, x) jumps by 2 pi
            y, x = node.args
            out.append(("positive", sp.sqrt(x**2 + y**2) + x,
                        f"{node} is undefined or jumps (its branch cut y = 0, x <= 0)"))
        elif isinstance(node, sp.Pow) and node.base.free_symbols:
            if not node.exp.is_integer:
                out.append(("positive", node.base, f"{node} is not smooth"))
            elif node.exp.is_negative:
                out.append(("nonzero", node.base, f"{node} divides by zero"))
    return out
