"""The package's shape (issue 9): no import circle, one status vocabulary, stats stored
generically, a cached load equal to an uncached one."""

from __future__ import annotations

import ast
from pathlib import Path

import h5py
import numpy as np
import pytest

import motionsketch_cli
from motionsketch_cli.status import Status, combine, exit_code

PACKAGE = Path(motionsketch_cli.__file__).parent


def module_imports(path: Path) -> set[str]:
    """The package modules ``path`` imports at module level (lazy imports inside functions
    are how a layer reaches a heavier one on demand; they make no circle at import)."""
    out = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                out.add(node.module.split(".")[0])
            else:
                out.update(alias.name for alias in node.names)
    return out


def test_no_import_circle():
    graph = {p.stem: module_imports(p) for p in PACKAGE.glob("*.py")}
    state: dict[str, int] = {}

    def visit(name: str, trail: list[str]) -> None:
        if state.get(name) == 2:
            return
        assert state.get(name) != 1, f"import circle: {' -> '.join(trail + [name])}"
        state[name] = 1
        for other in sorted(graph.get(name, ())):
            if other in graph:
                visit(other, trail + [name])
        state[name] = 2

    for name in sorted(graph):
        visit(name, [])


@pytest.mark.parametrize(("method", "flow", "newton", "expected"), [
    ("flow", Status.FINISHED, None, Status.FINISHED),
    ("flow", Status.DIVERGED, None, Status.DIVERGED),
    ("steady", Status.FINISHED, Status.FINISHED, Status.FINISHED),
    ("steady", Status.STALLED, Status.FINISHED, Status.FINISHED),
    ("steady", Status.FINISHED, Status.NEWTON_FAILED, Status.NEWTON_FAILED),
    ("steady", Status.STATIONARY, Status.FINISHED, Status.STATIONARY),
    ("steady", Status.FINISHED, Status.INTERRUPTED, Status.INTERRUPTED),
    ("auto", Status.FINISHED, Status.FINISHED, Status.FINISHED),
    ("auto", Status.FINISHED, Status.NEWTON_FAILED, Status.FINISHED),
    ("auto", Status.RANK_LOST, None, Status.RANK_LOST),
    ("auto", Status.FINISHED, Status.INTERRUPTED, Status.INTERRUPTED),
])
def test_the_combine_table(method, flow, newton, expected):
    assert combine(method, flow, newton) is expected
    # a delivered path through an obstacle turns a finished solve, and only a finished one,
    # into a collision
    colliding = combine(method, flow, newton, collides=True)
    assert colliding is (Status.COLLIDES if expected is Status.FINISHED else expected)


def test_every_status_has_a_meaning_and_an_exit_code():
    for status in Status:
        assert status.meaning and str(status) == status.value
        code = exit_code(status, 143)
        assert code == {Status.FINISHED: 0, Status.INTERRUPTED: 143}.get(status, 1)


def test_stage_stats_are_stored_under_their_own_names(shipped, tmp_path):
    from motionsketch_cli import write_result

    solution = shipped("two_link_vertical", method="steady")
    out = write_result(tmp_path / "r.h5", solution)
    with h5py.File(out) as f:
        for key, value in solution.stats.items():
            stored = f["solver"][key][()]
            stored = stored.decode() if isinstance(stored, bytes) else stored
            assert stored == value, key
        assert f["solver/status"][()].decode() == "finished"


def test_a_cached_load_is_the_uncached_problem(small_arm, tmp_path, monkeypatch):
    from motionsketch_cli.io.cache import load_problem_cached
    from motionsketch_cli.spec.settings import CACHE_ENV, resolve_settings

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    cold, _ = load_problem_cached(small_arm)
    warm, compiled = load_problem_cached(small_arm)
    assert compiled.cached and warm.system is None
    for key in ("name", "state_names", "k", "form", "solver", "barrier", "source", "text",
                "lines", "description"):
        assert getattr(warm, key) == getattr(cold, key), key
    np.testing.assert_array_equal(warm.start, cold.start)
    np.testing.assert_array_equal(warm.goal, cold.goal)
    assert resolve_settings(warm) == resolve_settings(cold)
