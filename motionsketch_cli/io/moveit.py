"""A MoveIt MotionPlanRequest and PlanningScene as a problem file (``msketch import moveit``).

From the request: the start (``start_state.joint_state``: names and positions) and the goal
(``goal_constraints[0].joint_constraints``: joint names and positions; their tolerances are
not used: the plan lands exactly).  The joints the goal constrains are the planning joints
(the state); every other joint the start names stays fixed at its start value
(``robot.locked``, moved into the joint's limits where a request holds it outside: the
MotionBenchMaker Panda requests hold the fingers at 0.065 m, beyond example-robot-data's
0.04, while the shipped spheres keep VAMP's fingers, fixed open, whatever the joint says).

The robot: ``--robot`` an example-robot-data name or a URDF file (copied beside the problem
where it is not there already; its collision elements are then the robot's collision
model), or, without it, the shipped model its joint names identify (``panda_joint1..7``:
the Panda).  The scene is copied beside the problem as ``NAME.scene.yaml`` and named by
``scene:``; its obstacles, given without frames, are kept from the robot's collision spheres.

The problem is checked as ``msketch solve`` would read it (the start and the goal out of
collision, in their limits) before any file is written; every error is one line naming the
file and the field.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from motionsketch_cli.backends.pinocchio import kinematics
from motionsketch_cli.errors import ProblemError, ProblemValueError, display_path, shorten
from motionsketch_cli.files import read_regular
from motionsketch_cli.io.atomic import check_target, write_atomically
from motionsketch_cli.load import load_problem
from motionsketch_cli.spec import limits
from motionsketch_cli.spec.yaml import read_problem_text, read_yaml

#: Shipped models recognised from a request's joint names: (model, its planning joints).
KNOWN = (("panda", tuple(f"panda_joint{i}" for i in range(1, 8))),)
SCENE_SUFFIX = ".scene.yaml"
#: The barrier's reach an imported problem gets (m, ``metric.barrier.reach``): on
#: MotionBenchMaker's requests (5 of each scene, one at a time) median 0.43 s against 0.64 s
#: without one (0.05 m: 0.55 s, 0.2 m: 0.50 s), the same successes, paths 5 % shorter.
REACH = 0.1


@dataclass(frozen=True)
class Request:
    """The joint values of a request's start and goal, by joint name, in the file's order."""

    start: dict[str, float]
    goal: dict[str, float]


def _number(value: Any, where: str, field: str, lines: dict[str, int]) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise ProblemValueError(f"expected a finite number, got `{shorten(value)}`",
                                source=where, field=field, line=lines.get(field))
    return float(value)


def read_request(path: Path) -> Request:
    """The start and the goal of the MotionPlanRequest at ``path`` (see the module
    docstring); raises ProblemError naming the field."""
    where = display_path(path)
    data, lines = read_yaml(read_problem_text(path), where,
                            "expected a MoveIt MotionPlanRequest (a mapping)")

    def fail(field: str, message: str) -> ProblemValueError:
        return ProblemValueError(message, source=where, field=field, line=lines.get(field))

    start_state = data.get("start_state")
    state = start_state.get("joint_state") if isinstance(start_state, dict) else None
    if not isinstance(state, dict):
        raise fail("start_state", "expected `start_state: {joint_state: {name: [...], "
                   "position: [...]}}`")
    names, positions = state.get("name"), state.get("position")
    if not isinstance(names, list) or not isinstance(positions, list) or \
            len(names) != len(positions) or not names:
        raise fail("start_state.joint_state", "expected lists `name` and `position` of the "
                   "same length")
    if len(names) > limits.MAX_STATES * 4:
        raise fail("start_state.joint_state.name", f"{len(names)} joints; at most "
                   f"{limits.MAX_STATES * 4}")
    start = {}
    for i, (name, value) in enumerate(zip(names, positions, strict=True)):
        if not isinstance(name, str) or not name or name in start:
            raise fail(f"start_state.joint_state.name[{i}]", f"`{shorten(name)}` is not a "
                       "joint name given once")
        start[name] = _number(value, where, f"start_state.joint_state.position[{i}]", lines)
    goals = data.get("goal_constraints")
    if not isinstance(goals, list) or not goals or not isinstance(goals[0], dict):
        raise fail("goal_constraints", "expected a list of goal constraints")
    if len(goals) > 1:
        raise fail("goal_constraints", "several goals; give one (the first is planned to)")
    joints = goals[0].get("joint_constraints")
    if not isinstance(joints, list) or not joints:
        raise fail("goal_constraints[0]", "expected `joint_constraints`: a goal in joints "
                   "(position or orientation constraints are not read yet)")
    goal = {}
    for i, item in enumerate(joints):
        field = f"goal_constraints[0].joint_constraints[{i}]"
        if not isinstance(item, dict) or not isinstance(item.get("joint_name"), str):
            raise fail(field, "expected {joint_name: NAME, position: VALUE}")
        name = item["joint_name"]
        if name in goal:
            raise fail(f"{field}.joint_name", f"`{shorten(name)}` is constrained twice")
        if name not in start:
            raise fail(f"{field}.joint_name", f"`{shorten(name)}` is not in the start state")
        goal[name] = _number(item.get("position"), where, f"{field}.position", lines)
    return Request(start=start, goal=goal)


def recognise(request: Request) -> str | None:
    """The shipped model whose planning joints are the goal's, or None."""
    return next((model for model, joints in KNOWN if set(request.goal) <= set(joints)), None)


