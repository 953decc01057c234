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
    metric: {k: 1.0e4}             # the projector form
    sketch: {...}                  # optional; default: the straight line in joint space
    solver: {method: steady}

The state is the unlocked joints, named by their joint names; everything else (``solver``,
``sketch``, ``metric.k``) is read as for symbolic problems.  Errors are the usual one-line
``FILE:LINE: field: message`` (exit 2): an unknown model, joint or frame, a start outside
the joint limits, a goal off a task, an IK that does not converge (with how far it got).
``obstacles`` are spheres and boxes in world coordinates kept from the listed ``frames``
(:mod:`spec.obstacles`), with the barrier of ``metric.barrier`` as for symbolic problems::

    obstacles:
      - {type: sphere, center: [0.45, 0.15, 0.48], radius: 0.05, margin: 0.01,
         frames: [panda_hand_tcp]}
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.backends.pinocchio import kinematics, urdf
from motionsketch_cli.backends.pinocchio.tasks import KINDS, Equation, equations, evaluate
from motionsketch_cli.errors import shorten
from motionsketch_cli.lazy import library
from motionsketch_cli.spec import limits, sections
from motionsketch_cli.spec.obstacles import SHAPES, FrameObstacle
from motionsketch_cli.spec.problem import DRIFT_FORM, Problem
from motionsketch_cli.spec.sections import METRIC_KEYS, numbers
from motionsketch_cli.spec.solver import defaults, parse_solver
from motionsketch_cli.spec.yaml import Fields

if TYPE_CHECKING:
    import sympy as sp
else:
    sp = library("sympy")

ROBOT_TOP_KEYS = ("name", "description", "robot", "tasks", "metric", "start", "goal",
                  "sketch", "solver", "obstacles", "horizon")
ROBOT_KEYS = ("model", "urdf", "locked", "dynamics", "actuated")
GOAL_MOVE_KEYS = ("frame", "by")
#: The robot's obstacles: shapes in the world's x, y, z, kept from frames.
ROBOT_SHAPES = ("sphere", "box")
#: The largest URDF read (the Panda's is 20 KiB).
URDF_BYTES = 8 * limits.MAX_FILE_BYTES
#: Largest task residual accepted at the start (by construction 0) and the goal.
TASK_TOL = 1e-9
#: The IK of ``goal: move``: damped least squares on [tasks; position error].
IK_TOL, IK_ITER, IK_DAMPING = 1e-12, 100, 1e-6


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
    kinematics: Any = field(default=None, repr=False, compare=False)
    dynamics: bool = False  # the state is (q, v) and the system has drift (issue 12)
    input_matrix: Any = field(default=None, repr=False, compare=False)
    input_names: tuple[str, ...] = ()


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
    urdf_text = None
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
    return kin, name, urdf_text, locked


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
    if not isinstance(raw, list) or not raw:
        raise fields.error("tasks", "expected a list of tasks on frames, e.g. "
                           "`- {frame: tool, plane: {normal: [0, 0, 1]}}`")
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


def _ik(fields: Fields, kin: kinematics.Kinematics, eqs: list[Equation],
        frames: tuple[str, ...], start: np.ndarray, move: dict) -> tuple[np.ndarray, float, int]:
    """``goal: move``: the joints that put ``frame``'s origin at its start position + ``by``
    with every task kept, by damped least squares from the start."""
    frame = move.get("frame")
    if not isinstance(frame, str) or not kin.has_frame(frame):
        raise fields.error("goal.move.frame", f"`{shorten(frame)}` is not a frame of the robot")
    by = _vector3(fields, move.get("by"), "goal.move.by")
    names = tuple(dict.fromkeys(frames + (frame,)))
    target = kin.placement(start, frame)[0] + by
    q = start.copy()
    norm = np.inf
    iterations = 0
    for iterations in range(1, IK_ITER + 1):  # noqa: B007 -- reported below
        kin_q = kin.frames(q[None], names)
        c, dc = evaluate(eqs, kin_q, 0)
        p, _, J = kin_q[frame]
        r = np.concatenate([c[0], p[0] - target])
        A = np.vstack([dc[0].T, J[0, :3]])  # (m + 3, n)
        norm = float(np.linalg.norm(r))
        if norm <= IK_TOL:
            break
        step = A.T @ np.linalg.solve(A @ A.T + IK_DAMPING * np.eye(len(r)), -r)
        q = q + step
        if not np.isfinite(q).all():
            break
    if not norm <= 1e-9:
        raise fields.error("goal.move", f"the inverse kinematics did not converge: after "
                           f"{iterations} "
                           f"iterations the frame and the tasks are {norm:.2g} off; a task "
                           "may forbid this move, or it is out of reach")
    return q, norm, iterations


