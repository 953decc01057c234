"""The expression language of problem files (:mod:`motionsketch_cli.expressions`).

What this file guards:

* **Meaning** -- every expression the shipped problems use is parsed into exactly the
  sympy object that ``sympy.parse_expr`` builds from the same (trusted) text, compared
  with ``sympy.srepr``; random expressions of the grammar agree with it too.
* **The whitelist** -- every construct outside the grammar (attributes, subscripts,
  strings, lambdas, comprehensions, conditionals, comparisons, boolean operators,
  f-strings, ``:=``, ``*``/keyword arguments, calls of non-names, unknown functions and
  names, ``^ // % @ & | << >> ~``, complex, bool, None, bytes, ...) raises
  :class:`ExpressionError` whose message names the offending piece.
* **Bounds** -- too long, too deep, too many nodes, exponent towers, huge or tiny
  constants and too large powers of variables are refused, each in well under a second,
  while a long sum (which costs nodes, not depth) is accepted.
* **Undefined values** -- divisions by (identically) zero, ``log(0)``, ``sqrt(-1)``,
  ``acos(2)``, ``atan2(0, 0)`` are refused; denominators that merely can vanish or are
  small are accepted.
* **YAML scalars** -- ints and floats are taken as they are; bool, None, lists,
  mappings, bytes and dates are refused.
* **Guards** -- :func:`expressions.guards` reports the domain conditions of tan, cot,
  log, sqrt, asin, acos, atan2, abs, sign and negative powers.

The section "Regressions" holds the bugs found while writing this file (constants folded
beyond 1e300 or below 1e-300, cancelled variables hiding bad constants, merged powers
beyond MAX_EXPONENT, inexact integer powers, atan2's branch cut, abs and sign in fields);
they were fixed in the package and must stay fixed.
"""

from __future__ import annotations

import datetime
import math
import time

import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sympy.parsing.sympy_parser import parse_expr

from motionsketch_cli.spec import expressions
from motionsketch_cli.spec.expressions import (
    MAX_DEPTH,
    MAX_EXPONENT,
    MAX_LENGTH,
    MAX_LOG10,
    MAX_NODES,
    ExpressionError,
    guards,
    parse,
)

from .conftest import SHIPPED_FILES

NAMES = ("x", "y", "t", "th1", "th2", "th3", "L1", "L2", "theta", "phi", "L", "x1", "x2", "xc",
         "yc", "r", "v", "w", "th", "x_dot", "y_dot", "th_dot", "q1", "q2", "m", "m1", "m2",
         "l", "g", "J")
SYMBOLS = {name: sp.Symbol(name, real=True) for name in NAMES}
x, y, t = SYMBOLS["x"], SYMBOLS["y"], SYMBOLS["t"]


def refused(text, names=None) -> ExpressionError:
    """The ExpressionError ``parse`` raises for ``text`` (fails if it accepts it)."""
    with pytest.raises(ExpressionError) as info:
        parse(text, SYMBOLS if names is None else names)
    return info.value


def trusted(text: str) -> sp.Expr:
    """What sympy's own parser makes of trusted ``text`` with the same symbols."""
    return parse_expr(text, local_dict={**SYMBOLS, "abs": sp.Abs, "Abs": sp.Abs})


def one_line(text: str) -> bool:
    return "\n" not in text and "\r" not in text


# --------------------------------------------------------------------------- meaning

