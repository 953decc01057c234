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


@pytest.mark.parametrize("beyond, checked_finer", [(0.5, True), (3.0, False)])
def test_a_miss_within_the_checks_own_error_is_checked_finer(monkeypatch, beyond,
                                                             checked_finer):
    """A landed path whose end is beyond the tolerance by less than the replay's error
    estimate is replayed again in :data:`pipeline.FINE_LEVELS` substeps, and that verdict
    kept; one beyond by more is a miss without it.  The stand-in: the double integrator's
    landed path reported ``beyond`` tolerances too far, with an error of one tolerance."""
    import numpy as np

    from motionsketch_cli import load_problem, pipeline

    problem = load_problem(ROOT / "problems" / "double_integrator.yaml")
    real, calls = pipeline.follow_controls, []

    def reported(system, model, t, control, start, levels=None):
        calls.append(levels)
        if levels is not None:
            return real(system, model, t, control, start, levels)
        x, message, _ = real(system, model, t, control, start)
        x = x.copy()
        tolerance = problem.solver.tolerance
        x[-1, 0] += (1.0 + beyond) * tolerance
        return x, message, tolerance

    monkeypatch.setattr(pipeline, "follow_controls", reported)
    solution = solve(problem)
    assert (pipeline.FINE_LEVELS in calls) is checked_finer
    if checked_finer:
        assert solution.status is Status.FINISHED, solution.message
        assert solution.final_state_error <= solution.settings.tolerance
    else:
        assert solution.status is Status.MISSED
        assert np.isfinite(solution.final_state_error)
