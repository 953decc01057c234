"""Joint limits enforced on the plan (issue 31, deliverable 4): the barrier of
``backends/pinocchio/joint_limits.py`` in the conformal factor.

Checked against independent facts: its derivatives against finite differences, its
smoothness at the zone's edge (value and two derivatives vanish there), the factor unchanged
to the bit away from the limits, and on a Panda whose tool runs along a line a limit that the
unconstrained plan crosses by 0.03 rad: with the barrier the followed path keeps within it and
lands, without it (``metric.barrier.c: 0``) the solve ends ``out_of_limits``, exit 1.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from typer.testing import CliRunner  # noqa: E402

from motionsketch_cli import solve  # noqa: E402
from motionsketch_cli.backends.pinocchio.joint_limits import (  # noqa: E402
    ZONE,
    LimitBarrier,
    limit_barrier,
)
from motionsketch_cli.cli.app import app  # noqa: E402
from motionsketch_cli.load import problem_from_text  # noqa: E402
from motionsketch_cli.status import Status, combine  # noqa: E402

from .helpers import differences  # noqa: E402

runner = CliRunner()

#: The tool on a line in y, with its orientation, from joint 1 at -0.5 rad: along the way
#: joint 2 dips to -0.955 rad (-0.865 at the ends) and joint 4 to -2.418 (-2.356).
LINE = """name: limits_line
robot:
  model: panda
  locked: {{panda_finger_joint1: 0, panda_finger_joint2: 0}}
  limits: {{{limits}}}
tasks:
  - {{frame: panda_hand_tcp, line: {{direction: [0, 1, 0]}}}}
  - {{frame: panda_hand_tcp, orientation: fixed}}
start: {{panda_joint1: -0.5, panda_joint2: -pi/4, panda_joint3: 0, panda_joint4: -3*pi/4,
        panda_joint5: 0, panda_joint6: pi/2, panda_joint7: pi/4}}
goal:
  move: {{frame: panda_hand_tcp, by: [0, 0.4, 0]}}
