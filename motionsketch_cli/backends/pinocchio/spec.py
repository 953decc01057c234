"""The robot sections of a problem file: ``robot``, ``tasks`` and ``goal: move`` (issue 11).

::

    robot:
      model: panda                 # an example-robot-data name, or  urdf: FILE  (beside the file)
      locked: {panda_finger_joint1: 0, panda_finger_joint2: 0}   # joints held fixed
    tasks:                         # holonomic constraints on frames, world coordinates
      - {frame: panda_hand_tcp, plane: {normal: [0, 0, 1]}}      # through its start position
      - {frame: panda_hand_tcp, orientation: fixed}              # keeps its start orientation
      # {frame: F, line: {direction: [dx, dy, dz]}}, {frame: F, point: fixed},
      # {frame: F, axis: {local: [0, 0, 1]}}  (that axis keeps its start direction)
    start: {panda_joint1: 0, ...}  # joint values by name, or a list in joint order
    goal:
      move: {frame: panda_hand_tcp, by: [0, 0.3, 0]}             # IK keeping every task
    # or either end as a pose, by IK within the joint limits (:mod:`ik`), from `seed`, else
    # the neutral (a start) or the start (a goal):
    # goal: {frame: panda_hand_tcp, position: [x, y, z], orientation: [qx, qy, qz, qw]}

Without ``tasks`` the problem is a motion in joint space: no constraint, G = I.
    metric: {k: 1.0e4}             # the projector form; barrier: {form: distance} builds the
                                   # shapes' barrier on their exact distance (:mod:`spec.distance`)
    sketch: {...}                  # optional; default: the straight line in joint space, or
                                   # with obstacles a planner's path where it collides
                                   # ({planner: auto|rrt_connect|none}, :mod:`sketch`)
    solver: {method: steady}

The state is the unlocked joints, named by their joint names; everything else (``solver``,
``sketch``, ``metric.k``) is read as for symbolic problems.  Errors are the usual one-line
``FILE:LINE: field: message`` (exit 2): an unknown model, joint or frame, a start outside
the joint limits, a goal off a task, an IK that does not converge (with how far it got).
``obstacles`` (and those of ``scene: FILE``, :mod:`spec.scene`, a MoveIt PlanningScene's
among them) are spheres, boxes, cylinders and capsules in world coordinates kept from the
listed ``frames`` (:mod:`spec.obstacles`), with the barrier of ``metric.barrier`` as for
symbolic problems::

    obstacles:
      - {type: sphere, center: [0.45, 0.15, 0.48], radius: 0.05, margin: 0.01,
         frames: [panda_hand_tcp]}
"""

from __future__ import annotations

import dataclasses
import functools
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.backends.pinocchio import ik, kinematics, urdf, worldmesh
from motionsketch_cli.backends.pinocchio.collision import (
    Body,
    allowed_links,
    body_obstacles,
    load_body,
)
from motionsketch_cli.backends.pinocchio.defaults import (
    descent_first,
    dynamics_solver,
    robot_solver,
)
from motionsketch_cli.backends.pinocchio.efforts import bind_on, effort_weights, torque_limits
from motionsketch_cli.backends.pinocchio.reach import parse_reach
from motionsketch_cli.backends.pinocchio.selfchecks import check_self_clear, parse_self_pairs
from motionsketch_cli.backends.pinocchio.selfcollision import SelfPairs
from motionsketch_cli.backends.pinocchio.sketch import ends_clear, robot_sketch
from motionsketch_cli.backends.pinocchio.speeds import check_ends, override_speeds, single_joint
from motionsketch_cli.backends.pinocchio.tasks import KINDS, Equation, equations, evaluate
from motionsketch_cli.errors import shorten
from motionsketch_cli.lazy import library
from motionsketch_cli.spec import limits, sections
from motionsketch_cli.spec.distance import FORMS
from motionsketch_cli.spec.obstacles import SHAPES, FrameObstacle
from motionsketch_cli.spec.problem import DRIFT_FORM, Problem
from motionsketch_cli.spec.scene import WORLD_FRAMES, placed
from motionsketch_cli.spec.sections import METRIC_KEYS, numbers
from motionsketch_cli.spec.solver import defaults, parse_solver
from motionsketch_cli.spec.timing import parse_timing
from motionsketch_cli.spec.yaml import Fields

if TYPE_CHECKING:
    import sympy as sp
else:
    sp = library("sympy")

ROBOT_TOP_KEYS = ("name", "description", "robot", "tasks", "metric", "start", "goal",
                  "sketch", "solver", "obstacles", "scene", "horizon", "timing")
ROBOT_KEYS = ("model", "urdf", "locked", "dynamics", "actuated", "collision", "limits",
              "self_collision", "self_margin", "srdf", "torque_limits", "effort_weights",
              "velocity_limits")