def _limits(robot: str | None, urdf_text: str | None) -> dict[str, tuple[float, float]]:
    """{joint: (lower, upper)} of the robot's one-coordinate joints."""
    full = (kinematics.model_from_xml(urdf_text) if urdf_text is not None
            else kinematics.load_model(robot, None))
    out = {}
    for i in range(1, full.njoints):
        j = full.joints[i]
        if j.nq == 1:
            out[full.names[i]] = (float(full.lowerPositionLimit[j.idx_q]),
                                  float(full.upperPositionLimit[j.idx_q]))
    return out


def problem_text(name: str, request: Request, robot_line: str, scene: str,
                 bounds: dict[str, tuple[float, float]]) -> str:
    """The problem file (names and numbers written as JSON scalars: valid YAML whatever a
    joint is called)."""
    def scalar(value: Any) -> str:
        return json.dumps(value)

    locked, notes = {}, []
    for joint, value in request.start.items():
        if joint in request.goal:
            continue
        low, high = bounds.get(joint, (value, value))
        kept = min(max(value, low), high)
        if kept != value:
            notes.append(f"# {joint}: {value!r} in the request, outside its limits "
                         f"[{low!r}, {high!r}]: held at {kept!r}")
        locked[joint] = kept
    lines = [f"# imported by msketch import moveit: {scalar(name)}", *notes,
             f"name: {scalar(name)}", "robot:", robot_line]
    if locked:
        lines.append(f"  locked: {_flow(locked)}")
    lines += [
        f"start: {_flow({j: request.start[j] for j in request.goal})}",
        f"goal: {_flow(request.goal)}",
        f"scene: {scalar(scene)}",
        # a scene's boxes and cylinders by their exact distance (a superellipse bulges past
        # a shelf's faces), each within 10 cm (REACH); the sketch drawn by the planner where
        # the straight line collides
        f"metric: {{barrier: {{form: distance, reach: {REACH}}}}}",
        "sketch: {planner: auto}",
        "solver: {method: steady}",
    ]
    return "\n".join(lines) + "\n"


def _flow(values: dict[str, float]) -> str:
    """A YAML flow mapping of joint values, names as JSON strings (valid YAML whatever a
    joint is called)."""
    return "{" + ", ".join(f"{json.dumps(j)}: {v!r}" for j, v in values.items()) + "}"