def robot_problem(fields: Fields, text: str, source: str) -> Problem:
    """Validate a robot problem file (see the module docstring)."""
    data, lines = fields.data, fields.lines
    fields.mapping(data, "", ROBOT_TOP_KEYS)
    kin, model_name, urdf_text, locked = _load(fields, source)
    raw_robot = data.get("robot") or {}
    dynamics = raw_robot.get("dynamics", False)
    if not isinstance(dynamics, bool):
        raise fields.error("robot.dynamics", f"expected true or false, got `{shorten(dynamics)}`")
    if dynamics:
        return _dynamics_problem(fields, text, source, kin, model_name, urdf_text, locked)
    for key in ("horizon",):
        if key in data:
            raise fields.error(key, "a robot without `dynamics: true` moves by its joint "
                               "velocities: it has no horizon")
    if "actuated" in raw_robot:
        raise fields.error("robot.actuated", "inputs are a robot's with `dynamics: true`")
    names = kin.joint_names
    state = tuple(sp.Symbol(nm, real=True) for nm in names)
    start = sections.point(fields, "start", state, {})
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
    else:
        goal = sections.point(fields, "goal", state, {})
        off = np.abs(_residual(kin, eqs, frames, goal))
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
    barrier = sections.barrier_parameters(fields, metric)
    obstacles = _obstacles(fields, kin)
    sections.check_ends_clear(fields, obstacles, start, goal)  # the frames of each obstacle
    name, description = sections.name_and_description(fields, source)
    spec = RobotSpec(model=model_name, urdf=urdf_text, locked=locked, tasks=tasks,
                     equations=tuple(eqs), frames=frames, ik_residual=residual,
                     ik_iterations=iterations, kinematics=kin)
    solver = parse_solver(fields, defaults(holonomic_projector=True, obstacles=bool(obstacles)))
    expressions = sections.sketch_expressions(fields, state, {}, start, goal)
    sketch = sections.sketch(fields, names, expressions, solver.points)
    sections.check_sketch_clear(fields, obstacles, sketch, solver.points)
    return Problem(name=name, description=description, state_names=names, k=k,
                   form="projector", start=start, goal=goal, solver=solver, sketch=sketch,
                   obstacles=obstacles, barrier=barrier, backend="pinocchio", system=spec,
                   source=source, text=text, lines=lines)


def _dynamics_problem(fields: Fields, text: str, source: str, kin: kinematics.Kinematics,
                      model_name: str, urdf_text: str | None, locked: dict[str, float]
                      ) -> Problem:
    """``robot: {..., dynamics: true}``: the joints and their velocities as the state, the
    dynamics from Pinocchio (:mod:`backends.pinocchio.dynamic`), the affine GHF's energy metric."""
    data = fields.data
    for key in ("tasks", "obstacles"):
        if data.get(key):
            raise fields.error(key, f"`{key}` are not supported with `dynamics: true` yet")
    joints = list(kin.joint_names)
    names = tuple(joints + sections.velocity_names(joints))
    state = tuple(sp.Symbol(nm, real=True) for nm in names)
    start = sections.point(fields, "start", state, {})
    goal = sections.point(fields, "goal", state, {})
    raw = data["robot"]
    actuated = raw.get("actuated", joints)
    if not isinstance(actuated, list) or not actuated:
        raise fields.error("robot.actuated", f"expected a list of joints out of {joints}")
    for i, joint in enumerate(actuated):
        if joint not in joints or joint in actuated[:i]:
            raise fields.error(f"robot.actuated[{i}]", f"`{shorten(joint)}` is not a joint "
                               f"(once); the joints are {joints}")
    B = np.eye(len(joints))[:, [joints.index(j) for j in actuated]]
    horizon = fields.number(data.get("horizon", 1.0), "horizon", positive=True)
    metric = fields.mapping(data.get("metric"), "metric", METRIC_KEYS)
    k = sections.metric_k(fields, metric)
    if metric.get("form", "energy") != "energy":
        raise fields.error("metric.form", DRIFT_FORM)
    name, description = sections.name_and_description(fields, source)
    spec = RobotSpec(model=model_name, urdf=urdf_text, locked=locked, tasks=(), equations=(),
                     frames=(), kinematics=kin, dynamics=True, input_matrix=B,
                     input_names=tuple(f"tau_{j}" for j in actuated))
    expressions = sections.sketch_expressions(
        fields, state, {}, start, goal, horizon,
        sections.consistent_sketch(start, goal, len(joints), horizon))
    solver = parse_solver(fields, defaults(drifting=True))
    sketch = sections.sketch(fields, names, expressions, solver.points)
    return Problem(name=name, description=description, state_names=names, k=k,
                   form="energy", start=start, goal=goal, solver=solver, sketch=sketch,
                   horizon=horizon, drifting=True, backend="pinocchio", system=spec,
                   source=source, text=text, lines=fields.lines)