GOAL_MOVE_KEYS = ("frame", "by")
#: A pose end, ``start``/``goal: {frame, position, orientation, seed}``, solved by IK.
POSE_KEYS = ("frame", "position", "orientation", "seed")
#: The robot's obstacles: shapes in the world's x, y, z, kept from frames.
ROBOT_SHAPES = ("sphere", "box", "cylinder", "capsule", "mesh")
#: The largest URDF read (the Panda's is 20 KiB).
URDF_BYTES = 8 * limits.MAX_FILE_BYTES
#: Largest task residual accepted at the start (by construction 0) and the goal.
TASK_TOL = 1e-9
#: Largest residual of ``goal: move``'s IK (damped least squares on [tasks; position error]).
MOVE_TOL = 1e-9


@dataclass(frozen=True)
class RobotSpec:
    """What a robot problem adds to :class:`spec.problem.Problem`."""

    model: str
    urdf: str | None
    locked: dict[str, float]
    tasks: tuple[tuple[str, Any, str], ...]  # (kind, spec, frame)
    equations: tuple[Equation, ...]
    frames: tuple[str, ...]
    ik_residual: float = 0.0
    ik_iterations: int = 0
    #: How each end given as a pose was solved (:class:`EndPose`), by ``start``/``goal``.
    poses: tuple[tuple[str, EndPose], ...] = ()
    kinematics: Any = field(default=None, repr=False, compare=False)
    dynamics: bool = False  # the state is (q, v) and the system has drift (issue 12)
    input_matrix: Any = field(default=None, repr=False, compare=False)
    input_names: tuple[str, ...] = ()
    #: The collision spheres (:class:`collision.Body`), where obstacles may be kept from them.
    body: Body | None = field(default=None, repr=False, compare=False)
    #: The sphere pairs kept apart (:class:`selfcollision.SelfPairs`), or None.
    self_pairs: SelfPairs | None = field(default=None, repr=False, compare=False)
    #: Whether the joints' position limits enter the barrier (:mod:`joint_limits`).
    enforce_limits: bool = True
    #: The planner's path the sketch follows (:class:`planner.Plan`), or None.
    plan: Any = field(default=None, repr=False, compare=False)
    #: The world shapes' barrier function (``metric.barrier.form``, :mod:`spec.distance`).
    barrier_form: str = "superellipse"
    #: The barrier's reach (``metric.barrier.reach``, :mod:`reach`), or None.
    barrier_reach: float | None = None
    #: With ``dynamics``: the limits |u_i| <= l_i of the controls (:mod:`efforts`), or None.
    torque_limits: Any = field(default=None, repr=False, compare=False)
    #: With ``dynamics``: the weights of the effort per actuated joint (:mod:`efforts`).
    effort_weights: Any = field(default=None, repr=False, compare=False)
    #: With ``dynamics``: the obstacles at joint values (the problem's are at states,
    #: :func:`on_states`), for the joint-space model that measures them.
    obstacles: tuple = field(default=(), repr=False, compare=False)


class JointsOf:
    """A frame obstacle's ``positions`` at states (q, v) of a robot with its dynamics: those
    of the joint values q, the first ``nv`` entries (a class, not a closure: a problem is
    pickled to a sweep's workers)."""

    def __init__(self, positions: Any, nv: int) -> None:
        self.positions, self.nv = positions, nv

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.positions(np.asarray(x, dtype=float)[..., : self.nv])


def on_states(obstacles: tuple[FrameObstacle, ...], nv: int) -> tuple[FrameObstacle, ...]:
    """The frame ``obstacles`` measured at states (q, v) (:class:`JointsOf`)."""
    return tuple(dataclasses.replace(o, positions=JointsOf(o.positions, nv))
                 for o in obstacles)


@dataclass(frozen=True)
class EndPose:
    """An end given as a frame's pose and what its inverse kinematics reached."""

    frame: str
    position: tuple[float, ...]
    orientation: tuple[float, ...] | None  # [x, y, z, w], unit
    seed: str  # where the IK started: `neutral`, `seed` or `start`
    iterations: int
    residual: float  # |r| over the pose (and the tasks, for a goal)
    position_error: float  # metres
    orientation_error: float  # radians (0 without an orientation)


def _vector3(fields: Fields, raw: Any, path: str) -> np.ndarray:
    """A world vector (x, y, z): three constants, within the states' range."""
    return numbers(fields, raw, path, 3, {})