#: Expressions of the shipped problems (problems/*.yaml) and of the language's corners.
SHIPPED = [
    # three_link_rail
    "cos(th1) + cos(th2) + cos(th3) - x", "sin(th1) + sin(th2) + sin(th3) - y", "y - 1",
    "3/2 + sqrt(1 - (1 - sqrt(3)/2)**2)", "1/2 + sqrt(1 - (1 - sqrt(3)/2)**2)", "pi/3",
    "2*pi/3", "asin(1 - sqrt(3)/2)",
    # panda_joints' bent sketch
    "1.2*t + 0.5*sin(pi*t)", "-0.5*t + 0.3*sin(2*pi*t)",
    "pi/2", "-pi/4", "pi/4", "-pi/4 + pi/2*t", "sqrt(2)/2", "1 - sqrt(2)/2",
    "1 + sqrt(2)/2", "1 - sqrt(2)/2 + sqrt(2)*t", "0.5*sin(pi*t)", "0.3*sin(2*pi*t)",
    "0.7*sin(pi*t)", "sin(2*pi*t)", "0.2*sin(2*pi*t)", "0.2*(1 - cos(2*pi*t))",
    "L1*cos(th1) + L2*cos(th2) - x", "L1*sin(th1) + L2*sin(th2) - y",
    "cos(th1) + cos(th2) - x", "(x - 1)**2 + (y)**2 - 1", "x - sqrt(2)/2",
    "L1*L2*sin(th1 - th2)", "-L2*sin(th2)", "-sin(theta)", "cos(theta)*tan(phi)/L",
    "sin(theta)*tan(phi)/L", "tan(phi)/L", "-x2", "x1", "(x - xc)**2 + (y - yc)**2 - r**2",
    "L1*sin(th1)", "cos(theta)", "sin(theta)",
    # panda_plane, panda_line
    "-3*pi/4",
    # systems with drift (issue 12): dynamic_unicycle, cart_pole, double_pendulum,
    # planar_quadrotor
    "v", "w", "x", "v*cos(theta)", "v*sin(theta)", "x_dot", "y_dot", "th_dot", "-g", "q1",
    "q2", "pi", "-pi/2", "-sin(th)/m", "cos(th)/m", "l/J", "-l/J", "(1 - cos(pi*t/2))/2",
    "2*(1 - cos(pi*t/2))/2", "pi/2*sin(pi*t/2)", "pi/4*sin(pi*t/2)", "-m2*g*l*cos(th)",
    "0.5*(m1 + m2)*x_dot**2 + m2*l*cos(th)*x_dot*th_dot + 0.5*m2*l**2*th_dot**2",
    "1.5 + cos(q2)", "0.25 + 0.5*cos(q2)", "g*(1.5*sin(q1) + 0.5*sin(q1 + q2))",
    "pi/4*(1 - cos(pi*t))", "pi**2/4*sin(pi*t)",
]  # fmt: skip
CORNERS = [
    "atan2(y, x)", "log(x, 2)", "log(x)", "abs(x)", "Abs(x)", "sign(x)", "exp(x)", "E**x",
    "2**-3", "(-2)**3", "-2**2", "-x**2", "x**2**3", "x**-1", "x**0.5", "x**(1/2)", "1e3*x",
    "1E3", "2.5e-3", "0.1", "1/3", "x/y/2", "2*x*3", "x - y - t", "1/(x - 1)", "+x", "--x",
    "1_000", "0x10", "123456789012345678901234567890", "asin(x) + acos(y) + atan(t)",
    "sinh(x) + cosh(y) + tanh(t)", "cot(x) + tan(y)", "sqrt(x**2 + y**2)", "(x\n + 1)",
    "sin(x,)",
]  # fmt: skip


@pytest.mark.parametrize("text", SHIPPED + CORNERS)
def test_parse_builds_what_sympy_builds(text):
    assert sp.srepr(parse(text, SYMBOLS)) == sp.srepr(trusted(text))


def test_the_shipped_list_covers_the_shipped_problems(problems_dir):
    """Guard against the list above going stale: each shipped expression is listed."""
    import yaml

    found = set()

    def walk(node):
        if isinstance(node, dict):
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)
        elif isinstance(node, str):
            found.add(node)

    for path in SHIPPED_FILES:
        data = yaml.safe_load(path.read_text())
        for key in ("parameters", "constraints", "vector_fields", "start", "goal", "sketch",
                    "drift", "mechanics"):
            value = data.get(key)
            if key == "goal" and isinstance(value, dict) and "move" in value:
                value = value["move"].get("by")  # a robot's goal: its frame is a name
            walk(value)
    assert found and found <= set(SHIPPED), sorted(found - set(SHIPPED))


def test_names_map_to_the_given_objects():
    a = sp.Symbol("a", positive=True)
    assert parse("a + 1", {"a": a}) == a + 1
    # a parameter is a constant: its value enters the constant checks
    assert parse("L/2", {"L": sp.Integer(3)}) == sp.Rational(3, 2)
    assert refused("1/(L - 3)", {"L": sp.Integer(3)}).piece == "L - 3"
    assert parse("pi + E", {}) == sp.pi + sp.E


# random expressions of the grammar: parse agrees with sympy (or refuses, never crashes)
_LEAF = st.one_of(
    st.sampled_from(["x", "y", "t", "pi", "E"]),
    st.integers(0, 50).map(str),
    st.floats(0.01, 100, allow_nan=False).map(lambda v: f"{v:.3g}"),
)


