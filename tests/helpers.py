"""Helpers the tests share: the finite-difference Jacobian (written once), and the stages
set up the way the pipeline sets them up, for tests that drive one stage alone."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from motionsketch_cli.discretise.differences import Grid
from motionsketch_cli.discretise.residual import CovariantSystem
from motionsketch_cli.io.cache import model_cached
from motionsketch_cli.lagrangian import Riemannian
from motionsketch_cli.solvers.flow import FlowResult, MethodOfLines, solve_flow
from motionsketch_cli.spec.obstacles import min_clearance
from motionsketch_cli.spec.settings import resolve_settings


def cli(capsys, *argv: object) -> tuple[int, str, str]:
    """Run ``msketch ARGV`` in-process: (exit code, stdout, stderr)."""
    from motionsketch_cli.cli.app import run

    capsys.readouterr()  # drop anything printed before
    code = run([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line(out: str, err: str, *needles: str) -> str:
    """stderr is exactly one line containing every needle, and there is no traceback."""
    assert "Traceback" not in out and "Traceback" not in err, err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"
    return err.rstrip("\n")


def build(problem, **options):
    """The problem's model through the compile cache (:func:`io.cache.model_cached`): each
    geometry is compiled once a test session (the tests' cache is their own folder), and
    checked on the sketch as :func:`load.compile_problem` checks it."""
    return model_cached(problem, **options)


def fd_jacobian(f: Callable[[np.ndarray], np.ndarray], y: np.ndarray,
                eps: float = 1e-6) -> np.ndarray:
    """d f / d y by central differences, shape (f.size, y.size), for flat ``y``."""
    columns = []
    for i in range(y.size):
        e = np.zeros_like(y)
        e[i] = eps
        columns.append(((f(y + e) - f(y - e)) / (2 * eps)).ravel())
    return np.stack(columns, axis=1)


def differences(f: Callable, x: np.ndarray, h: float = 1e-6):
    """Central differences over the last axis of x (rows of points): d f / d x_i stacked last,
    shape f(x).shape + (n,); for an f that returns a tuple (a jet), the tuple of them, f
    evaluated once a step."""
    steps = [(f(x + h * e), f(x - h * e)) for e in np.eye(x.shape[-1])]

    def stack(pick: Callable) -> np.ndarray:
        return np.stack([(pick(p) - pick(m)) / (2 * h) for p, m in steps], axis=-1)

    if isinstance(steps[0][0], tuple):
        return tuple(stack(lambda v, k=k: v[k]) for k in range(len(steps[0][0])))
    return stack(lambda v: v)


def perturbed(problem, v: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """``v + noise``, the noise halved until the points are at least half as clear of the
    obstacles as ``v``: next to one the barrier is so steep (the robot's 1 cm sphere: cond
    7e8 at 0.7 mm) that differences of the residual lose the digits a Jacobian test needs."""
    clear = min_clearance(problem.obstacles, v).min()
    while min_clearance(problem.obstacles, v + noise).min() < 0.5 * clear:
        noise = noise / 2
    return v + noise


def sketch_on(problem, N: int) -> np.ndarray:
    """The sketch on N points with its ends exactly the start and the goal (as solved)."""
    v = problem.sketch(np.linspace(0.0, 1.0, N))
    v[0], v[-1] = problem.start, problem.goal
    return v


def covariant_system(compiled, problem, N: int) -> CovariantSystem:
    return CovariantSystem(Grid(N, problem.start, problem.goal), Riemannian(compiled))


def method_of_lines(compiled, problem, N: int) -> MethodOfLines:
    return MethodOfLines(Grid(N, problem.start, problem.goal), Riemannian(compiled))


def flow_of(compiled, problem, **overrides) -> FlowResult:
    """The flow from the sketch with the problem's settings and ``overrides`` (points, s_max,
    snapshots, k) as the pipeline runs it; ``rtol``, ``atol``, ``max_steps`` and
    ``integrator`` replace the flow's options."""
    from dataclasses import replace

    options = {key: overrides.pop(key) for key in ("rtol", "atol", "max_steps", "integrator")
               if key in overrides}
    settings = resolve_settings(problem, **overrides)
    return solve_flow(compiled, sketch_on(problem, settings.points), k=settings.k,
                      options=replace(settings.flow, **options), horizon=problem.horizon)