def _load(fields: Fields, source: str
          ) -> tuple[kinematics.Kinematics, str, str | None, dict[str, float]]:
    raw = fields.mapping(fields.data.get("robot"), "robot", ROBOT_KEYS)
    if not kinematics.available():
        raise fields.error("robot", f"robot problems need Pinocchio: {kinematics.INSTALL}")
    if ("model" in raw) == ("urdf" in raw):
        raise fields.error("robot", "give exactly one of `model: NAME` (example-robot-data) "
                           "and `urdf: FILE`")
    urdf_text, path = None, None
    if "model" in raw:
        name = raw["model"]
        if not isinstance(name, str) or not name.isidentifier():
            raise fields.error("robot.model", f"`{shorten(name)}` is not a robot name")
        try:
            full = kinematics.load_model(name, None)
        except Exception as exc:  # noqa: BLE001 -- erd's errors for unknown names vary
            raise fields.error("robot.model", f"unknown robot `{name}` ({shorten(exc)})"
                               ) from None
    else:
        rel = raw["urdf"]
        # beside the problem file (or where the user allowed), a regular file, capped; the
        # model is built from the text read, never from the path again (no second read)
        path, urdf_text = fields.file(rel, "robot.urdf", URDF_BYTES)
        full = _checked_model(fields, raw, rel, urdf_text)
        name = path.stem
    # the collision spheres, as frames of the model, where an obstacle may be kept from them
    body = None
    if ("collision" in raw or raw.get("self_collision") is True or fields.data.get("obstacles")
            or fields.data.get("scene")):
        body = load_body(fields, raw, raw.get("model"), urdf_text, full, path)
    _override_limits(fields, raw, full, name)
    override_speeds(fields, raw, full, name)
    locked_raw = fields.mapping(raw.get("locked"), "robot.locked", None)
    locked = {}
    for joint, value in locked_raw.items():
        if not full.existJointName(joint):
            raise fields.error(f"robot.locked.{joint}", f"`{shorten(joint)}` is not a joint of "
                               f"`{name}`")
        locked[joint] = fields.number(value, f"robot.locked.{joint}")
        j = full.joints[full.getJointId(joint)]
        if j.nq == 1:
            low, high = full.lowerPositionLimit[j.idx_q], full.upperPositionLimit[j.idx_q]
            if not low - 1e-12 <= locked[joint] <= high + 1e-12:
                raise fields.error(f"robot.locked.{joint}", f"{locked[joint]:g} is outside "
                                   f"the joint's limits [{low:g}, {high:g}]")
    try:
        kin = kinematics.Kinematics.build(full, locked)
    except ValueError as exc:
        raise fields.error("robot", str(exc)) from None
    if not kin.joint_names:
        raise fields.error("robot", f"`{name}` has no movable joint that is not locked: "
                           "nothing moves, there is no motion to plan")
    if len(kin.joint_names) > limits.MAX_STATES:
        raise fields.error("robot", f"{len(kin.joint_names)} joints; at most "
                           f"{limits.MAX_STATES} states are supported (lock some)")
    return kin, name, urdf_text, locked, body


def _override_limits(fields: Fields, raw: dict, full: Any, name: str) -> None:
    """``robot.limits: {JOINT: [lower, upper]}``: position limits that replace the model's
    (a URDF's, example-robot-data's) for the checks of the ends, the IK and the paths."""
    given = fields.mapping(raw.get("limits"), "robot.limits", None)
    for joint, bounds in given.items():
        path = f"robot.limits.{joint}"
        j = single_joint(fields, path, full, joint, name)
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise fields.error(path, "expected [lower, upper]")
        low, high = (fields.number(b, f"{path}[{i}]") for i, b in enumerate(bounds))
        if not low < high:
            raise fields.error(path, f"expected lower < upper, got [{low:g}, {high:g}]")
        full.lowerPositionLimit[j.idx_q], full.upperPositionLimit[j.idx_q] = low, high


def _checked_model(fields: Fields, raw: dict, rel: str, text: str) -> Any:
    """The model of the URDF ``text``, checked before Pinocchio sees it (:mod:`urdf`): its
    size, its tree, its numbers, the movable joints not locked within the states' limit,
    and with ``dynamics: true`` no joint that moves no mass; built from the text checked."""
    try:
        summary = urdf.check(text)
    except urdf.InvalidUrdf as exc:
        raise fields.error("robot.urdf", f"the URDF `{rel}` {exc}") from None
    locked = raw.get("locked")
    locked = set(locked) if isinstance(locked, dict) else set()
    free = [j for j in summary.movable if j not in locked]
    if len(free) > limits.MAX_STATES:
        raise fields.error("robot", f"the URDF `{rel}` has {len(free)} movable joints not "
                           f"locked; at most {limits.MAX_STATES} states are supported (lock "
                           "some)")
    mimic = next((summary.joints[j] for j in free if summary.joints[j].mimic), None)
    if mimic is not None:  # Pinocchio would read it as a joint of its own, free to move
        raise fields.error("robot.urdf", f"the URDF `{rel}` line {mimic.line}: joint "
                           f"`{mimic.name}` mimics `{shorten(mimic.mimic)}`, which is not "
                           "modelled (the plan would move it on its own); lock it in "
                           "`robot.locked`, or remove its <mimic>")
    if raw.get("dynamics") is True:
        joint = urdf.zero_inertia(summary, tuple(free))
        if joint is not None:
            raise fields.error("robot.urdf", f"the URDF `{rel}` line {joint.line}: joint "
                               f"`{joint.name}` moves link `{joint.child}` and what it "
                               "carries, which have no mass and no inertia: the mass matrix "
                               "is singular; give the link a mass (an <inertial>)")
    try:
        return kinematics.model_from_xml(text)
    except (ValueError, RuntimeError) as exc:
        raise fields.error("robot.urdf", f"cannot read the URDF `{rel}`: {shorten(exc, 160)}"
                           ) from None