def _node(children):
    unary = st.sampled_from(["sin", "cos", "atan", "exp", "tanh", "sqrt", "abs", "-", "+"])
    binary = st.sampled_from(["+", "-", "*", "/"])
    return st.one_of(
        st.tuples(unary, children).map(lambda p: f"{p[0]}({p[1]})"),
        st.tuples(children, binary, children).map(lambda p: f"({p[0]} {p[1]} {p[2]})"),
        st.tuples(children, st.integers(-4, 4)).map(lambda p: f"({p[0]})**{p[1]}"),
        st.tuples(children, children).map(lambda p: f"atan2({p[0]}, {p[1]})"),
    )


GRAMMAR = st.recursive(_LEAF, _node, max_leaves=12)


@pytest.mark.slow
@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(GRAMMAR)
def test_random_expressions_agree_with_sympy(text):
    try:
        ours = parse(text, SYMBOLS)
    except ExpressionError as exc:
        assert exc.piece and one_line(exc.message)
        return
    theirs = trusted(text)
    assert sp.srepr(ours) == sp.srepr(theirs)
    assert not ours.has(sp.zoo, sp.nan, sp.oo, -sp.oo, sp.I)


# --------------------------------------------------------------------------- whitelist

#: (text, the piece the error must report, words the message must contain)
REFUSED = [
    ("x + y.real", "y.real", "`y.real` is not allowed"),
    ("x + y.__class__", "y.__class__", "`y.__class__`"),
    ("x + y[0]", "y[0]", "`y[0]` is not allowed"),
    ("x + 'a'", "'a'", "`'a'` is not a number"),
    ('x + "open(1)"', '"open(1)"', "not a number"),
    ("sin('open(\"MARK\",\"w\")')", "'open(\"MARK\",\"w\")'", "not a number"),
    ("x + (lambda: 1)", "lambda: 1", "`lambda: 1` is not allowed"),
    ("x + [a for a in y]", "[a for a in y]", "is not allowed"),
    ("x + {a for a in y}", "{a for a in y}", "is not allowed"),
    ("x + {a: 1 for a in y}", "{a: 1 for a in y}", "is not allowed"),
    ("x + (a for a in y)", "(a for a in y)", "is not allowed"),
    ("(a for a in [1]).gi_frame.f_globals", "(a for a in [1]).gi_frame.f_globals",
     "is not allowed"),
    ("x + (y if t else 1)", "y if t else 1", "`y if t else 1` is not allowed"),
    ("x + (y < 1)", "y < 1", "`y < 1` is not allowed"),
    ("x + (y == 1)", "y == 1", "`y == 1` is not allowed"),
    ("x + (y < t < 1)", "y < t < 1", "is not allowed"),
    ("x + (y and t)", "y and t", "`y and t` is not allowed"),
    ("x + (y or t)", "y or t", "`y or t` is not allowed"),
    ("x + (not y)", "not y", "`not y` is not allowed"),
    ("x + f'{y}'", "f'{y}'", "is not allowed"),
    ("x + (y := 1)", "y := 1", "`y := 1` is not allowed"),
    ("x + sin(*y)", "sin(*y)", "no keywords or `*`"),
    ("x + sin(y=1)", "sin(y=1)", "no keywords or `*`"),
    ("x + sin(**y)", "sin(**y)", "no keywords or `*`"),
    ("x + sin(y)(1)", "sin(y)(1)", "`sin(y)(1)` is not allowed"),
    ("x + (lambda: 1)()", "(lambda: 1)()", "is not allowed"),
    ("().__class__.__bases__[0].__subclasses__()", "().__class__.__bases__[0].__subclasses__()",
     "is not allowed"),
    ("x + y(1)", "y(1)", "unknown function `y`"),
    ("x + foo(y)", "foo(y)", "unknown function `foo`"),
    ("__import__('os').system('touch MARK')", "__import__('os').system('touch MARK')",
     "is not allowed"),
    ("x + eval('1')", "eval('1')", "unknown function `eval`"),
    ("x + exec('1')", "exec('1')", "unknown function `exec`"),
    ("x + open('MARK', 'w')", "open('MARK', 'w')", "unknown function `open`"),
    ("x + z", "z", "unknown symbol `z`"),
    ("x + __builtins__", "__builtins__", "unknown symbol `__builtins__`"),
    ("x + sin", "sin", "`sin` is a function"),
    ("x + sin(y, t)", "sin(y, t)", "`sin` takes 1 argument(s), got 2"),
    ("x + atan2(y)", "atan2(y)", "`atan2` takes 2 argument(s), got 1"),
    ("x + log(y, 2, 3)", "log(y, 2, 3)", "`log` takes 1 or 2 argument(s), got 3"),
    ("x * y ^ 2", "x * y ^ 2", "`^` (write powers as `**`)"),
    ("x + y // 2", "y // 2", "`//` is not allowed"),
    ("x + y % 2", "y % 2", "`%` is not allowed"),
    ("x + y @ t", "y @ t", "`@` is not allowed"),
    ("x * y & t", "x * y & t", "`&` is not allowed"),
    ("x * y | t", "x * y | t", "`|` is not allowed"),
    ("x + (y << 1)", "y << 1", "`<<` is not allowed"),
    ("x + (y >> 1)", "y >> 1", "`>>` is not allowed"),
    ("x + ~y", "~y", "`~y` is not allowed"),
    ("x + 1j", "1j", "`1j` is not a number"),
    ("x + 2 * 3j", "3j", "`3j` is not a number"),
    ("x + True", "True", "`True` is not a number"),
    ("x + False", "False", "`False` is not a number"),
    ("x + None", "None", "`None` is not a number"),
    ("x + b'y'", "b'y'", "`b'y'` is not a number"),
    ("x + ...", "...", "`...` is not a number"),
    ("x + (1, 2)", "(1, 2)", "`(1, 2)` is not allowed"),
    ("x + [1]", "[1]", "`[1]` is not allowed"),
    ("x + {1: 2}", "{1: 2}", "`{1: 2}` is not allowed"),
    ("x + {1}", "{1}", "`{1}` is not allowed"),
]  # fmt: skip


