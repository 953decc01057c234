"""A problem file's ``scene: FILE``: more obstacles from a file beside it, merged with its
``obstacles:``.

::

    scene: panda_scene.scene.yaml          # or  {file: FILE, frames: [panda_hand_tcp]}

The file (a regular file of at most :data:`SCENE_BYTES`, relative to the problem file's
folder, read by :meth:`spec.yaml.Fields.file` and :func:`spec.yaml.read_yaml`) is one of:

* the obstacles in the problem file's own form, ``obstacles: [...]``, and for a robot
  problem an optional ``frames: [...]``, the frames kept from those of its obstacles that
  name none;
* a MoveIt PlanningScene, ``world: {collision_objects: [...]}``: each object's
  ``primitives`` (``box``, ``sphere``, ``cylinder``; MoveIt's SolidPrimitive ``dimensions``:
  a box's full sizes [x, y, z], a sphere's [radius], a cylinder's [height, radius], its axis
  the primitive's z) at its ``primitive_poses`` (``position: {x, y, z}``, ``orientation: {x,
  y, z, w}``), after the object's ``pose`` where it has one, in its ``header.frame_id``.
  Its ``meshes`` (``vertices``, ``triangles``) at their ``mesh_poses`` become mesh
  obstacles (:mod:`backends.pinocchio.worldmesh`: covered by spheres).  Only a robot problem
  reads one (its obstacles are in the world's x, y, z).  A plane or a cone is a one-line
  error: not supported yet.

A problem's ``scene: {file, frames}`` overrides the file's ``frames``.  Errors in the scene
file are located in it (its name, its line).  Files whose names end in
:data:`SCENE_SUFFIX` beside the shipped problems are scenes, not problems.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from motionsketch_cli.errors import display_path, shorten
from motionsketch_cli.spec import limits, poses
from motionsketch_cli.spec.yaml import Fields, read_yaml

#: How a scene file's name ends (``problems/panda_scene.scene.yaml``): not a problem file.
SCENE_SUFFIX = ".scene.yaml"
#: The largest scene file read (MotionBenchMaker's scenes are 2-20 KiB).
SCENE_BYTES = 8 * limits.MAX_FILE_BYTES
#: The most obstacles a scene may hold (MotionBenchMaker's have up to ~30).
MAX_SCENE_OBSTACLES = 1000
#: The keys of a problem's ``scene:`` mapping, and of a scene file in the obstacles' form.
SCENE_KEYS = ("file", "frames")
FILE_KEYS = ("obstacles", "frames")
#: The frame names that are the world itself (a MoveIt scene's ``header.frame_id``).
WORLD_FRAMES = ("", "world", "/world", "universe")
#: MoveIt's SolidPrimitive types (the message's numbers, or their names).
PRIMITIVES = {1: "box", 2: "sphere", 3: "cylinder", 4: "cone"}
#: Each primitive's ``dimensions``, in MoveIt's order.
DIMENSIONS = {"box": ("x", "y", "z"), "sphere": ("radius",), "cylinder": ("height", "radius")}
#: A CollisionObject's ``operation`` that adds it (MoveIt's ADD = 0).
ADD = (0, "0", "\0", "add", "ADD")


@dataclass(frozen=True)
class Scene:
    """The obstacles of a scene file, as problem-file items (``items``: (path, item) in the
    scene file, located by ``fields``), and the frames kept from them (None: not said)."""

    fields: Fields
    items: tuple[tuple[str, dict], ...]
    frames: tuple[str, ...] | None
    #: Where ``frames`` was given (its Fields and path), for its errors.
    frames_at: tuple[Fields, str] | None
    #: Whether it is a MoveIt PlanningScene (in the world's x, y, z).
    moveit: bool = False
    #: The name pairs its ``allowed_collision_matrix`` allows (not checked), and where.
    allowed: frozenset[frozenset[str]] = frozenset()
    allowed_at: str = "allowed_collision_matrix"


def read_scene(fields: Fields) -> Scene | None:
    """The problem file's ``scene`` (None without one)."""
    raw = fields.data.get("scene")
    if raw is None:
        return None
    frames, frames_at, path = None, None, "scene"
    if isinstance(raw, dict):
        fields.mapping(raw, "scene", SCENE_KEYS)
        if "file" not in raw:
            raise fields.error("scene", "missing key `file` (the scene file, beside this one)")
        path = "scene.file"
        if "frames" in raw:
            frames, frames_at = _frames(fields, raw["frames"], "scene.frames"), (fields,
                                                                                  "scene.frames")
        raw = raw["file"]
    where, text = fields.file(raw, path, SCENE_BYTES)
    source = display_path(where)
    data, lines = read_yaml(text, source, expected=(
        "a scene file must be a YAML mapping: `obstacles: [...]` (as in a problem file), or "
        "a MoveIt PlanningScene's `world: {collision_objects: [...]}`"))
    scene = Fields(data, lines, source, fields.allow)
    allowed: frozenset[frozenset[str]] = frozenset()
    if "world" in data:
        items, moveit = _moveit(scene), True
        allowed = allowed_pairs(scene, data.get("allowed_collision_matrix"))
    else:
        scene.mapping(data, "", FILE_KEYS)
        listed = data.get("obstacles")
        if not isinstance(listed, list):
            raise scene.error("obstacles" if "obstacles" in data else "",
                              "expected `obstacles: [...]`, a list of obstacles")
        items, moveit = tuple((f"obstacles[{j}]", item) for j, item in enumerate(listed)), False
    if len(items) > MAX_SCENE_OBSTACLES:
        raise scene.error("", f"holds {len(items)} obstacles; at most {MAX_SCENE_OBSTACLES}")
    if frames is None and "frames" in data:
        frames, frames_at = _frames(scene, data["frames"], "frames"), (scene, "frames")
    return Scene(fields=scene, items=items, frames=frames, frames_at=frames_at, moveit=moveit,
                 allowed=allowed)