def _tasks(fields: Fields, kin: kinematics.Kinematics, start: np.ndarray
           ) -> tuple[tuple[tuple[str, Any, str], ...], list[Equation]]:
    raw = fields.data.get("tasks")
    if raw is None or raw == []:  # a joint-space motion: no holonomic constraints
        return (), []
    if not isinstance(raw, list):
        raise fields.error("tasks", "expected a list of tasks on frames, e.g. "
                           "`- {frame: tool, plane: {normal: [0, 0, 1]}}` (or no `tasks` "
                           "for a motion in joint space)")
    tasks, eqs = [], []
    for j, task in enumerate(raw):
        path = f"tasks[{j}]"
        task = fields.mapping(task, path, ("frame",) + KINDS)
        frame = task.get("frame")
        if not isinstance(frame, str) or not kin.has_frame(frame):
            raise fields.error(f"{path}.frame", f"`{shorten(frame)}` is not a frame of the robot")
        kinds = [k for k in KINDS if k in task]
        if len(kinds) != 1:
            raise fields.error(path, f"give exactly one of {', '.join(KINDS)}")
        kind = kinds[0]
        spec: Any = task[kind]
        where = f"{path}.{kind}"
        if kind in ("point", "orientation"):
            if spec != "fixed":
                raise fields.error(where, f"expected `fixed`, got `{shorten(spec)}`")
        else:
            key = {"plane": "normal", "line": "direction", "axis": "local"}[kind]
            spec = _vector3(fields, fields.mapping(spec, where, (key,)).get(key),
                            f"{where}.{key}")
            if not np.linalg.norm(spec) > 1e-12:
                raise fields.error(f"{where}.{key}", "expected a nonzero vector")
        p0, R0 = kin.placement(start, frame)
        tasks.append((kind, spec if isinstance(spec, str) else spec.tolist(), frame))
        eqs += equations(kind, spec, frame, p0, R0, path)
    if len(eqs) >= kin.model.nq:
        raise fields.error("tasks", f"{len(eqs)} task equations leave no freedom to the "
                           f"{kin.model.nq} joints; drop some")
    return tuple(tasks), eqs


def _residual(kin: kinematics.Kinematics, eqs: list[Equation], frames: tuple[str, ...],
              q: np.ndarray) -> np.ndarray:
    return evaluate(eqs, kin.frames(q[None], frames), 0)[0][0]


def _frame(fields: Fields, kin: kinematics.Kinematics, raw: Any, path: str) -> str:
    if not isinstance(raw, str) or not kin.has_frame(raw):
        raise fields.error(path, f"`{shorten(raw)}` is not a frame of the robot")
    return raw