@pytest.mark.parametrize(("text", "piece", "words"), REFUSED, ids=[r[0] for r in REFUSED])
def test_constructs_outside_the_language_are_refused_with_their_piece(text, piece, words):
    exc = refused(text)
    assert exc.piece == piece
    assert words in exc.message
    assert one_line(exc.message)


@pytest.mark.parametrize(
    "text",
    ["", "   ", "# only a comment", "x +", "*x", "import os", "x; y", "yield x", "await x",
     "x = 1", "lambda", "\x00", "x\x00", "x +\n", "sin(x", "x)"],
)
def test_text_that_is_not_one_expression_is_refused(text):
    exc = refused(text)
    assert exc.message


def test_an_expression_may_span_lines():
    """A YAML block scalar keeps its line breaks: they are whitespace in an expression."""
    assert parse("x\n+ 1", SYMBOLS) == x + 1
    assert parse("  sin(x) +\n  cos(y)\n", SYMBOLS) == sp.sin(x) + sp.cos(y)
    assert parse("x +\r\n\ty", SYMBOLS) == x + y


def test_an_unknown_symbol_lists_the_known_ones():
    exc = refused("x + q", {"x": x, "y": y})
    assert "unknown symbol `q`; known: x, y" == exc.message


def test_a_refusal_over_several_lines_is_one_line():
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.errors import ProblemValueError

    from .conftest import SMALL_ARM

    text = SMALL_ARM.replace("- sin(th1) + sin(th2) - y", '- "(sin(th1).\\nreal)"')
    with pytest.raises(ProblemValueError) as info:
        problem_from_text(text, "p.yaml")
    assert one_line(info.value.message) and one_line(str(info.value))
    assert "real" in str(info.value) and info.value.field == "constraints.holonomic[1]"


# --------------------------------------------------------------------------- bounds


