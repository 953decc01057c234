"""A landing by continuation in the plan's defects (:func:`controls.landing._by_continuation`):
where the least-change landing from the plan leaves its linearisation's region (an unstable
system over a long horizon), stages that keep a shrinking part of the plan's defects land.

The case: a double pendulum of two unit masses at the middles of unit links (written here),
swung from hanging to upright in T = 2 s at k = 300 -- PHLAME's swing-up scenario, on which the
landing from the plan grew its residual 2.4e-3 -> 1.8 -> 4.4 and the command ended `missed`
11 from the goal.  The delivered torques are replayed here by Pinocchio's ``aba`` in RK4
steps of this test's own, independently of the tool's numbers."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from motionsketch_cli import load_problem, solve, write_result
from motionsketch_cli.backends.pinocchio.kinematics import available
from motionsketch_cli.controls import landing
from motionsketch_cli.io.store import stored_control

pytestmark = [pytest.mark.skipif(not available(), reason="needs the robots extra (Pinocchio)"),
              pytest.mark.slow]


def link(name: str, mass: float) -> str:
    return (f'<link name="{name}"><inertial><origin xyz="-0.5 0 0"/><mass value="{mass}"/>'
            '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>')


def joint(name: str, parent: str, child: str, offset: float) -> str:
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{offset} 0 0"/><axis xyz="0 1 0"/>'
            '<limit lower="-100" upper="100" effort="1000" velocity="1000"/></joint>')


URDF = ('<?xml version="1.0"?><robot name="point_mass_double_pendulum">'
        '<link name="base"/>' + link("upper", 1.0) + link("lower", 1.0)
        + joint("shoulder", "base", "upper", 0.0) + joint("elbow", "upper", "lower", -1.0)
        + "</robot>")

PROBLEM = """\
name: swing_up
robot: {urdf: swing.urdf, dynamics: true}
horizon: 2.0
start: {shoulder: -pi/2, elbow: 0, shoulder_dot: 0, elbow_dot: 0}
goal: {shoulder: pi/2, elbow: 0, shoulder_dot: 0, elbow_dot: 0}
solver: {method: steady, points: 200}
"""


def replayed_end(urdf: str, x0: np.ndarray, t: np.ndarray, control, substeps: int = 16
                 ) -> np.ndarray:
    import pinocchio as pin

    model = pin.buildModelFromUrdf(urdf)
    data, nv = model.createData(), model.nv

    def xdot(s: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[nv:], pin.aba(model, data, x[:nv], x[nv:], control(s))])

    x = np.asarray(x0, dtype=float)
    for a, b in zip(t[:-1], t[1:], strict=True):
        h = (b - a) / substeps
        for i in range(substeps):
            s = a + i * h
            k1 = xdot(s, x)
            k2 = xdot(s + h / 2, x + h / 2 * k1)
            k3 = xdot(s + h / 2, x + h / 2 * k2)
            k4 = xdot(s + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_the_swing_up_lands_by_continuation_in_its_defects(tmp_path):
    (tmp_path / "swing.urdf").write_text(URDF)
    (tmp_path / "swing.yaml").write_text(PROBLEM)
    problem = load_problem(tmp_path / "swing.yaml")
    solution = solve(problem)
    assert solution.steady.converged, solution.message
    # the landing from the plan alone does not land: the continuation is what did
    system, t = solution.system, solution.flow.t
    first = landing._correct(system, t, solution.controls.u, start=problem.start,
                             goal=problem.goal, v=solution.path, objective="change",
                             rcond=landing.FREE_RCOND, extrapolate=True)
    assert not first.converged and first.misses[-1] > 10 * first.misses[0]
    assert solution.status == "finished", solution.message
    assert "by continuation in the plan's defects" in solution.correction.message
    assert solution.corrected.errors.final_state_error < 1e-6
    # the pure GHF controls, open loop, end far away: an unstable system
    assert solution.controls.errors.final_state_error > 1.0
    out = write_result(tmp_path / "swing.h5", solution)
    with h5py.File(out) as f:
        control = stored_control(f, "corrected")
        knots = f["corrected/knots_t"][()]
    end = replayed_end(str(tmp_path / "swing.urdf"), problem.start, knots, control)
    assert np.linalg.norm(end - problem.goal) < 1e-6
