"""Validation of problem files: every bad input names the file, the field and the line."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from motionsketch_cli import ProblemError, load_problem, problem_from_text
from motionsketch_cli.errors import ProblemFileError, ProblemValueError

from .conftest import SHIPPED_FILES, SMALL_ARM


def error_of(text: str) -> ProblemError:
    with pytest.raises(ProblemError) as info:
        problem_from_text(text, "p.yaml")
    return info.value


def test_shipped_problems_load(problems_dir):
    for path in SHIPPED_FILES:
        problem = load_problem(path)
        assert problem.name == path.stem
        assert problem.start.shape == problem.goal.shape == (problem.n,)
        v = problem.sketch(np.array([0.0, 1.0]))
        np.testing.assert_allclose(v, [problem.start, problem.goal], atol=1e-12)


def test_parameters_are_substituted_and_defaults_fill_in():
    problem = problem_from_text(SMALL_ARM.replace("cos(th1) + cos(th2)", "L1*cos(th1) + cos(th2)")
                                + "parameters: {L0: 1/2, L1: 2*L0}\n", "p.yaml")
    x, y, th1, th2 = problem.system.state
    assert sp.simplify(problem.system.holonomic[0] - (sp.cos(th1) + sp.cos(th2) - x)) == 0
    # no vector_fields and no metric.form: the basis-free projector form (issue 9)
    assert problem.form == "projector" and problem.k == 300
    # x and th1 are not in the sketch: straight lines start -> goal (here constant)
    v = problem.sketch(np.linspace(0, 1, 5))
    np.testing.assert_allclose(v[:, 0], np.sqrt(2) / 2)
    np.testing.assert_allclose(v[:, 1], 1 - np.sqrt(2) / 2 + np.sqrt(2) * np.linspace(0, 1, 5))


@pytest.mark.parametrize(
    ("old", "new", "field", "line", "words"),
    [
        ("state: [x, y, th1, th2]\n", "", "state", None, "missing key `state`"),
        ("goal:  {", "gaol:  {", "gaol", 9, "unknown key `gaol`"),
        ("- sin(th1) + sin(th2) - y", "- sin(th1) + sin(th2) - z", "constraints.holonomic[1]",
         6, "unknown symbol `z`"),
        ("- sin(th1) + sin(th2) - y", "- sine(th1) + sin(th2) - y", "constraints.holonomic[1]",
         6, "unknown function `sine`"),
        ("th2: -pi/4 + pi/2*t", "th2: -pi/4 + pi/2*s", "sketch.th2", 12, "unknown symbol `s`"),
        ("th1: pi/2, th2: -pi/4}", "th1: pi/2}", "start", 8, "missing `th2`"),
        ("th1: pi/2, th2: pi/4}", "th1: pi/2, th2: pi/4, z: 0}", "goal.z", 9, "not a state"),
        ("y: 1 - sqrt(2)/2, th1: pi/2, th2: -pi/4}", "y: 1 - sqrt(2)/2 + 1e-6, th1: pi/2, "
         "th2: -pi/4}", "start", 8, "violates `constraints.holonomic[1]`"),
        ("th2: -pi/4 + pi/2*t", "th2: -pi/4 + pi/3*t", "sketch.th2", 12, "through the goal"),
        ("points: 60", "points: 2", "solver.points", 13, "whole number >= 5"),
        ("metric: {k: 300}", "metric: {k: -3}", "metric.k", 7, "positive"),
        ("metric: {k: 300}", "metric: {k: 300, form: fancy}", "metric.form", 7, "seed, energy"),
    ],
)
def test_bad_fields_are_located(old, new, field, line, words):
    assert old in SMALL_ARM
    exc = error_of(SMALL_ARM.replace(old, new, 1))
    assert isinstance(exc, ProblemValueError)
    assert exc.field == field
    assert exc.line == line
    assert words in exc.message
    text = str(exc)
    assert "\n" not in text
    assert text.startswith(f"p.yaml:{line}: " if line else "p.yaml: ")
    assert f"`{field}`" in text


def test_list_start_of_other_length():
    exc = error_of(SMALL_ARM.replace(
        "start: {x: sqrt(2)/2, y: 1 - sqrt(2)/2, th1: pi/2, th2: -pi/4}", "start: [0, 0, 0]"))
    assert exc.field == "start" and "expected 4 values" in exc.message


def test_vector_field_of_wrong_length():
    exc = error_of(SMALL_ARM + "vector_fields:\n  w1: [0, 1, 0]\n")
    assert exc.field == "vector_fields.w1" and "expected 4 entries" in exc.message


def test_duplicate_key_is_refused():
    exc = error_of(SMALL_ARM + "name: again\n")
    assert exc.field == "name" and "duplicate key" in exc.message


def test_malformed_yaml_gives_a_line():
    with pytest.raises(ProblemFileError) as info:
        problem_from_text("state: [x, y\nstart: 1\n", "p.yaml")
    assert info.value.line == 2
    assert str(info.value).startswith("p.yaml:2: not valid YAML")


def test_not_a_mapping():
    with pytest.raises(ProblemFileError, match="must be a YAML mapping"):
        problem_from_text("- just\n- a list\n", "p.yaml")


def test_code_in_expressions_is_refused():
    exc = error_of(SMALL_ARM.replace("- sin(th1) + sin(th2) - y",
                                     "- __import__('os').getcwd()"))
    assert exc.field == "constraints.holonomic[1]"


def test_missing_file(tmp_path):
    with pytest.raises(ProblemFileError, match="no such file"):
        load_problem(tmp_path / "absent.yaml")