def refused_quickly(text, names=None, seconds=1.0) -> ExpressionError:
    begin = time.perf_counter()
    try:
        exc = refused(text, names)
    finally:
        elapsed = time.perf_counter() - begin
    assert elapsed < seconds, f"took {elapsed:.2f} s"
    return exc


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("x" * (MAX_LENGTH + 1), f"at most {MAX_LENGTH}"),
        ("x + " * (MAX_LENGTH // 4) + "x", f"at most {MAX_LENGTH}"),
        ("(" * (MAX_DEPTH + 1) + "x" + ")" * (MAX_DEPTH + 1), "nested"),
        ("[" * 500, "nested"),
        ("[" * 10_000, "nested"),
        ("sin(" * (MAX_DEPTH + 1) + "x" + ")" * (MAX_DEPTH + 1), "nested"),
        ("sin(" * MAX_DEPTH + "x" + ")" * MAX_DEPTH, "nested"),
        ("-" * (MAX_DEPTH + 1) + "x", "nested"),
        ("- " * (MAX_DEPTH + 1) + "x", "nested"),
        ("+" * (MAX_DEPTH + 1) + "x", "nested"),
        ("-" * 5_000 + "x", "cannot parse"),
        ("x" + "**x" * (MAX_DEPTH + 1), "nested"),
        ("x" + "**x" * 3_000, "cannot parse"),
        ("x" + "+(x" * (MAX_DEPTH + 1) + ")" * (MAX_DEPTH + 1), "nested"),
        ("x" + " + x" * MAX_NODES, f"more than {MAX_NODES}"),
        ("x" + "*x" * MAX_NODES, f"more than {MAX_NODES}"),
        ("x" + "/x" * MAX_NODES, f"more than {MAX_NODES}"),
        ("1" + "*1" * MAX_NODES, f"more than {MAX_NODES}"),
        ("9**9**9**9", f"1e{MAX_LOG10}"),
        ("2**2**2**2**2", f"1e{MAX_LOG10}"),
        ("x + 9**9**9**9", f"1e{MAX_LOG10}"),
        ("(-9)**9**9", "`(-9)**9**9`"),
        ("10**400", f"1e{MAX_LOG10}"),
        (f"10**{MAX_LOG10 + 1}", f"1e{MAX_LOG10}"),
        ("-10**400", f"1e{MAX_LOG10}"),
        ("10**-400", f"1e-{MAX_LOG10}"),
        ("2**-1074", f"1e-{MAX_LOG10}"),
        ("1e300**2", f"1e{MAX_LOG10}"),
        ("pi**1000", f"1e{MAX_LOG10}"),
        ("E**1000", f"1e{MAX_LOG10}"),
        ("exp(1000)", f"1e{MAX_LOG10}"),
        ("x*exp(1000)", f"1e{MAX_LOG10}"),
        ("exp(exp(100))", f"1e{MAX_LOG10}"),
        ("sinh(1000)", f"1e{MAX_LOG10}"),
        ("cosh(-1000)", f"1e{MAX_LOG10}"),
        ("1e300*1e300", f"1e{MAX_LOG10}"),
        ("1e200*1e200*x", f"1e{MAX_LOG10}"),
        ("1e300 + 1e300", f"1e{MAX_LOG10}"),
        ("1e309", f"1e{MAX_LOG10}"),
        ("1e301", f"1e{MAX_LOG10}"),
        (f"x**{MAX_EXPONENT + 1}", f"|exponent| <= {MAX_EXPONENT}"),
        (f"x**-{MAX_EXPONENT + 1}", f"|exponent| <= {MAX_EXPONENT}"),
        (f"x**{MAX_EXPONENT}.5", f"|exponent| <= {MAX_EXPONENT}"),
        ("(x + 1)**(2**5 + 1)", f"|exponent| <= {MAX_EXPONENT}"),
        ("exp(x)**1000", f"|exponent| <= {MAX_EXPONENT}"),
        ("x**1e300", f"|exponent| <= {MAX_EXPONENT}"),
        ("x**(10**400)", f"1e{MAX_LOG10}"),
        ("x**9**9**9", f"1e{MAX_LOG10}"),
    ],
)
def test_costly_expressions_are_refused_quickly(text, words):
    exc = refused_quickly(text)
    assert words in exc.message
    assert one_line(exc.message)


def test_the_limits_are_inclusive():
    assert parse("(" * MAX_DEPTH + "x" + ")" * MAX_DEPTH, SYMBOLS) == x
    assert parse("-" * (MAX_DEPTH - 1) + "x", SYMBOLS) == -x
    assert parse(f"x**{MAX_EXPONENT}", SYMBOLS) == x**MAX_EXPONENT
    assert parse(f"x**-{MAX_EXPONENT}", SYMBOLS) == x**-MAX_EXPONENT
    assert parse(f"10**{MAX_LOG10}", SYMBOLS) == sp.Integer(10) ** MAX_LOG10
    assert parse("exp(690)", SYMBOLS) == sp.exp(690)
    assert parse("2**2**2**2", SYMBOLS) == 65536
    padded = " " * (MAX_LENGTH - 1) + "x"
    assert len(padded) == MAX_LENGTH and parse(padded, SYMBOLS) == x


