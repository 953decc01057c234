"""Fixtures the contract tests share."""

from __future__ import annotations

import pytest

from motionsketch_cli import load_problem
from motionsketch_cli.spec.settings import NativeOptions

from ..conftest import PROBLEMS
from ..helpers import build


@pytest.fixture(scope="module")
def loaded():
    """Problems and models of the cases, each loaded and compiled once for the module."""
    cache: dict = {}

    def get(name: str, native: bool):
        if (name, native) not in cache:
            problem = load_problem(PROBLEMS / f"{name}.yaml")
            options = None if native else NativeOptions(enabled=False)
            cache[name, native] = problem, build(problem, native=options)
        return cache[name, native]

    return get