def allowed_pairs(fields: Fields, raw: Any, path: str = "allowed_collision_matrix"
                  ) -> frozenset[frozenset[str]]:
    """The pairs of names a MoveIt AllowedCollisionMatrix allows (``entry_names`` and the
    square ``entry_values`` of booleans; a pair allowed where either of its two entries is
    true, as MoveIt reads a matrix that is not symmetric); none without one."""
    if raw is None:
        return frozenset()
    raw = fields.mapping(raw, path, ("entry_names", "entry_values", "default_entry_names",
                                     "default_entry_values"))
    names = raw.get("entry_names") or []
    values = raw.get("entry_values") or []
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise fields.error(f"{path}.entry_names", "expected a list of link or object names")
    if not isinstance(values, list) or len(values) != len(names):
        raise fields.error(f"{path}.entry_values", f"expected {len(names)} rows, one per "
                           "entry name")
    out = set()
    for i, row in enumerate(values):
        if not isinstance(row, list) or len(row) != len(names) \
                or not all(isinstance(v, bool) for v in row):
            raise fields.error(f"{path}.entry_values[{i}]", f"expected {len(names)} "
                               "booleans (true: the pair is allowed to touch)")
        out.update(frozenset((names[i], names[j])) for j, v in enumerate(row)
                   if v and i != j)
    return frozenset(out)


def _frames(fields: Fields, raw: Any, path: str) -> tuple[str, ...]:
    if not isinstance(raw, list) or not raw or not all(isinstance(f, str) for f in raw):
        raise fields.error(path, f"expected a list of frame names, got `{shorten(raw)}`")
    return tuple(dict.fromkeys(raw))


def _vector(fields: Fields, raw: Any, path: str, keys: str) -> np.ndarray:
    """A MoveIt ``{x: .., y: .., ...}`` mapping's numbers, in the order of ``keys``, or the
    same numbers as a list in that order (MotionBenchMaker's scenes write ``position: [x, y,
    z]``, ``orientation: [x, y, z, w]``)."""
    if isinstance(raw, list):
        if len(raw) != len(keys):
            raise fields.error(path, f"expected {len(keys)} numbers [{', '.join(keys)}], got "
                               f"{len(raw)}")
        return np.array([fields.number(v, f"{path}[{i}]") for i, v in enumerate(raw)])
    raw = fields.mapping(raw, path, tuple(keys))
    missing = [k for k in keys if k not in raw]
    if missing:
        raise fields.error(path, f"missing key `{missing[0]}`")
    return np.array([fields.number(raw[k], f"{path}.{k}") for k in keys])


def _pose(fields: Fields, raw: Any, path: str) -> tuple[np.ndarray, np.ndarray]:
    """A MoveIt Pose: (position (3,), unit quaternion [x, y, z, w])."""
    raw = fields.mapping(raw, path, ("position", "orientation"))
    position = (_vector(fields, raw["position"], f"{path}.position", "xyz")
                if "position" in raw else np.zeros(3))
    q = np.array(poses.IDENTITY)
    if "orientation" in raw:
        q = _vector(fields, raw["orientation"], f"{path}.orientation", "xyzw")
        why = poses.unit_error(q)
        if why:
            raise fields.error(f"{path}.orientation", why)
    return position, q