@pytest.mark.slow
def test_a_long_sum_costs_nodes_not_depth():
    # hundreds of terms, far beyond MAX_DEPTH: a chain of + or * is one level, not one a term
    assert parse("x" + " + x" * 899, SYMBOLS) == 900 * x
    assert parse(" + ".join(f"{i}*x**{i % 5}" for i in range(300)), SYMBOLS).is_polynomial(x)
    assert parse("x" + " - y" * 500 + " * t" * 30, SYMBOLS).has(t)
    assert parse("x" + " - y" * 900 + " * t * x" * 15, SYMBOLS).has(t)


# --------------------------------------------------------------------------- regressions
# Bugs found while writing this file, fixed in the package since.


@pytest.mark.parametrize("text", ["x*1e300*1e300", "1e300*x*1e300", "(x - x + 1e300)*1e300",
                                  "((x - x + 10)**32)**32", "x/1e-300/1e-300"])
def test_constants_folded_around_a_variable_are_bounded(text):
    """The 1e300 bound once held only for wholly constant sub-expressions."""
    refused_quickly(text)


@pytest.mark.parametrize("text", ["1e-301", "1e-300*1e-300", "1e-300/10", "x*1e-301"])
def test_tiny_constants_are_refused(text):
    """README: |c| >= 1e-300 unless 0; once only powers were checked against it."""
    refused_quickly(text)


def test_zero_and_the_extreme_constants_are_accepted():
    assert parse("0.0*x", SYMBOLS) == 0
    assert parse("1e-300", SYMBOLS) == sp.Float(1e-300)
    assert parse("1e300*x", SYMBOLS) == sp.Float(1e300) * x
    assert parse("1.5e-300*x", SYMBOLS) == sp.Float(1.5e-300) * x


@pytest.mark.parametrize("text", ["1e-300*x", "1.4e-300*x", "x*1e-300", "x/1e300", "1e-300/x"])
def test_the_smallest_constants_are_accepted_as_coefficients(text):
    assert parse(text, SYMBOLS).free_symbols == {x}


@pytest.mark.parametrize("text", ["exp(x - x + 1000)", "asin(x - x + 2)", "acos(t - t + 2)",
                                  "exp(exp(x - x + 100))", "log(t - t - 1)"])
def test_cancelled_variables_do_not_hide_bad_constants(text):
    """A variable that sympy cancels once exempted its sub-expression from the checks."""
    refused_quickly(text)


@pytest.mark.parametrize("text", ["(x**32)**32", "((x**32)**32)**32", "x**(x - x + 1000)",
                                  "x**(t - t + 10**9)", "(x**-32)**2"])
def test_powers_of_variables_are_bounded_after_folding(text):
    """MAX_EXPONENT once bounded the literal exponent of one power only."""
    refused_quickly(text)


@pytest.mark.parametrize(
    ("text", "expected"),
    [("(-1)**(5**1)", sp.Integer(-1)), ("(-1)**(2**3)", sp.Integer(1)),
     ("(-2)**(3**3)", sp.Integer(-2) ** 27), ("x**(2**5)", x**32), ("(-9)**(2**0)", -9)],
)
def test_integer_powers_of_constants_are_exact(text, expected):
    """The float shadow of b**c was once 10**(c*log10 b): 5**1 was 4.999999999999999."""
    assert parse(text, SYMBOLS) == expected


def test_a_power_tower_behind_cancelled_variables_is_refused_quickly():
    """(t - t + 9)**(t - t + 9**7) once made sympy compute 4.6 million digits (3 s)."""
    refused_quickly("(t - t + 9)**(t - t + 9**7)")
    refused_quickly("(t - t + 9)**(t - t + 9**8)")


# --------------------------------------------------------------------------- undefined


