"""A robot's joint velocity limits: the file's own, and what they allow a robot with its
dynamics (issue 33, item 2).

::

    robot: {urdf: arm.urdf, dynamics: true, velocity_limits: {joint_4: 2.5}}   # rad/s (m/s)

``robot.velocity_limits: {JOINT: speed}`` replaces the URDF's ``<limit velocity=...>`` of those
joints, for everything that reads them: a robot with its dynamics' state limits (checked along
its path and kept by its plan and its landing) and a joint-space path's timing (:mod:`spec.
timing`).  With ``dynamics: true`` the ends must lie within the joints' position and velocity
limits, and no joint may have to travel farther than its speed allows over the horizon,
|q_goal - q_start| <= v_max T: a plan within the limits cannot exist otherwise (PHLAME's
Kinova scenarios 1, 2, 7, 8 and 9 ask 1.11-1.46 times as far in their 2 s), so the file is
refused at once, with the horizon that would do, instead of a solve that cannot succeed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from motionsketch_cli.errors import shorten
from motionsketch_cli.spec.yaml import Fields


def single_joint(fields: Fields, path: str, full: Any, joint: object, name: str) -> Any:
    """The joint ``joint`` of the model ``full`` (named ``name``) that a limit at ``path`` is
    given for, or the one-line error of a name that is no joint or of a joint that is not
    revolute or prismatic (one coordinate, one velocity)."""
    if not isinstance(joint, str) or not full.existJointName(joint):
        raise fields.error(path, f"`{shorten(joint)}` is not a joint of `{name}`")
    j = full.joints[full.getJointId(joint)]
    if j.nq != 1 or j.nv != 1:
        raise fields.error(path, f"`{joint}` has {j.nq} coordinates; only a revolute or "
                           "prismatic joint's limits can be given")
    return j


def override_speeds(fields: Fields, raw: dict, full: Any, name: str) -> None:
    """``robot.velocity_limits: {JOINT: speed}``: velocity limits that replace the model's."""
    given = fields.mapping(raw.get("velocity_limits"), "robot.velocity_limits", None)
    for joint, value in given.items():
        path = f"robot.velocity_limits.{joint}"
        j = single_joint(fields, path, full, joint, name)
        full.velocityLimit[j.idx_v] = fields.number(value, path, positive=True)


def check_ends(fields: Fields, names: tuple[str, ...], start: np.ndarray, goal: np.ndarray,
               limits: tuple[np.ndarray, np.ndarray], horizon: float) -> None:
    """The one-line error of ends (q, v) outside the state ``limits`` (lower, upper) of a
    robot with its dynamics, or of a joint that cannot cover its distance within its velocity
    limit over the ``horizon``."""
    lower, upper = limits
    for key, point in (("start", start), ("goal", goal)):
        outside = (point < lower - 1e-12) | (point > upper + 1e-12)
        if outside.any():
            i = int(np.argmax(outside))
            raise fields.error(f"{key}.{names[i]}", f"{point[i]:g} is outside the joint's "
                               f"limits [{lower[i]:g}, {upper[i]:g}] (the URDF's, or "
                               "robot.limits / robot.velocity_limits)")
    nv = len(start) // 2
    speed = upper[nv:]
    distance = np.abs(goal[:nv] - start[:nv])
    far = distance > speed * horizon
    if far.any():
        i = int(np.argmax(np.where(far, distance / speed, 0.0)))
        raise fields.error("horizon", (
            f"`{names[i]}` must move {distance[i]:.4g} from the start to the goal, farther "
            f"than its velocity limit {speed[i]:.4g} allows in {horizon:g} (at most "
            f"{speed[i] * horizon:.4g}): no motion within the limits exists; a horizon of at "
            f"least {float(np.max(distance[far] / speed[far])):.4g} might, or "
            "robot.velocity_limits"))