metric: {{k: 1.0e4}}
solver: {{points: 100, method: steady, discretisation: differences}}
"""


def _barrier(n: int = 3) -> LimitBarrier:
    lower, upper = -np.ones(n), np.ones(n)
    return limit_barrier(lower, upper, np.zeros(n), np.full(n, 0.5), c=1.0)


def test_zones_are_the_least_of_the_width_the_range_and_half_the_ends_distance():
    b = limit_barrier(np.array([-1.0, -1.0, 0.0, -np.inf]), np.array([1.0, 1.0, 0.5, np.inf]),
                      np.array([0.0, 0.9, 0.25, 0.0]), np.array([0.5, 0.0, 0.25, 3.0]), c=2.0)
    assert b.lower_zone == pytest.approx([ZONE, ZONE, 0.05, 0.0])
    assert b.upper_zone == pytest.approx([ZONE, 0.05, 0.05, 0.0])  # (1 - 0.9) / 2
    on_limit = limit_barrier(np.array([-1.0]), np.array([1.0]), np.array([1.0]),
                             np.array([0.0]), c=1.0)
    assert on_limit.upper_zone[0] == 0.0 and on_limit.lower_zone[0] == ZONE
    assert not limit_barrier(np.array([-np.inf]), np.array([np.inf]), np.zeros(1),
                             np.ones(1), c=1.0)  # nothing to enforce: no barrier at all


def test_the_derivatives_match_finite_differences_inside_the_zones():
    b = _barrier()
    rng = np.random.default_rng(3)
    x = np.array([[-0.95, 0.97, 0.2], [-0.93, 0.0, 0.96], *rng.uniform(-0.99, 0.99, (6, 3))])
    f, df, ddf = b.terms(x)
    fd, dfd, _ = differences(b.terms, x)
    assert df == pytest.approx(fd, rel=1e-6, abs=1e-6)
    assert ddf == pytest.approx(dfd, rel=1e-5, abs=1e-4)
    assert (ddf[:, 0, 1] == 0).all()  # each joint's own term: a diagonal Hessian


def test_the_term_and_two_derivatives_vanish_at_the_zones_edge():
    b = _barrier(1)
    for eps in (1e-3, 1e-4):
        f, df, ddf = b.terms(np.array([[1.0 - ZONE + eps]]))  # just inside the upper zone
        r = eps / ZONE  # 1/s - 1 to first order: f ~ r^3, f' ~ 3 r^2 / delta, ...
        assert 0 < f[0] < 2 * r**3 and abs(df[0, 0]) < 6 * r**2 / ZONE
        assert abs(ddf[0, 0, 0]) < 12 * r / ZONE**2
    f, df, ddf = b.terms(np.array([[1.0 - ZONE - 1e-9]]))
    assert f[0] == 0 and df[0, 0] == 0 and ddf[0, 0, 0] == 0
    near = b.terms(np.array([[1.0 - 1e-6]]))[0][0]
    assert near > 1e12  # without bound at the limit ...
    assert np.isnan(b.terms(np.array([[1.0]]))[0][0])  # ... and no value on it


def test_away_from_the_limits_the_factor_is_returned_as_it_was():
    b = _barrier()
    beta = (np.full(4, 1.5), np.ones((4, 3)), np.ones((4, 3, 3)))
    assert b.add(beta, np.zeros((4, 3))) is beta
    changed = b.add(beta, np.array([[0.95, 0, 0]] * 4))
    assert (changed[0] > 1.5).all()


def test_the_status_table_puts_the_limits_after_an_obstacle_and_before_the_goal():
    assert combine("flow", Status.FINISHED, None, out_of_limits=True) is Status.OUT_OF_LIMITS
    assert combine("flow", Status.FINISHED, None, collides=True,
                   out_of_limits=True) is Status.COLLIDES
    assert combine("flow", Status.FINISHED, None, out_of_limits=True,
                   missed=True) is Status.OUT_OF_LIMITS
    assert combine("flow", Status.STALLED, None, out_of_limits=True) is Status.STALLED


@pytest.fixture(scope="module")
def held():
    """The line task with joint 2's lower limit at -0.93 (the free plan dips to -0.96)."""
    problem = problem_from_text(LINE.format(limits="panda_joint2: [-0.93, 1.7628]"),
                                "limits_line.yaml")
    free = dataclasses.replace(problem, system=dataclasses.replace(problem.system,
                                                                   enforce_limits=False))
    return problem, solve(problem), solve(free)


def test_an_enforced_limit_holds_on_the_followed_path_and_the_plan_lands(held):
    problem, solution, _ = held
    assert solution.model.limit_barrier is not None
    assert solution.status is Status.FINISHED, solution.message
    errors = solution.delivered.errors
    assert errors.max_limit_excess == 0.0 and errors.max_limit_excess_planned == 0.0
    assert solution.delivered.followed[:, 1].min() > -0.93
    assert solution.final_state_error < 1e-6
    assert errors.max_constraint_followed < 1e-9  # the tasks kept while the limit is


def test_without_the_barrier_the_same_plan_crosses_the_limit_and_says_so(held):
    _, _, free = held
    assert free.model.limit_barrier is None
    assert free.delivered.errors.max_limit_excess > 0.01
    assert free.status is Status.OUT_OF_LIMITS
    assert "beyond a joint's limits" in free.message


def test_with_the_barrier_off_the_command_exits_1_out_of_limits(tmp_path):
    # metric.barrier.c: 0 turns the barriers off: the plan crosses joint 2's limit
    problem = tmp_path / "limits.yaml"
    problem.write_text(LINE.format(limits="panda_joint2: [-0.93, 1.7628]").replace(
        "metric: {k: 1.0e4}", "metric: {k: 1.0e4, barrier: {c: 0}}"))
    out = tmp_path / "limits.h5"
    result = runner.invoke(app, ["solve", str(problem), "-o", str(out)])
    assert result.exit_code == 1, result.output
    assert "out_of_limits" in result.output and "leaves the joint limits" in result.output
    assert out.exists()