@pytest.mark.parametrize(
    ("text", "piece"),
    [
        ("1/0", "0"),
        ("x/0.0", "0.0"),
        ("1/(x-x)", "x-x"),
        ("1/(pi - pi)", "pi - pi"),
        ("0**-1", "0**-1"),
        ("0.0**-2", "0.0**-2"),
        ("(x - x)**-1", "x - x"),
        ("log(0)", "log(0)"),
        ("log(-1)", "log(-1)"),
        ("log(2, 1)", "log(2, 1)"),
        ("log(x - x)", "log(x - x)"),
        ("sqrt(-1)", "sqrt(-1)"),
        ("(-1)**0.5", "(-1)**0.5"),
        ("(-8)**(1/3)", "(-8)**(1/3)"),
        ("acos(2)", "acos(2)"),
        ("asin(-1.5)", "asin(-1.5)"),
        ("atan2(0, 0)", "atan2(0, 0)"),
        ("atan2(x - x, 0)", "atan2(x - x, 0)"),
        ("tan(pi/2)", "tan(pi/2)"),
        ("cot(0)", "cot(0)"),
        ("1/(sin(x)**2 + cos(x)**2 - 1)", "sin(x)**2 + cos(x)**2 - 1"),
        ("(sin(x)**2 + cos(x)**2 - 1)**-1", "sin(x)**2 + cos(x)**2 - 1"),
        ("1/((x + 1)**2 - x**2 - 2*x - 1)", "(x + 1)**2 - x**2 - 2*x - 1"),
        ("1/(log(x*y) - log(x) - log(y))", "log(x*y) - log(x) - log(y)"),
        ("1/(exp(x) - exp(x))", "exp(x) - exp(x)"),
        ("1/sign(x - x)", "sign(x - x)"),
        ("1/abs(0)", "abs(0)"),
    ],
)
def test_undefined_values_are_refused(text, piece):
    """``piece`` is the offending part, or lies within the part the error reports."""
    exc = refused_quickly(text)
    assert piece in exc.piece and exc.piece in text
    assert exc.piece in exc.message
    assert any(w in exc.message for w in ("zero", "undefined", "not real", "not a real",
                                          "not a finite real"))


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("1/(x - 1)", 1 / (x - 1)),
        ("1/(1e-13*x)", sp.Float(1e13) / x),
        ("1/(1e-12*x + 1e-12)", 1 / (sp.Float(1e-12) * x + sp.Float(1e-12))),
        ("1/x**2", x**-2),
        ("1/sin(x)", 1 / sp.sin(x)),
        ("log(x)", sp.log(x)),
        ("sqrt(x)", sp.sqrt(x)),
        ("atan2(y, x)", sp.atan2(y, x)),
        ("1/(x - y)", 1 / (x - y)),
        ("0**0", sp.Integer(1)),
        ("log(x - x + 1)", sp.Integer(0)),
    ],
)
def test_denominators_that_merely_can_vanish_are_accepted(text, expected):
    assert parse(text, SYMBOLS) == expected


# --------------------------------------------------------------------------- YAML values


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (3, sp.Integer(3)),
        (-7, sp.Integer(-7)),
        (0, sp.Integer(0)),
        (10**300, sp.Integer(10) ** 300),
        (2.5, sp.Float(2.5)),
        (-0.0, sp.Float(-0.0)),
        (1e-13, sp.Float(1e-13)),
        (1e300, sp.Float(1e300)),
    ],
)
def test_numbers_from_yaml_are_taken_as_they_are(value, expected):
    result = parse(value, SYMBOLS)
    assert sp.srepr(result) == sp.srepr(expected)
    assert float(result) == float(value)


@pytest.mark.parametrize(
    "value",
    [True, False, None, [], [1, 2], {}, {"a": 1}, b"x", bytearray(b"1"),
     datetime.date(2001, 12, 14), datetime.datetime(2001, 12, 14, 1, 2, 3), 1j, math.nan,
     math.inf, -math.inf, 1e301, 10**301, -(10**400), object()],
    # the same ids in every process (pytest-xdist compares them): an object's repr has its address
    ids=lambda value: type(value).__name__ if type(value) is object else repr(value),
)
def test_other_yaml_values_are_refused(value):
    exc = refused_quickly(value)
    assert one_line(exc.message)


def test_a_refused_yaml_value_is_described():
    assert refused([1, 2]).message == "expected an expression, got a list `[1, 2]`"
    assert refused({"a": 1}).message == "expected an expression, got a mapping `{'a': 1}`"
    assert refused(None).message == "expected an expression, got nothing `None`"
    assert "bool" in refused(True).message


# --------------------------------------------------------------------------- guards