def import_moveit(request_path: Path, scene_path: Path, output: Path,
                  robot: str | None = None) -> tuple[list[Path], list[str]]:
    """Write the problem of the MoveIt ``request_path`` and ``scene_path`` to ``output``
    (its scene beside it; a URDF given as ``robot`` too), checked as a solve reads it;
    returns the files written and notes (a default sketch that enters the scene).  Raises
    ProblemError (one line, the file and the field)."""
    request = read_request(request_path)
    scene_text = read_problem_text(scene_path)
    read_yaml(scene_text, display_path(scene_path), "expected a MoveIt PlanningScene")
    urdf_text = None
    if robot is None:
        robot = recognise(request)
        if robot is None:
            raise ProblemValueError(
                f"the joints {', '.join(map(shorten, request.goal))} identify no shipped "
                "robot; give --robot NAME (example-robot-data) or --robot FILE.urdf",
                source=display_path(request_path), field="goal_constraints")
    elif robot.endswith(".urdf"):
        try:
            urdf_text = read_regular(robot, 8 * limits.MAX_FILE_BYTES).decode("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ProblemValueError(f"cannot read the URDF: {shorten(exc)}",
                                    source=robot, field="--robot") from None
    name = output.stem
    scene_name = f"{name}{SCENE_SUFFIX}"
    urdf_name = f"{name}.urdf" if urdf_text is not None else None
    robot_line = (f"  urdf: {json.dumps(urdf_name)}" if urdf_name else
                  f"  model: {json.dumps(robot)}")
    targets = [output, output.with_name(scene_name)]
    if urdf_name:
        targets.append(output.with_name(urdf_name))
    for target in targets:
        check_target(target, avoid=[(request_path, "the request"), (scene_path, "the scene")],
                     hint="give another problem file with `-o`")
    try:
        bounds = _limits(None if urdf_text else robot, urdf_text)
    except (ValueError, RuntimeError, OSError) as exc:
        raise ProblemValueError(f"cannot load the robot `{shorten(robot)}`: {shorten(exc)}",
                                field="--robot") from None
    text = problem_text(name, request, robot_line, scene_name, bounds)
    contents = [text, scene_text] + ([urdf_text] if urdf_text else [])
    notes: list[str] = []
    # checked as a solve would read it, in a folder of its own, before anything is written
    with tempfile.TemporaryDirectory(prefix="msketch-import-") as folder:
        trial = [Path(folder) / t.name for t in targets]
        for path, content in zip(trial, contents, strict=True):
            path.write_text(content, encoding="utf-8")
        try:
            load_problem(trial[0])
        except ProblemError as exc:
            where = _renamed(exc.source, trial, targets) if exc.source else str(output)
            message = exc.message.replace(str(Path(folder)), str(output.parent))
            if exc.field != "sketch":  # the start, the goal, the scene, the robot: refused
                raise type(exc)(message, source=display_path(where), field=exc.field,
                                line=exc.line) from None
            # a straight sketch through the scene is the solve's matter, not the import's:
            # the problem is written, and the note says what to give
            notes.append(f"{display_path(output)}: note: the default sketch (the straight "
                         f"line in joints) does not keep clear: {message}; give the problem "
                         "a `sketch:` that does before `msketch solve` (or install OMPL, "
                         "pip install 'motionsketch[planners]', for its planner's)")
    output.parent.mkdir(parents=True, exist_ok=True)
    for target, content in zip(targets, contents, strict=True):
        write_atomically(target, content.encode("utf-8"))
    return targets, notes


def _renamed(source: str, trial: list[Path], targets: list[Path]) -> str:
    """An error's file in the trial folder, named as it will be written."""
    for t, target in zip(trial, targets, strict=True):
        if source in (str(t), display_path(t)) or Path(source).name == t.name:
            return str(target)
    return source