def _moveit(fields: Fields) -> tuple[tuple[str, dict], ...]:
    """A PlanningScene's collision objects as problem-file items in the world, each with its
    ``frame`` (the object's ``header.frame_id``) for the robot to place."""
    world = fields.mapping(fields.data["world"], "world", None)
    objects = world.get("collision_objects") or []
    if not isinstance(objects, list):
        raise fields.error("world.collision_objects", "expected a list of collision objects")
    items = []
    for i, obj in enumerate(objects):
        path = f"world.collision_objects[{i}]"
        obj = fields.mapping(obj, path, None)
        name = shorten(obj.get("id", f"#{i}"))
        if obj.get("planes"):
            raise fields.error(f"{path}.planes", f"object `{name}` has planes: planes are not "
                               "supported yet; give its shape as primitives (box, sphere, "
                               "cylinder) or meshes")
        if obj.get("operation", 0) not in ADD:
            raise fields.error(f"{path}.operation", f"object `{name}`: only objects added "
                               f"(operation ADD) are read, got `{shorten(obj['operation'])}`")
        header = fields.mapping(obj.get("header"), f"{path}.header", None)
        frame = header.get("frame_id", "")
        if not isinstance(frame, str):
            raise fields.error(f"{path}.header.frame_id", "expected a frame name")
        base = _pose(fields, obj["pose"], f"{path}.pose") if "pose" in obj else (
            np.zeros(3), np.array(poses.IDENTITY))
        for at, primitive, center, q in _placed(fields, obj, path, name, "primitives",
                                                   "primitive_poses", base):
            primitive = fields.mapping(primitive, at, None)
            kind = primitive.get("type")
            kind = PRIMITIVES.get(kind, kind) if isinstance(kind, int) else kind
            if kind not in DIMENSIONS:
                raise fields.error(f"{at}.type", f"expected one of {', '.join(DIMENSIONS)}, "
                                   f"got `{shorten(kind)}`" + (": not supported yet"
                                                               if kind == "cone" else ""))
            dims = primitive.get("dimensions")
            names = DIMENSIONS[kind]
            if not isinstance(dims, list) or len(dims) != len(names):
                raise fields.error(f"{at}.dimensions", f"a {kind}'s dimensions are "
                                   f"[{', '.join(names)}], got `{shorten(dims)}`")
            dims = [fields.number(v, f"{at}.dimensions[{k}]", positive=True)
                    for k, v in enumerate(dims)]
            item = {"type": kind, "center": center.tolist(), "frame": frame, "id": name}
            if kind == "sphere":
                item["radius"] = dims[0]
            elif kind == "box":
                item.update(size=dims, orientation=q.tolist())
            else:
                item.update(length=dims[0], radius=dims[1], orientation=q.tolist())
            items.append((at, item))
        for at, mesh, center, q in _placed(fields, obj, path, name, "meshes", "mesh_poses",
                                              base):
            mesh = fields.mapping(mesh, at, ("vertices", "triangles"))
            items.append((at, {"type": "mesh", "vertices": mesh.get("vertices"),
                               "triangles": mesh.get("triangles"), "center": center.tolist(),
                               "orientation": q.tolist(),
                               "frame": frame, "id": name}))
    return tuple(items)


def _placed(fields: Fields, obj: dict, path: str, name: str, key: str, poses_key: str,
            base: tuple[np.ndarray, np.ndarray]) -> list[tuple[str, Any, np.ndarray, np.ndarray]]:
    """(field path, item, centre, quaternion) of each of a collision object's ``key``
    (``primitives`` or ``meshes``) at its pose of ``poses_key`` (``primitive_poses``,
    ``mesh_poses``) after the object's ``base`` pose, in its frame."""
    shapes, at_poses = obj.get(key) or [], obj.get(poses_key) or []
    if not isinstance(shapes, list) or not isinstance(at_poses, list) \
            or len(shapes) != len(at_poses):
        raise fields.error(path, f"object `{name}`: expected as many `{poses_key}` as "
                           f"`{key}` (lists)")
    out = []
    for j, (shape, pose) in enumerate(zip(shapes, at_poses, strict=True)):
        position, q = _pose(fields, pose, f"{path}.{poses_key}[{j}]")
        out.append((f"{path}.{key}[{j}]", shape, base[0] + poses.rotation(base[1]) @ position,
                    poses.product(base[1], q)))
    return out


def placed(item: dict, position: np.ndarray, R: np.ndarray) -> dict:
    """A MoveIt item moved from its frame, at ``position`` and turned by R in the world,
    into the world."""
    out = {**item, "center": (position + R @ np.asarray(item["center"])).tolist()}
    if "orientation" in item:
        out["orientation"] = poses.product(poses.quaternion(R), item["orientation"]).tolist()
    return out
