"""The sketch's generated code (:meth:`spec.sketch.Sketch.from_expressions`): a straight line
of plain floats, a + b t, is printed without sympy's common subexpressions and gives the very
numbers that the printing through ``cse`` gives (random lines, and the cases cse would
factor: equal sizes, rationals, symbolic constants, which keep ``cse``); every shipped
problem's sketch is the same to the bit either way."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from motionsketch_cli import load_problem
from motionsketch_cli.spec import sketch as module
from motionsketch_cli.spec.printing import function_source

from .conftest import PROBLEMS

T = np.concatenate([np.linspace(0.0, 1.0, 257), np.random.default_rng(0).random(256)])
t = sp.Symbol("t", real=True)


def _with_cse(expressions) -> module.Sketch:
    """The sketch as it was always printed: through cse."""
    tt = sp.Symbol("t_")
    values = np.array([sp.sympify(e).xreplace({t: tt}) for e in expressions], dtype=object)
    return module.Sketch("import numpy\n" + function_source(
        module.FUNCTION, "t", [tt], [("v", values)]).replace(
        "t = numpy.asarray(t, dtype=float)", "t = numpy.asarray(t, dtype=float)[..., None]"))


finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(finite, finite), min_size=1, max_size=8))
def test_a_straight_line_of_floats_is_the_same_without_cse(lines):
    expressions = [sp.Float(a) + sp.Float(b) * t for a, b in lines]
    np.testing.assert_array_equal(module.Sketch.from_expressions(expressions)(T),
                                  _with_cse(expressions)(T))


@pytest.mark.parametrize("expression, plain", [
    ("0.25 + 3.1*t", True), ("-1.5*t", True), ("0.7", True), ("t", True),
    ("1.0471975511966*t + 1.0471975511966", False),  # cse factors equal sizes
    ("1/2 + t/4", False), ("-pi/4 + pi/2*t", False), ("1 - sqrt(2)/2 + sqrt(2)*t", False),
    ("sin(t)", False), ("0.5 + t**2", False),
])
def test_which_expressions_are_printed_plain(expression, plain):
    e = sp.sympify(expression, locals={"t": t})
    assert module._plain_line(e, t) is plain
    np.testing.assert_array_equal(module.Sketch.from_expressions([e])(T), _with_cse([e])(T))


@pytest.mark.parametrize("path", sorted(p for p in PROBLEMS.glob("*.yaml")
                                        if not p.name.endswith(".scene.yaml")),
                         ids=lambda p: p.stem)
def test_every_shipped_sketch_is_the_same_to_the_bit(path, monkeypatch):
    if path.stem.startswith(("panda", "double_pendulum_urdf")):
        pytest.importorskip("pinocchio")
        pytest.importorskip("example_robot_data")
    made = []
    build = module.Sketch.from_expressions.__func__

    def both(cls, expressions):
        made.append((build(cls, expressions), _with_cse(expressions)))
        return made[-1][0]

    monkeypatch.setattr(module.Sketch, "from_expressions", classmethod(both))
    load_problem(path)
    for ours, theirs in made:
        np.testing.assert_array_equal(ours(T), theirs(T))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(finite, finite), min_size=1, max_size=8))
def test_a_robots_straight_line_passes_through_its_ends_exactly(ends):
    """:meth:`Sketch.from_line` (a robot's default sketch): its numbers exact, so v(0) is the
    start and v(1) the goal to the bit, and v(t) the sympy line's within its 15 printed
    digits."""
    start, goal = np.array([a for a, _ in ends]), np.array([b for _, b in ends])
    line = module.Sketch.from_line(start, goal)
    assert (line(np.array([0.0]))[0] == start).all()
    assert np.allclose(line(np.array([1.0]))[0], goal, rtol=0, atol=4e-15)
    printed = module.Sketch.from_expressions(
        [sp.Float(a) + sp.Float(b - a) * t for a, b in zip(start, goal, strict=True)])
    assert np.allclose(line(T), printed(T), rtol=0, atol=1e-13)
    assert line.waypoints is None  # not a planner's polygon


def test_a_robot_without_a_sketch_gets_the_exact_line():
    pytest.importorskip("pinocchio")
    problem = load_problem(PROBLEMS / "panda_plane.yaml")
    ends = problem.sketch(np.array([0.0, 1.0]))
    assert "a straight line" in problem.sketch.source
    assert (ends[0] == problem.start).all()
    assert np.allclose(ends[1], problem.goal, rtol=0, atol=1e-15)
