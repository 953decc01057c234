"""A landing that misses on the plan's grid lands again on a finer one (pipeline._landed): an
unstable system's RK4 steps limit its landed error (the double pendulum on 600 points misses
by 5.6e-5), so without ``solver.landing_points`` the landing is run again on four times the
points until the followed path of the landed controls ends within ``solver.tolerance``, and
says so; with ``landing_points`` given the file's grid is kept, and a miss is a miss."""

from __future__ import annotations

from pathlib import Path

import pytest

from motionsketch_cli import problem_from_text, solve
from motionsketch_cli.status import Status

ROOT = Path(__file__).resolve().parent.parent


def _pendulum(landing: str) -> object:
    text = (ROOT / "problems" / "double_pendulum.yaml").read_text()
    lines = [line for line in text.splitlines() if "landing_points" not in line]
    return problem_from_text("\n".join(lines).replace("points: 600", f"points: 600{landing}")
                             + "\n", "double_pendulum.yaml")


@pytest.mark.slow
def test_a_landing_that_misses_on_the_plans_grid_lands_on_a_finer_one():
    solution = solve(_pendulum(""))
    assert solution.status is Status.FINISHED, solution.message
    assert solution.final_state_error <= solution.settings.tolerance
    assert "on 2400 points" in solution.correction.message
    kept = solve(_pendulum("\n  landing_points: 600"))  # the file's grid: no second try
    assert kept.status is Status.MISSED and "points:" not in kept.correction.message
    assert kept.final_state_error > 10 * solution.final_state_error


@pytest.mark.parametrize("beyond, finer, status", [
    # beyond the tolerance by less than the replay's error: checked finer, that verdict kept
    ({None: 0.5}, 1, Status.FINISHED),
    # within it by less than the error: checked finer too (a pass the replay cannot vouch for)
    ({None: -0.5}, 1, Status.FINISHED),
    # ... and again finer where the first finer replay is as unsure
    ({None: 0.5, 0: -0.5}, 2, Status.FINISHED),
    # beyond it by more than the error: a miss, without a finer replay
    ({None: 3.0}, 0, Status.MISSED),
])
def test_a_verdict_within_the_checks_own_error_is_checked_finer(monkeypatch, beyond, finer,
                                                                status):
    """A landed path whose end is within the replay's error estimate of the tolerance, on
    either side, is replayed again in the first of :data:`pipeline.FINE_LEVELS`, and the
    next while still so, that verdict kept; one beyond by more is a miss without it.  The
    stand-in: the double integrator's landed path reported ``beyond`` tolerances too far
    (at the default levels: None; at FINE_LEVELS[0]: 0), with an error of one tolerance."""
    import numpy as np

    from motionsketch_cli import load_problem, pipeline

    problem = load_problem(ROOT / "problems" / "double_integrator.yaml")
    real, calls = pipeline.follow_controls, []

    def reported(system, model, t, control, start, levels=None):
        calls.append(levels)
        key = None if levels is None else pipeline.FINE_LEVELS.index(levels)
        x, message, error = real(system, model, t, control, start, *(
            () if levels is None else (levels,)))
        if key not in beyond:
            return x, message, error
        x = x.copy()
        tolerance = problem.solver.tolerance
        x[-1, 0] += (1.0 + beyond[key]) * tolerance
        return x, message, tolerance

    monkeypatch.setattr(pipeline, "follow_controls", reported)
    solution = solve(problem)
    assert [levels for levels in calls if levels is not None] == list(
        pipeline.FINE_LEVELS[:finer])
    assert solution.status is status, solution.message
    if status is Status.FINISHED:
        assert solution.final_state_error <= solution.settings.tolerance
    else:
        assert np.isfinite(solution.final_state_error)


def _graded(monkeypatch, misses: dict[int, float], converged: bool):
    """The double integrator (its warm-up route alone) with the landing's verdicts stood in
    for: each grid's landing
    (``points``: 0 the plan's) converged or not, its followed path moved ``misses[points]``
    from the goal; returns the problem and the list of grids landed on."""
    import dataclasses

    from motionsketch_cli import load_problem, pipeline

    problem = load_problem(ROOT / "problems" / "double_integrator.yaml")
    # the route alone: its miss is what is asserted, not the fallback's
    problem = dataclasses.replace(problem, solver=problem.solver.replace(fallback=False))
    real_land, real_follow, grids = pipeline._land, pipeline.follow_controls, []

    def land(*args):
        grids.append(args[7])
        correction, control, values = real_land(*args)
        return dataclasses.replace(correction, converged=converged), control, values

    def follow(system, model, t, control, start, *levels):
        x, message, error = real_follow(system, model, t, control, start, *levels)
        x = x.copy()
        x[-1, 0] += misses[grids[-1]]
        return x, message, error

    monkeypatch.setattr(pipeline, "_land", land)
    monkeypatch.setattr(pipeline, "follow_controls", follow)
    return problem, grids


