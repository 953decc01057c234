"""A result's motion in the forms a robot's software takes (issue 32, deliverable 2):
``msketch export RESULT.h5 --format csv|json|moveit``.

What is exported is the timed path (``trajectory/``, :mod:`controls.timing`) where the
result has one, else the delivered path on its grid (``corrected/x``, else ``followed/x``)
at the times t of ``t`` (the horizon's), its velocities and accelerations those of its cubic
spline (not-a-knot) in t.  Three forms:

* ``csv``: a header ``time,NAME,...,NAME_velocity,...,NAME_acceleration,...`` and one row
  per time, every number as Python's ``repr`` (it reads back to the same double);
* ``json``: the shape of ROS's ``trajectory_msgs/JointTrajectory``: ``{"joint_names": [...],
  "points": [{"positions", "velocities", "accelerations", "effort": [], "time_from_start":
  {"sec", "nanosec"}}]}`` (the time rounded to the nanosecond, as the message holds it);
* ``moveit``: a MoveIt ``moveit_msgs/RobotTrajectory`` in YAML (``joint_trajectory`` as
  above, with its ``header``, and an empty ``multi_dof_joint_trajectory``), every value
  written as JSON (which YAML reads), so that any name is quoted.

The file is written whole or not at all (:func:`io.atomic.write_atomically`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motionsketch_cli.errors import OutputError
from motionsketch_cli.io.atomic import output_beside, write_atomically
from motionsketch_cli.io.store import StoredResult

#: The formats and their files' suffixes.
FORMATS = {"csv": ".csv", "json": ".json", "moveit": ".yaml"}


@dataclass(frozen=True)
class Motion:
    """What is exported: ``names`` (n,), times ``t`` (Q,), ``q``, ``qd``, ``qdd`` (Q, n) and
    where they come from (``trajectory`` or ``plan``)."""

    names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    origin: str


def motion_of(result: StoredResult) -> Motion:
    """The timed path of ``result``, else its delivered path on the grid (the module
    docstring)."""
    if result.trajectory is not None:
        tr = result.trajectory
        return Motion(result.state, tr["t"], tr["q"], tr["qd"], tr["qdd"], "trajectory")
    from scipy.interpolate import CubicSpline

    x = result.corrected_x if result.corrected_x is not None else result.followed
    spline = CubicSpline(result.t, x, axis=0)
    return Motion(result.state, result.t, x, spline(result.t, 1), spline(result.t, 2), "plan")


def stamp(t: float) -> dict[str, int]:
    """``time_from_start`` of a ROS message: whole seconds and nanoseconds (rounded)."""
    whole = math.floor(t)
    nano = round((t - whole) * 1e9)
    if nano >= 1_000_000_000:
        whole, nano = whole + 1, nano - 1_000_000_000
    return {"sec": int(whole), "nanosec": int(nano)}


def _points(motion: Motion) -> list[dict]:
    return [{"positions": motion.q[k].tolist(), "velocities": motion.qd[k].tolist(),
             "accelerations": motion.qdd[k].tolist(), "effort": [],
             "time_from_start": stamp(float(motion.t[k]))} for k in range(len(motion.t))]


def as_csv(motion: Motion) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["time", *motion.names, *(f"{n}_velocity" for n in motion.names),
                     *(f"{n}_acceleration" for n in motion.names)])
    for k in range(len(motion.t)):
        writer.writerow([repr(float(v)) for v in (motion.t[k], *motion.q[k], *motion.qd[k],
                                                   *motion.qdd[k])])
    return buffer.getvalue()


def as_json(motion: Motion) -> str:
    points = ",\n  ".join(json.dumps(point) for point in _points(motion))
    return f'{{"joint_names": {json.dumps(list(motion.names))},\n "points": [\n  {points}]}}\n'


def as_moveit(motion: Motion) -> str:
    lines = ["# a moveit_msgs/RobotTrajectory written by msketch export",
             "joint_trajectory:", '  header: {frame_id: ""}',
             f"  joint_names: {json.dumps(list(motion.names))}", "  points:"]
    lines += [f"    - {json.dumps(point)}" for point in _points(motion)]
    lines += ["multi_dof_joint_trajectory:", '  header: {frame_id: ""}',
              "  joint_names: []", "  points: []"]
    return "\n".join(lines) + "\n"


def export_path(output: Path | None, result_file: Path, form: str) -> Path:
    """The file ``-o`` names (a folder takes ``RESULT.SUFFIX``; default beside the result),
    checked before any work: never the result itself, a link, a pipe."""
    if form not in FORMATS:
        raise OutputError(f"expected one of {', '.join(FORMATS)}, got `{form}`",
                          field="--format")
    return output_beside(output, result_file, FORMATS[form])


def export(result: StoredResult, form: str, output: Path) -> Motion:
    """Write ``result``'s motion as ``form`` to ``output`` (atomically); what was written."""
    motion = motion_of(result)
    if not all(np.isfinite(a).all() for a in (motion.t, motion.q, motion.qd, motion.qdd)):
        raise OutputError("its path is not finite (the solve failed): nothing to export")
    text = {"csv": as_csv, "json": as_json, "moveit": as_moveit}[form](motion)
    write_atomically(output, text.encode("utf-8"))
    return motion
