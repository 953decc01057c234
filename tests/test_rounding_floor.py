"""What rounding alone does to a replay's end (:func:`controls.follow.rounding_floor`): an
unstable open-loop path amplifies it, and replays of the same controls that differ only in
their rounding (their substeps, on knots fine enough that truncation is far below) scatter
within that floor, while a stable one keeps it at float64's own size; a landing whose floor
is beyond the tolerance is not called landed (:attr:`solution.Solution.unvouched`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motionsketch_cli.controls.follow import replay, rounding_floor
from motionsketch_cli.splines import CubicSpline

ROOT = Path(__file__).resolve().parent.parent


class Pendulum:
    """xdot = 12 (v, s q + u - d v), a pendulum linearised about upright (s = 1, d = 0:
    e^12-fold growth over [0, 1]) or about hanging, damped (s = -1, d = 2: stable)."""

    names, n, p, state_free, projected, native_replay = ("u",), 2, 1, False, False, None

    def __init__(self, upright: bool) -> None:
        self.sign, self.damping = (1.0, 0.0) if upright else (-1.0, 2.0)

    def velocity(self, x, u):
        q, v = x[..., 0], x[..., 1]
        return 12.0 * np.stack([v, self.sign * q + u[..., 0] - self.damping * v], axis=-1)

    def linearised(self, x, u):  # not used by the replay
        raise NotImplementedError


@pytest.mark.parametrize("upright", [True, False])
def test_replays_that_differ_in_rounding_alone_scatter_within_the_floor(upright):
    K = 4001
    t = np.linspace(0.0, 1.0, K)
    spline = CubicSpline(t, 0.05 * np.sin(3 * t)[:, None], axis=0)
    start = np.array([0.01, 0.0])
    first, floor = rounding_floor(Pendulum(upright), spline, t, start)
    assert first <= floor
    # at 8 to 32 substeps a knot of 1/4000 RK4's truncation (h^4 ~ 1e-19) is far below
    # rounding: the ends differ by rounding alone
    ends = [replay(Pendulum(upright), t, spline, start, (s,)).x[-1, -1] for s in (8, 16, 32)]
    scatter = max(float(np.abs(a - b).max()) for a in ends for b in ends)
    assert scatter <= floor
    size = float(np.abs(ends[0]).max())
    if upright:  # e^12 ~ 1.6e5: the floor sees the growth, and the scatter is real
        assert floor > 1e4 * np.finfo(float).eps * size and scatter > 10 * np.finfo(float).eps
    else:
        assert floor < 1e3 * np.finfo(float).eps


def test_a_landing_no_replay_vouches_for_is_not_landed(monkeypatch):
    """The stand-in: the double integrator's landing where rounding at its start alone moves
    its end by ten times its tolerance: its path ends on the goal, but the result is
    ``missed`` and says why."""
    from motionsketch_cli import load_problem, pipeline, solve
    from motionsketch_cli.status import Status

    problem = load_problem(ROOT / "problems" / "double_integrator.yaml")
    tolerance = problem.solver.tolerance
    monkeypatch.setattr(pipeline, "rounding_floor", lambda *args: (10 * tolerance,
                                                                    100 * tolerance))
    solution = solve(problem)
    assert solution.final_state_error <= tolerance  # it lands ...
    assert solution.unvouched and solution.status is Status.MISSED  # ... but unvouched
    assert "no replay in float64 vouches for it" in solution.message
    assert "rounding, amplified along the path" in solution.corrected.integration_message
    monkeypatch.undo()
    assert solve(problem).status is Status.FINISHED  # its real floor is far below