def _with_tasks(kin: kinematics.Kinematics, eqs: list[Equation], frames: tuple[str, ...],
                frame: str, pose: Any) -> Any:
    """``q -> (r, A)``: the tasks' residuals (kept) on top of ``pose(p, R, J)``'s."""
    names = tuple(dict.fromkeys(frames + (frame,)))

    def residual(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        kin_q = kin.frames(q[None], names)
        p, R, J = (a[0] for a in kin_q[frame])
        r, A = pose(p, R, J)
        if not eqs:
            return r, A
        c, dc = evaluate(eqs, kin_q, 0)
        return np.concatenate([c[0], r]), np.vstack([dc[0].T, A])

    return residual


def _ik(fields: Fields, kin: kinematics.Kinematics, eqs: list[Equation],
        frames: tuple[str, ...], start: np.ndarray, move: dict) -> tuple[np.ndarray, float, int]:
    """``goal: move``: the joints that put ``frame``'s origin at its start position + ``by``
    with every task kept, by damped least squares from the start within the joint limits
    (:mod:`ik`)."""
    frame = _frame(fields, kin, move.get("frame"), "goal.move.frame")
    by = _vector3(fields, move.get("by"), "goal.move.by")
    target = kin.placement(start, frame)[0] + by
    solved = ik.solve(_with_tasks(kin, eqs, frames, frame, lambda p, R, J: (p - target, J[:3])),
                      start, kin.lower, kin.upper, tol=MOVE_TOL)
    if not solved.converged:
        raise fields.error("goal.move", f"the inverse kinematics did not converge: after "
                           f"{solved.iterations} "
                           f"iterations the frame and the tasks are {solved.residual:.2g} off; "
                           "a task may forbid this move, or it is out of reach within the "
                           "joint limits")
    return solved.q, solved.residual, solved.iterations


def is_pose(raw: Any) -> bool:
    """Whether an end is a frame's pose (``{frame: ..., position: ...}``), not joint values."""
    return isinstance(raw, dict) and "frame" in raw


def _pose(fields: Fields, kin: kinematics.Kinematics, eqs: list[Equation],
          frames: tuple[str, ...], key: str, seed: np.ndarray, seed_name: str
          ) -> tuple[np.ndarray, EndPose]:
    """``start``/``goal: {frame, position, orientation, seed}``: the joints within their
    limits that put ``frame`` at ``position`` (world, metres) with ``orientation`` (a unit
    quaternion [x, y, z, w], optional), every task kept (a goal's), by damped least squares
    from ``seed`` (joint values; default ``seed_name``'s)."""
    raw = fields.mapping(fields.data[key], key, POSE_KEYS)
    frame = _frame(fields, kin, raw.get("frame"), f"{key}.frame")
    if "position" not in raw:
        raise fields.error(key, "a pose needs `position: [x, y, z]` (world, metres) and "
                           "optionally `orientation: [qx, qy, qz, qw]`")
    position = _vector3(fields, raw.get("position"), f"{key}.position")
    rotation = quaternion = None
    if raw.get("orientation") is not None:
        quaternion = numbers(fields, raw["orientation"], f"{key}.orientation", 4, {})
        norm = float(np.linalg.norm(quaternion))
        if not abs(norm - 1) <= ik.UNIT_TOL:
            raise fields.error(f"{key}.orientation", f"expected a unit quaternion [qx, qy, "
                               f"qz, qw], got one of norm {norm:.6g}; normalise it")
        quaternion = quaternion / norm
        rotation = ik.quaternion_matrix(quaternion)
    if raw.get("seed") is not None:
        seed = sections.point(fields, f"{key}.seed", kin.joint_names, {}, raw=raw["seed"])
        seed_name = "seed"
    solved = ik.solve(_with_tasks(kin, eqs, frames, frame, lambda p, R, J: ik.pose_residual(
        p, R, J, position, rotation)), seed, kin.lower, kin.upper)
    p, R, _ = kin.frames(solved.q[None], (frame,))[frame]
    dp, angle = ik.pose_errors(p[0], R[0], position, rotation)
    if not solved.converged:
        tasks = (f", the tasks {float(np.abs(_residual(kin, eqs, frames, solved.q)).max()):.2g}"
                 " off" if eqs else "")
        raise fields.error(f"{key}.position", f"no joint values within the limits put "
                           f"`{frame}` there: after {solved.iterations} iterations of the "
                           f"inverse kinematics from the {seed_name} it is {dp:.3g} m away"
                           + (f" and {angle:.3g} rad turned" if rotation is not None else "")
                           + f"{tasks}; the pose may be out of reach (or give a `seed` "
                           "nearer it)")
    return solved.q, EndPose(
        frame=frame, position=tuple(position.tolist()),
        orientation=None if quaternion is None else tuple(quaternion.tolist()),
        seed=seed_name, iterations=solved.iterations, residual=solved.residual,
        position_error=dp, orientation_error=angle)


def robot_problem(fields: Fields, text: str, source: str) -> Problem:
    """Validate a robot problem file (see the module docstring)."""
    data, lines = fields.data, fields.lines
    fields.mapping(data, "", ROBOT_TOP_KEYS)
    kin, model_name, urdf_text, locked, body = _load(fields, source)
    raw_robot = data.get("robot") or {}
    dynamics = raw_robot.get("dynamics", False)
    if not isinstance(dynamics, bool):
        raise fields.error("robot.dynamics", f"expected true or false, got `{shorten(dynamics)}`")
    if dynamics:
        return _dynamics_problem(fields, text, source, kin, model_name, urdf_text, locked,
                                 body)
    for key in ("horizon",):
        if key in data:
            raise fields.error(key, "a robot without `dynamics: true` moves by its joint "
                               "velocities: it has no horizon")
    for key in ("actuated", "torque_limits", "effort_weights"):
        if key in raw_robot:
            raise fields.error(f"robot.{key}", "inputs are a robot's with `dynamics: true`")
    names = kin.joint_names
    poses = []
    if is_pose(data.get("start")):  # from the neutral pose (or `seed`), no task yet
        start, pose = _pose(fields, kin, [], (), "start", kin.neutral(), "neutral")
        poses.append(("start", pose))
    else:
        start = sections.point(fields, "start", names, {})
    outside = (start < kin.lower - 1e-12) | (start > kin.upper + 1e-12)
    if outside.any():
        i = int(np.argmax(outside))
        raise fields.error(f"start.{names[i]}", f"{start[i]:g} is outside the joint's limits "
                           f"[{kin.lower[i]:g}, {kin.upper[i]:g}]")
    tasks, eqs = _tasks(fields, kin, start)
    frames = tuple(dict.fromkeys(eq.frame for eq in eqs))
    raw_goal = data.get("goal")
    residual, iterations = 0.0, 0
    if isinstance(raw_goal, dict) and "move" in raw_goal:
        fields.mapping(raw_goal, "goal", ("move",))
        move = fields.mapping(raw_goal["move"], "goal.move", GOAL_MOVE_KEYS)
        goal, residual, iterations = _ik(fields, kin, eqs, frames, start, move)
    elif is_pose(raw_goal):  # from the start (or `seed`), every task kept
        goal, pose = _pose(fields, kin, eqs, frames, "goal", start, "start")
        residual, iterations = pose.residual, pose.iterations
        poses.append(("goal", pose))
    else:
        goal = sections.point(fields, "goal", names, {})
        off = np.abs(_residual(kin, eqs, frames, goal)) if eqs else np.zeros(1)
        if off.max() > TASK_TOL:
            j = int(np.argmax(off))
            raise fields.error("goal", f"violates {eqs[j].label} by {off[j]:.3g} (tolerance "
                               f"{TASK_TOL:g}); move the goal onto every task, or use "
                               "`goal: move`")
    outside = (goal < kin.lower - 1e-9) | (goal > kin.upper + 1e-9)
    if outside.any():
        i = int(np.argmax(outside))
        raise fields.error("goal", f"joint `{names[i]}` ends at {goal[i]:.4g}, outside its "
                           f"limits [{kin.lower[i]:g}, {kin.upper[i]:g}]")
    metric = fields.mapping(data.get("metric"), "metric", METRIC_KEYS)
    k = sections.metric_k(fields, metric)
    if metric.get("form", "projector") != "projector":
        raise fields.error("metric.form", "a robot's metric is the projector form (it needs no "
                           "admissible basis); drop `form`")
    barrier = sections.barrier_parameters(fields, metric, ("form", "reach"))
    form = (metric.get("barrier") or {}).get("form", "superellipse")
    if form not in FORMS:
        raise fields.error("metric.barrier.form", f"expected one of {', '.join(FORMS)}, got "
                           f"`{shorten(form)}`")
    reach = parse_reach(fields, metric.get("barrier") or {}, form)
    obstacles, places, scene = _obstacles(fields, kin, start, body)
    pairs = parse_self_pairs(fields, kin, body, obstacles,
                            scene.allowed if scene is not None else frozenset())
    if obstacles and not ends_clear(obstacles, pairs, kin, start, goal):  # then: which
        sections.check_ends_clear(fields, obstacles, start, goal, places)  # each one's frames
    worldmesh.check_ends_outside(fields, obstacles, start, goal)  # a closed mesh's inside
    for key, point in (("start", start), ("goal", goal)):
        check_self_clear(fields, key, pairs, kin, point[None])
    name, description = sections.name_and_description(fields, source)
    solver = parse_solver(fields, defaults(holonomic_projector=True, obstacles=bool(obstacles)))
    sketch, plan, clear = robot_sketch(fields, names, start, goal, solver.points,
                                       obstacles, pairs, kin, form)
    solver = robot_solver(solver, data.get("solver") or {}, planned=plan is not None,
                          form=form, tasks=bool(tasks), obstacles=obstacles)
    spec = RobotSpec(model=model_name, urdf=urdf_text, locked=locked, tasks=tasks,
                     equations=tuple(eqs), frames=frames, ik_residual=residual,
                     ik_iterations=iterations, poses=tuple(poses), kinematics=kin,
                     body=body, self_pairs=pairs, plan=plan, barrier_form=form,
                     barrier_reach=reach)
    if not clear:  # the native checker found it touching something: which, and where
        sections.check_sketch_clear(fields, obstacles, sketch, solver.points, places)
        if pairs is not None:
            t = np.linspace(0.0, 1.0, max(solver.points, 1001))
            check_self_clear(fields, "sketch", pairs, kin, sketch(t), t)
    return Problem(name=name, description=description, state_names=names, k=k,
                   form="projector", start=start, goal=goal, solver=solver, sketch=sketch,
                   obstacles=obstacles, barrier=barrier, backend="pinocchio", system=spec,
                   source=source, text=text, lines=lines,
                   timing=parse_timing(fields, names, kin.velocity))


def _dynamics_problem(fields: Fields, text: str, source: str, kin: kinematics.Kinematics,
                      model_name: str, urdf_text: str | None, locked: dict[str, float],
                      body: Body | None) -> Problem:
    """``robot: {..., dynamics: true}``: the joints and their velocities as the state, the
    dynamics from Pinocchio (:mod:`backends.pinocchio.dynamic`), the affine GHF's energy metric;
    the world's shapes and the self pairs as a joint-space robot's (kept from frames or the
    collision spheres; the ends and the sketch checked clear at their joint values), measured
    at the states (:func:`on_states`)."""
    data = fields.data
    if data.get("tasks"):
        raise fields.error("tasks", "`tasks` are not supported with `dynamics: true` yet")
    joints = list(kin.joint_names)
    names = tuple(joints + sections.velocity_names(joints))
    parse_timing(fields, names, drifting=True)  # refused: the horizon is physical already
    state = tuple(sp.Symbol(nm, real=True) for nm in names)
    start = sections.point(fields, "start", names, {})
    goal = sections.point(fields, "goal", names, {})
    raw = data["robot"]
    actuated = raw.get("actuated", joints)
    if not isinstance(actuated, list) or not actuated:
        raise fields.error("robot.actuated", f"expected a list of joints out of {joints}")
    for i, joint in enumerate(actuated):
        if joint not in joints or joint in actuated[:i]:
            raise fields.error(f"robot.actuated[{i}]", f"`{shorten(joint)}` is not a joint "
                               f"(once); the joints are {joints}")
    B = np.eye(len(joints))[:, [joints.index(j) for j in actuated]]
    torques = torque_limits(fields, raw, kin.effort, joints, actuated)
    weights = effort_weights(fields, raw, actuated)
    horizon = fields.number(data.get("horizon", 1.0), "horizon", positive=True)
    speed = np.where(kin.velocity > 0.0, kin.velocity, np.inf)
    check_ends(fields, names, start, goal, (np.concatenate([kin.lower, -speed]),
                                            np.concatenate([kin.upper, speed])), horizon)
    metric = fields.mapping(data.get("metric"), "metric", METRIC_KEYS)
    k = sections.metric_k(fields, metric)
    if metric.get("form", "energy") != "energy":
        raise fields.error("metric.form", DRIFT_FORM)
    barrier = sections.barrier_parameters(fields, metric)
    nv = len(joints)
    joint_obstacles, places, scene = _obstacles(fields, kin, start[:nv], body)
    pairs = parse_self_pairs(fields, kin, body, joint_obstacles,
                            scene.allowed if scene is not None else frozenset())
    if joint_obstacles and not ends_clear(joint_obstacles, pairs, kin, start[:nv], goal[:nv]):
        obstacles = on_states(joint_obstacles, nv)
        sections.check_ends_clear(fields, obstacles, start, goal, places)
    worldmesh.check_ends_outside(fields, joint_obstacles, start[:nv], goal[:nv])
    for key, point in (("start", start), ("goal", goal)):
        check_self_clear(fields, key, pairs, kin, point[None, :nv])
    name, description = sections.name_and_description(fields, source)
    spec = RobotSpec(model=model_name, urdf=urdf_text, locked=locked, tasks=(), equations=(),
                     frames=(), kinematics=kin, dynamics=True, input_matrix=B,
                     input_names=tuple(f"tau_{j}" for j in actuated), body=body,
                     self_pairs=pairs, obstacles=joint_obstacles, torque_limits=torques,
                     effort_weights=weights)
    expressions = sections.sketch_expressions(
        fields, state, {}, start, goal, horizon,
        sections.consistent_sketch(start, goal, len(joints), horizon))
    solver = parse_solver(fields, defaults(drifting=True))
    sketch = sections.sketch(fields, names, expressions, solver.points)
    if (joint_obstacles or pairs is not None or weights is not None
            or bind_on(kin, B, torques, sketch, horizon)):
        solver = dynamics_solver(solver, data.get("solver") or {})
    else:
        solver = descent_first(solver, data.get("solver") or {})
    obstacles = on_states(joint_obstacles, nv)
    sections.check_sketch_clear(fields, obstacles, sketch, solver.points, places)
    if pairs is not None:
        t = np.linspace(0.0, 1.0, max(solver.points, 1001))
        check_self_clear(fields, "sketch", pairs, kin, sketch(t)[:, :nv], t)
    return Problem(name=name, description=description, state_names=names, k=k,
                   form="energy", start=start, goal=goal, solver=solver, sketch=sketch,
                   obstacles=obstacles, barrier=barrier, horizon=horizon, drifting=True,
                   backend="pinocchio", system=spec, source=source, text=text,
                   lines=fields.lines)


def _obstacles(fields: Fields, kin: kinematics.Kinematics, start: np.ndarray,
               body: Body | None = None
               ) -> tuple[tuple[FrameObstacle, ...], sections.Places, Any]:
    """``obstacles`` and those of ``scene`` (:mod:`spec.scene`): shapes in world
    coordinates, each kept from its ``frames`` (a scene's obstacles: from the scene's
    ``frames`` where they name none), or without frames from the robot's ``body`` (its
    collision spheres, :mod:`collision`), where each was given, and the scene (or None)."""
    listed, scene = sections.listed_obstacles(fields)
    if scene is not None and scene.frames is not None:
        for i, frame in enumerate(scene.frames):
            if not kin.has_frame(frame):
                own, at = scene.frames_at
                raise own.error(f"{at}[{i}]", f"`{shorten(frame)}` is not a frame of the "
                                "robot")
    out, places = [], []
    budget = worldmesh.MeshBudget.of([item for _, _, item in listed])
    for own, path, item in listed:
        kept = _frame_obstacle(own, path, item, kin, start, scene, body, budget)
        out += kept
        places += [(own, path)] * len(kept)
    return tuple(out), places, scene


def _frame_obstacle(fields: Fields, path: str, item: Any, kin: kinematics.Kinematics,
                    start: np.ndarray, scene: Any, body: Body | None,
                    budget: worldmesh.MeshBudget) -> tuple[FrameObstacle, ...]:
    """One obstacle in world coordinates kept from frames, or from the robot's ``body``
    (one per radius of its spheres, :func:`collision.body_obstacles`), from its item at
    ``path``; a mesh within the problem's ``budget`` (:class:`worldmesh.MeshBudget`)."""
    kind = item.get("type") if isinstance(item, dict) else None
    if kind not in ROBOT_SHAPES:
        raise fields.error(f"{path}.type", f"expected one of {', '.join(ROBOT_SHAPES)}"
                           " (in world coordinates)")
    shape = SHAPES["sphere" if kind == "mesh" else kind]
    in_scene = scene is not None and fields is scene.fields
    object_id = None
    if in_scene and scene.moveit:  # a MoveIt object's primitive, in its header's frame
        object_id = item.get("id")
        item = _in_world(fields, path, dict(item), kin, start)
    item = fields.mapping(item, path, worldmesh.KEYS if kind == "mesh" else (
        "type", *shape.file_keys(), "margin", "frames", "allowed_links"))
    allowed = allowed_links(fields, path, item, body, scene.allowed if in_scene else
                            frozenset(), object_id)
    frames = item.get("frames")
    if frames is None and in_scene and scene.frames is not None:
        frames = list(scene.frames)
    if frames is None and body is not None:
        frames = "body"
    if frames != "body" and (not isinstance(frames, list) or not frames):
        if in_scene:
            raise fields.error(path, "say which frames keep clear of the scene: `frames: "
                               "[...]` at the top of the scene file, or `scene: {file: ..., "
                               "frames: [...]}` in the problem file")
        raise fields.error(f"{path}.frames", "expected a list of frames to keep away (or "
                           "none, with the robot's collision spheres: `robot.collision`)")
    for i, frame in enumerate(() if frames == "body" else frames):
        if not isinstance(frame, str) or not kin.has_frame(frame):
            raise fields.error(f"{path}.frames[{i}]", f"`{shorten(frame)}` is not a frame "
                               "of the robot")
    margin = fields.number(item.get("margin", 0.0), f"{path}.margin")
    if margin < 0:
        raise fields.error(f"{path}.margin", f"expected a margin >= 0, got {margin:g}")
    mesh = None
    if kind == "mesh":  # the spheres of its cover (:mod:`worldmesh`), the mesh measured
        centres, radius, mesh = worldmesh.mesh_cover(fields, path, item, budget)
        worlds = [shape(coords=(0, 1, 2), coord_names=("x", "y", "z"), margin=margin,
                        center=c, radius=radius) for c in centres]
    else:
        values = shape.parse(item, path, 3, *sections.shape_readers(fields, {}))
        worlds = [shape(coords=(0, 1, 2), coord_names=("x", "y", "z"), margin=margin,
                        **values)]
    if frames == "body" and body is None:
        raise fields.error(f"{path}.frames", "the robot has no collision spheres; give "
                           "`robot.collision` or the frames to keep away")
    kept = tuple(dict.fromkeys(frames)) if frames != "body" else ()
    return tuple(
        FrameObstacle(o.shape, o.frames, o.positions, covers=mesh) for world in worlds
        for o in (body_obstacles(world, body, kin.positions, allowed) if frames == "body" else
                  (FrameObstacle(world, kept, functools.partial(kin.positions, names=kept)),)))


def _in_world(fields: Fields, path: str, item: dict, kin: kinematics.Kinematics,
              start: np.ndarray) -> dict:
    """A MoveIt primitive's item moved from its object's ``header.frame_id`` into the world:
    that frame must be the world or a frame of the robot fixed to it."""
    frame = item.pop("frame")
    item.pop("id", None)
    if frame in WORLD_FRAMES:
        return item
    at = re.split(r"\.(?:primitives|meshes)\[", path)[0] + ".header.frame_id"
    if not kin.has_frame(frame):
        raise fields.error(at, f"the scene is in frame `{shorten(frame)}`, which the robot "
                           "lacks; give it in the world or in one of the robot's fixed frames")
    other = np.clip(start + 0.5, kin.lower, kin.upper)  # another configuration
    (p, R), (p2, R2) = kin.placement(start, frame), kin.placement(other, frame)
    if not (np.allclose(p, p2, rtol=0, atol=1e-12) and np.allclose(R, R2, rtol=0, atol=1e-12)):
        raise fields.error(at, f"the scene is in frame `{shorten(frame)}`, which moves with "
                           "the joints; give it in the world or in a frame fixed to it")
    return placed(item, p, R)
