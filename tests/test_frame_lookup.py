"""Frames named by a joint and by its link (PHLAME's Digit: Pinocchio's lookup by name alone
raises "Several frames match"): the link's body frame is the one kept from an obstacle, and
the problem solves (:meth:`backends.pinocchio.kinematics.Kinematics.frame_ids`)."""

from __future__ import annotations

import pytest

pin = pytest.importorskip("pinocchio")

from motionsketch_cli import load_problem, solve  # noqa: E402
from motionsketch_cli.status import Status  # noqa: E402

URDF = """<robot name="shared_names">
  <link name="base"/>
  <link name="arm"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0"
    ixz="0" iyz="0"/></inertial></link>
  <joint name="arm" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <link name="tip"/>
  <joint name="tip_joint" type="fixed"><parent link="arm"/><child link="tip"/>
    <origin xyz="0.4 0 0"/></joint>
</robot>
"""


def test_a_link_that_shares_its_joints_name_is_found_by_its_body_frame(tmp_path):
    (tmp_path / "shared.urdf").write_text(URDF)
    (tmp_path / "p.yaml").write_text("""name: shared_names
robot: {urdf: shared.urdf}
start: [-0.8]
goal: [0.8]
obstacles:
  - {type: sphere, center: [0.6, 0.0, 0.0], radius: 0.05, frames: [arm, tip]}
""")
    model = pin.buildModelFromUrdf(str(tmp_path / "shared.urdf"))
    with pytest.raises(ValueError, match="Several frames"):
        model.getFrameId("arm")
    problem = load_problem(tmp_path / "p.yaml")
    kin = problem.system.kinematics
    (arm,) = kin.frame_ids(("arm",))
    assert kin.model.frames[arm].type == pin.BODY and kin.model.frames[arm].name == "arm"
    solution = solve(problem)
    assert solution.status is Status.FINISHED, solution.message
    # the tip (0.4 m beyond the joint at x = 0.3) swings around the sphere at x = 0.6 on the
    # far side of its circle: it never comes within the radius of it
    assert solution.delivered.errors.min_clearance > 0
    assert abs(solution.delivered.followed[-1, 0] - 0.8) < 1e-8
