"""Obstacles with a robot's dynamics (issue 33, item 2): the barrier beta(q) of the
joint-space robot scales the affine GHF's Lagrangian (its residuals by sqrt(beta)), the
clearances are measured at the states' joint values, and by default the descent plans and
the landing keeps near the plan (least change).

The case: PHLAME's single pendulum swing-up (:func:`helpers.chain_urdf`, a ``tip`` frame at
its free end), whose free optimum swings back first, its tip through (0.83, 0, -0.56); a
sphere of 0.3 m at (0.9, 0, -0.45) kept from the tip.  Checked independently: the tip's
positions along the stored delivered path by Pinocchio's own forward kinematics, at 16 points
an interval between the stored knots' states, against the sphere."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from motionsketch_cli import load_problem, solve, write_result
from motionsketch_cli.backends.pinocchio.kinematics import available
from motionsketch_cli.errors import ProblemValueError
from motionsketch_cli.load import compile_problem

from .helpers import assert_residual_jets, chain_urdf, replayed_miss, swing_up

pytestmark = pytest.mark.skipif(not available(), reason="needs the robots extra (Pinocchio)")

CENTER, RADIUS = np.array([0.9, 0.0, -0.45]), 0.3
SPHERE = (f"obstacles:\n  - {{type: sphere, center: {CENTER.tolist()}, radius: {RADIUS}, "
          "frames: [tip]}\n")


def pendulum(tmp_path, obstacle: bool = True, text: str | None = None):
    urdf = chain_urdf(1).replace(
        "</robot>", '<link name="tip"/><joint name="tip_joint" type="fixed"><parent '
        'link="link_1"/><child link="tip"/><origin xyz="-1 0 0"/></joint></robot>')
    (tmp_path / "chain.urdf").write_text(urdf)
    body = text if text is not None else swing_up(1) + (SPHERE if obstacle else "")
    (tmp_path / "swing.yaml").write_text(body)
    return load_problem(tmp_path / "swing.yaml")


def tip_clearance(tmp_path, x: np.ndarray) -> float:
    """The least distance of the tip to the sphere's surface along the joint values of x,
    by Pinocchio's forward kinematics (not the tool's)."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(tmp_path / "chain.urdf"))
    data = model.createData()
    tip = model.getFrameId("tip")
    gaps = []
    for q in x[:, :1]:
        pin.framesForwardKinematics(model, data, q)
        gaps.append(np.linalg.norm(data.oMf[tip].translation - CENTER) - RADIUS)
    return float(min(gaps))


def dense(x: np.ndarray, cut: int = 16) -> np.ndarray:
    """x with each interval cut in ``cut`` (linear between the stored states)."""
    s = np.linspace(0.0, 1.0, cut, endpoint=False)
    inner = x[:-1, None, :] + s[None, :, None] * (x[1:] - x[:-1])[:, None, :]
    return np.concatenate([inner.reshape(-1, x.shape[1]), x[-1:]])


def test_the_free_swing_up_passes_through_the_sphere(tmp_path):
    solution = solve(pendulum(tmp_path, obstacle=False))
    assert solution.status == "finished"
    assert tip_clearance(tmp_path, solution.corrected.followed) < -0.1  # the sphere binds


def test_the_swing_up_past_the_sphere_keeps_clear_and_lands(tmp_path):
    problem = pendulum(tmp_path)
    assert problem.solver.descent and problem.solver.landing == "change"  # the defaults
    solution = solve(problem)
    assert solution.status == "finished", solution.message
    out = write_result(tmp_path / "swing.h5", solution)
    with h5py.File(out) as f:
        delivered = f["corrected/x"][()]
    gap = tip_clearance(tmp_path, dense(delivered))
    assert gap > 0.05
    # the tool's own measure, between the grid points too: no more than at them, and the
    # dense check's within the interpolation's error
    tool = solution.corrected.errors.min_clearance
    assert tool <= tip_clearance(tmp_path, solution.corrected.followed) + 1e-12
    assert tool == pytest.approx(gap, abs=1e-3)
    assert replayed_miss(tmp_path, problem, solution) < 1e-7


def test_the_barrier_scales_the_residuals(tmp_path):
    """|r|^2 with the sphere is beta(q) times |r|^2 without it; its Jacobian and curvature
    are differences of the scaled residuals (points within the barrier's reach)."""
    free = compile_problem(pendulum(tmp_path, obstacle=False))
    model = compile_problem(pendulum(tmp_path))
    rng = np.random.default_rng(5)
    q = -2.2 + 0.3 * rng.random(4)  # the tip near the sphere, outside it
    x = np.stack([q, rng.normal(size=4)], axis=1)
    p = rng.normal(size=(4, 2))
    k, T = 50.0, 2.0
    beta = model.places.barrier(x[:, :1])[0]
    assert np.all(beta > 1.0 + 1e-6)  # the barrier acts there
    squares = [(m.action_residuals(x, p, k, T)[0] ** 2).sum(-1) for m in (free, model)]
    assert np.allclose(squares[1], beta * squares[0], rtol=1e-12, atol=0)
    assert_residual_jets(model, x, p, k, T, first=1e-6, second=1e-5)


def test_a_start_inside_an_obstacle_is_refused(tmp_path):
    text = swing_up(1) + SPHERE.replace(str(CENTER.tolist()), "[0.0, 0.0, -1.0]")
    with pytest.raises(ProblemValueError, match="start"):
        pendulum(tmp_path, text=text)
