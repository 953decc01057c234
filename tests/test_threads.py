"""BLAS threads during a solve (:mod:`motionsketch_cli.threads`)."""

from __future__ import annotations

import os
import threading

from threadpoolctl import threadpool_info

from motionsketch_cli import load_problem, pipeline, solve, threads

from .conftest import PROBLEMS


def _blas_threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def _spied(monkeypatch) -> list[list[int]]:
    """The BLAS thread counts seen from inside each solve (at its control system)."""
    seen: list[list[int]] = []
    original = pipeline.control_system

    def spy(*args, **kwargs):
        seen.append(_blas_threads())
        return original(*args, **kwargs)

    monkeypatch.setattr(pipeline, "control_system", spy)
    return seen


def test_a_solve_runs_on_one_blas_thread_and_gives_back_the_count(monkeypatch):
    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    before = _blas_threads()
    assert before  # numpy's and scipy's OpenBLAS are found
    seen = _spied(monkeypatch)
    solve(problem, method="steady", points=60)
    assert seen == [[1] * len(before)]
    assert _blas_threads() == before


def test_the_environment_sets_the_threads_or_leaves_blas_alone(monkeypatch):
    problem = load_problem(PROBLEMS / "two_link_vertical.yaml")
    before = _blas_threads()
    seen = _spied(monkeypatch)
    monkeypatch.setenv(threads.THREADS_ENV, "0")
    solve(problem, method="steady", points=60)
    monkeypatch.setenv(threads.THREADS_ENV, "2")
    solve(problem, method="steady", points=60)
    monkeypatch.setenv(threads.THREADS_ENV, "many")  # not a count: the default
    assert threads.blas_threads() == 1
    assert seen == [before, [2] * len(before)]
    assert _blas_threads() == before


def test_nested_limits_share_one_and_another_thread_leaves_blas_alone():
    """The outermost limit restores; a solve on another thread does not touch BLAS (OpenBLAS
    would not raise its count again from there)."""
    before = _blas_threads()
    with threads.limited_blas():
        with threads.limited_blas():
            assert _blas_threads() == [1] * len(before)
        assert _blas_threads() == [1] * len(before)
    assert _blas_threads() == before
    seen = []

    def other():
        with threads.limited_blas():
            seen.append(_blas_threads())

    worker = threading.Thread(target=other)
    worker.start()
    worker.join(10)
    assert seen == [before] and _blas_threads() == before


def test_the_native_threads_default_to_the_cores_at_most_two(monkeypatch):
    from motionsketch_cli.threads import NATIVE_THREADS_ENV, native_threads

    monkeypatch.delenv(NATIVE_THREADS_ENV, raising=False)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert native_threads() == max(1, min(2, cores))
    for text, expected in (("1", 1), ("4", 4), ("0", 1), ("many", native_threads())):
        monkeypatch.setenv(NATIVE_THREADS_ENV, text)
        assert native_threads() == expected