@pytest.mark.parametrize("misses, settled, grids, status", [
    # a landing that did not converge on the plan's grid: the next grid is tried, and the
    # next only while the miss falls by GRID_GAIN (here it lands on 3200)
    ({0: 1.0, 800: 0.1, 3200: 0.0}, True, [0, 800, 3200], Status.FINISHED),
    ({0: 1.0, 800: 0.5}, True, [0, 800], Status.MISSED),  # no gain: no finer grid mends it
    # ... and none where the plan's solve did not converge: the grid is not what is wrong
    ({0: 1.0, 800: 0.1, 3200: 0.0}, False, [0], Status.MISSED),
])
def test_a_landing_that_does_not_converge_goes_finer_while_the_grid_is_what_limits_it(
        monkeypatch, misses, settled, grids, status):
    from motionsketch_cli import pipeline

    problem, tried = _graded(monkeypatch, misses, converged=False)
    real = pipeline._landed
    monkeypatch.setattr(pipeline, "_landed", lambda *args: real(*args[:7], settled))
    solution = solve(problem)
    assert tried == grids
    assert solution.status is status
    # the misses straddle the gain: 0.1 a tenth of 1.0, 0.5 a half
    assert (misses[800] * pipeline.GRID_GAIN <= misses[0]) is (misses[800] < 0.2)


def test_no_finer_landing_than_the_memory_limit_allows(monkeypatch):
    """A finer grid whose landing would need more than the solve's memory limit
    (:func:`spec.limits.landing_memory`) is not tried, and the correction says so."""
    from motionsketch_cli.spec import limits
    from motionsketch_cli.spec.settings import resolve_settings

    problem, tried = _graded(monkeypatch, {0: 1e-4, 800: 0.0}, converged=True)
    settings = resolve_settings(problem)
    solve_need = limits.solve_memory(problem.n, settings.points, settings.flow.snapshots)
    land_need = limits.landing_memory(problem.n, 4 * settings.points)
    assert solve_need < land_need
    solution = solve(problem, max_memory=(solve_need + land_need) // 2)
    assert tried == [0] and solution.status is Status.MISSED
    assert "on 800 points the landing would need about" in solution.correction.message
    assert solve(problem).status is Status.FINISHED and tried == [0, 0, 800]


@pytest.mark.parametrize("miss, grids", [
    (1e-4, [0, 800]),    # 1e-4 / 256 within the tolerance (1e-6): four times the points
    (1e-2, [0, 3200]),   # 1e-2 / 256^2 within it: sixteen times, 800 skipped
])
def test_a_landing_that_converged_skips_the_grids_its_order_rules_out(monkeypatch, miss,
                                                                      grids):
    """After a converged landing the next grid is the first whose miss predicted by RK4's
    order (:data:`pipeline.ORDER_GAIN` a fourfold) is within the tolerance."""
    problem, tried = _graded(monkeypatch, {0: miss, 800: 0.0, 3200: 0.0}, converged=True)
    solution = solve(problem)
    assert tried == grids and solution.status is Status.FINISHED
    assert f"on {grids[-1]} points" in solution.correction.message


@pytest.mark.parametrize("by_shooting", [False, True])
def test_no_energy_landing_where_the_least_change_needed_multiple_shooting(monkeypatch,
                                                                           by_shooting):
    """An ``energy`` landing steps by the Gramian (:func:`controls.landing._correct`): where
    the least change landed by multiple shooting, because that Gramian was too
    ill-conditioned for its steps, the energy landing is not tried (PHLAME's chains: 12 s of
    70, never kept); elsewhere it is, and kept where it lands with less energy.  The
    stand-in: the double integrator's least-change landing reported as by shooting."""
    import dataclasses

    from motionsketch_cli import load_problem, pipeline

    problem = load_problem(ROOT / "problems" / "double_integrator.yaml")
    assert problem.solver.landing == "energy"
    real, objectives = pipeline.correct_controls, []

    def landed(*args, objective, **kwargs):
        objectives.append(objective)
        out = real(*args, objective=objective, **kwargs)
        return dataclasses.replace(out, shooting=by_shooting and objective == "change")

    monkeypatch.setattr(pipeline, "correct_controls", landed)
    solution = solve(problem)
    assert solution.status is Status.FINISHED, solution.message
    assert set(objectives) == ({"change"} if by_shooting else {"change", "energy"})