def kinds(expr: sp.Expr) -> set[tuple[str, sp.Expr]]:
    """The guards of ``expr`` on the variables (constant ones, like log(2)'s, left out)."""
    return {(kind, sp.simplify(g)) for kind, g, _ in guards(expr) if sp.sympify(g).free_symbols}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("tan(x)", {("nonzero", sp.cos(x))}),
        ("cot(x)", {("nonzero", sp.sin(x))}),
        ("log(x)", {("positive", x)}),
        ("log(x, 2)", {("positive", x)}),
        ("sqrt(x)", {("positive", x)}),
        ("x**(1/3)", {("positive", x)}),
        ("x**0.5", {("positive", x)}),
        ("asin(x)", {("positive", 1 - x**2)}),
        ("acos(x)", {("positive", 1 - x**2)}),
        ("abs(x)", {("nonzero", x)}),
        ("Abs(x - 1)", {("nonzero", x - 1)}),
        ("sign(x)", {("nonzero", x)}),
        ("1/x", {("nonzero", x)}),
        ("x**-3", {("nonzero", x)}),
        ("1/(x - 1)**2", {("nonzero", x - 1)}),
        ("sin(x) + x**2 + exp(x) + atan(x) + cosh(x)", set()),
        ("2**x", set()),
        ("1/(x**2 + 1)", {("nonzero", x**2 + 1)}),
    ],
)
def test_guards_find_the_domain_conditions(text, expected):
    assert kinds(parse(text, SYMBOLS)) == expected


def test_guards_of_nested_functions_are_all_found():
    expr = parse("log(tan(x)) + sqrt(1/(y - 1))", SYMBOLS)
    found = kinds(expr)
    assert ("positive", sp.tan(x)) in found
    assert ("nonzero", sp.cos(x)) in found
    assert any(kind == "positive" and g.has(y) for kind, g in found)
    for kind, _, what in guards(expr):
        assert kind in ("positive", "nonzero") and what


def test_guards_of_constants_hold():
    found = guards(parse("log(2) + sqrt(3) + 1/pi + tan(1) + 2**x", SYMBOLS))
    assert found, "log(2) and tan(1) give (constant) guards"
    for kind, g, _ in found:
        assert not sp.sympify(g).free_symbols
        assert float(g) > 0 if kind == "positive" else float(g) != 0


def test_the_guard_of_atan2_excludes_its_branch_cut():
    """atan2(y, x) is smooth off the half-line {y = 0, x <= 0}; there it jumps by 2 pi."""
    import numpy as np

    from motionsketch_cli.spec.sections import guard_violated

    (kind, g, _), = guards(parse("atan2(y, x)", SYMBOLS))
    f = sp.lambdify((x, y), g, "numpy")
    smooth = [(1, 0), (2, -1), (-1, 1e-3), (-1, -1e-3), (0, 1), (0, -2), (1e-9, 0)]
    cut = [(0, 0), (-1, 0), (-3, 0)]
    for px, py in smooth:
        assert not guard_violated(kind, np.array([f(px, py)], dtype=float)).any(), (px, py)
    for px, py in cut:
        assert guard_violated(kind, np.array([f(px, py)], dtype=float)).all(), (px, py)


def test_a_sketch_across_the_branch_cut_of_atan2_is_refused():
    """Such a sketch was once accepted as smooth although it jumps by 2 pi."""
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.errors import ProblemValueError

    text = ('state: [a]\nstart: ["atan2(-1, -2)"]\ngoal: ["atan2(1, -2)"]\n'
            'sketch: {a: "atan2(2*t - 1, -2)"}\n')
    with pytest.raises(ProblemValueError, match="not smooth"):
        problem_from_text(text, "p.yaml")


def test_a_sketch_through_a_guard_is_refused():
    """The guards are used: a sign change of sign()'s argument makes a sketch not smooth."""
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.errors import ProblemValueError

    text = "state: [a]\nstart: [-1.1]\ngoal: [1.1]\nsketch: {a: 2*t - 1 + 0.1*sign(t - 0.5)}\n"
    with pytest.raises(ProblemValueError, match="not smooth"):
        problem_from_text(text, "p.yaml")


@pytest.mark.parametrize("entry", ["abs(theta + 2)", "sign(theta + 2)"])
def test_abs_and_sign_compile_where_smooth(problems_dir, entry):
    """A field with abs or sign once never compiled (codegen could not print sign's
    derivative), even where it is smooth."""
    from motionsketch_cli import problem_from_text
    from motionsketch_cli.load import compile_problem

    text = (problems_dir / "unicycle_parallel_park.yaml").read_text()
    text = text.replace("v: [cos(theta), sin(theta), 0]", f"v: [cos(theta), sin(theta), "
                        f"0*{entry}]").replace("w: [0, 0, 1]", f"w: [0, 0, {entry}]")
    compile_problem(problem_from_text(text, "p.yaml"))


def test_module_constants_are_consistent():
    assert expressions.RESERVED == frozenset(expressions.FUNCTIONS) | {"pi", "E"}
    from motionsketch_cli.spec.sections import RESERVED

    assert RESERVED == expressions.RESERVED
