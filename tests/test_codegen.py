"""The generated code cannot confuse a user's names with its own (issue: states x0, x1, ...).

The generator renames the states to its own symbols with one simultaneous
substitution, so a state may be called by any name the generated module uses
itself (``x0``, ``_c3``, ``_u``, ``numpy``, ``jet1``, ...) without changing a number.
"""

from __future__ import annotations

import ast
import re

import numpy as np
import pytest

from motionsketch_cli import compile_problem, problem_from_text, solve
from motionsketch_cli.spec.sections import RESERVED

from .conftest import PROBLEMS


def _identifiers(source: str) -> list[str]:
    """Every name the generated module binds or reads."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Name):
            names.add(node.id)
        elif isinstance(node, ast.FunctionDef):
            names.add(node.name)
            names.update(a.arg for a in node.args.args)
    return sorted(n for n in names if n not in RESERVED and n != "t")


def _renamed(text: str, old: list[str], new: list[str]) -> str:
    mapping = dict(zip(old, new, strict=True))
    pattern = re.compile(r"\b(" + "|".join(map(re.escape, old)) + r")\b")
    head, sep, body = text.partition("state:")  # leave the comments alone
    return head + sep + pattern.sub(lambda m: mapping[m.group(1)], body)


def _solved(text: str):
    problem = problem_from_text(text, "renamed.yaml")
    return solve(problem, compiled=compile_problem(problem), points=60, method="steady")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["unicycle_parallel_park", "two_link_vertical"])
def test_states_named_like_the_generators_own_names_give_the_same_numbers(name):
    text = (PROBLEMS / f"{name}.yaml").read_text()
    original = problem_from_text(text, "original.yaml")
    reference = _solved(text)
    internal = _identifiers(compile_problem(original, check=False).source)
    assert {"x0", "x1", "_u", "numpy", "F", "jet2", "metric1"} <= set(internal)
    old, n = list(original.state_names), original.n
    # every internal name in turn, n at a time; then the generator's own state names
    # x0 .. x(n-1) shifted cyclically, where one-at-a-time substitution chains (x1 -> x0 -> x2)
    groups = [internal[i:i + n] for i in range(0, len(internal) - n + 1, n)]
    own = [f"x{i}" for i in range(n)]
    groups += [own[j:] + own[:j] for j in range(1, n)] + [own[::-1]]
    for new in groups:
        result = _solved(_renamed(text, old, new))
        assert result.status == reference.status == "finished", new
        np.testing.assert_allclose(result.path, reference.path, rtol=1e-12, atol=1e-12,
                                   err_msg=str(new))
        np.testing.assert_allclose(result.controls.u, reference.controls.u, rtol=1e-12,
                                   atol=1e-12, err_msg=str(new))
        assert result.corrected.errors.final_state_error == pytest.approx(
            reference.corrected.errors.final_state_error, rel=1e-6, abs=1e-12), new
