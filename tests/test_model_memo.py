"""A problem solved again through the Python API is not compiled again
(:func:`load.model_of`): the same model serves while the problem lives and the native options
stay, another problem gets its own, and a problem gone takes its model with it."""

from __future__ import annotations

import gc
from pathlib import Path

import numpy as np

from motionsketch_cli import load, load_problem, solve
from motionsketch_cli.spec.settings import native_options

ROOT = Path(__file__).resolve().parent.parent


def test_a_problem_solved_again_is_built_once(monkeypatch):
    builds = []
    real = load.compile_problem
    monkeypatch.setattr(load, "compile_problem",
                        lambda *a, **k: builds.append(id(a[0])) or real(*a, **k))
    problem = load_problem(ROOT / "problems" / "double_integrator.yaml")
    first, again = solve(problem), solve(problem)
    assert len(builds) == 1 and first.model is again.model
    assert np.array_equal(first.path, again.path)  # the same numbers from the same model
    other = load_problem(ROOT / "problems" / "double_integrator.yaml")  # equal, not the same
    assert solve(other).model is not first.model and len(builds) == 2
    assert load.model_of(problem, native_options()) is first.model
    key = id(problem)
    del problem, first, again
    gc.collect()
    assert key not in load._built