def _obstacles(fields: Fields, kin: kinematics.Kinematics) -> tuple[FrameObstacle, ...]:
    """``obstacles``: spheres and boxes in world coordinates, each kept from its ``frames``."""
    raw = fields.data.get("obstacles") or []
    if not isinstance(raw, list):
        raise fields.error("obstacles", "expected a list of obstacles")
    sections.too_many(fields, raw)
    out = []
    for j, item in enumerate(raw):
        path = f"obstacles[{j}]"
        kind = item.get("type") if isinstance(item, dict) else None
        if kind not in ROBOT_SHAPES:
            raise fields.error(f"{path}.type", f"expected one of {', '.join(ROBOT_SHAPES)}"
                               " (in world coordinates)")
        shape = SHAPES[kind]
        item = fields.mapping(item, path, ("type", *shape.keys, "margin", "frames"))
        frames = item.get("frames")
        if not isinstance(frames, list) or not frames:
            raise fields.error(f"{path}.frames", "expected a list of frames to keep away")
        for i, frame in enumerate(frames):
            if not isinstance(frame, str) or not kin.has_frame(frame):
                raise fields.error(f"{path}.frames[{i}]", f"`{shorten(frame)}` is not a frame "
                                   "of the robot")
        margin = fields.number(item.get("margin", 0.0), f"{path}.margin")
        if margin < 0:
            raise fields.error(f"{path}.margin", f"expected a margin >= 0, got {margin:g}")
        if kind == "sphere":
            radius = fields.number(item.get("radius"), f"{path}.radius", positive=True)
            values = {"center": _vector3(fields, item.get("center"), f"{path}.center"),
                      "radius": radius}
        else:
            values = {"lower": _vector3(fields, item.get("lower"), f"{path}.lower"),
                      "upper": _vector3(fields, item.get("upper"), f"{path}.upper")}
            if not np.all(values["upper"] > values["lower"]):
                raise fields.error(path, "expected `lower` < `upper` in every coordinate")
        kept = tuple(dict.fromkeys(frames))
        out.append(FrameObstacle(
            shape(coords=(0, 1, 2), coord_names=("x", "y", "z"), margin=margin, **values),
            frames=kept, positions=functools.partial(kin.positions, names=kept)))
    return tuple(out)


def describe(problem: Problem) -> list[str]:
    """What ``msketch check`` prints of a robot problem: the model, its joints and limits,
    the tasks and their equations, and the goal's inverse kinematics."""
    spec = problem.system
    kin = spec.kinematics
    lines = [f"\nrobot `{spec.model}`" + (" (URDF)" if spec.urdf else " (example-robot-data)")
             + (f", locked: {', '.join(f'{j} = {v:g}' for j, v in spec.locked.items())}"
                if spec.locked else ""), "joints (start, goal, limits):"]
    if spec.dynamics:
        lines = [lines[0] + f", with its dynamics over [0, {problem.horizon:g}]: the state is "
                 "the joints and their velocities; xdot = f0 + F_d u with f0 = (v, aba(q, v, "
                 "0)) and F_d = (0, M^-1 B) from Pinocchio (crba, aba and their derivatives); "
                 "G = blockdiag(k I, M W M) (the mechanical form); inputs "
                 + ", ".join(spec.input_names), "state (start -> goal):"]
        for i, name in enumerate(problem.state_names):
            lines.append(f"  {name}: {problem.start[i]:.6g} -> {problem.goal[i]:.6g}")
        return lines
    for i, name in enumerate(problem.state_names):
        lines.append(f"  {name}: {problem.start[i]:.6g} -> {problem.goal[i]:.6g}  "
                     f"[{kin.lower[i]:g}, {kin.upper[i]:g}]")
    lines.append(f"tasks on frames {', '.join(spec.frames)} ({len(spec.equations)} equations "
                 "c(q) = 0, the holonomic constraints; F_c = dc/dq^T, dF_c and ddF_c exact "
                 "from the frames' Jacobians through the joints' twists):")
    for eq in spec.equations:
        lines.append(f"  {eq.label}")
    if spec.ik_iterations:
        lines.append(f"goal by inverse kinematics: {spec.ik_iterations} iterations, residual "
                     f"{spec.ik_residual:.1e}")
    return lines
