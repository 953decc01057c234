"""An example-robot-data robot's visual meshes for the viewer (issue 32, deliverable 3):
each visual geometry's triangles in its joint's frame, thinned, and its world placement
along a joint path.

The meshes come from example-robot-data's own files (the loader's ``visual_model``, read by
Pinocchio through coal and assimp), never from a path a result file names: a result from
someone else cannot make the page read a file.  A robot from a URDF file is drawn without
meshes (its joints and collision spheres).  Each mesh is thinned by clustering its vertices
on a grid of :data:`CELL` (each cell's vertices merged at their mean, the triangles that
collapse dropped): the Panda's 134,913 visual triangles become about 13,000, drawn the same
at a viewer's scale.  The thinned meshes, with each geometry's joint and placement on it,
are kept in the cache folder's ``visuals/`` per robot and example-robot-data version (the
Panda's loading: 0.8 s, once); a path's placements are Pinocchio's forward kinematics of
the robot's kinematic model alone (0.05 s to build).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio.kinematics import load_model
from motionsketch_cli.files import cached_json, keep_json

#: The grid (m) a mesh's vertices are clustered on; the entries' version.
CELL, VERSION = 0.004, "1"
#: The most triangles kept per robot (the cell doubles until they fit).
MAX_TRIANGLES = 40_000


def thinned(vertices: np.ndarray, faces: np.ndarray, cell: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) with the vertices of each grid cell of side ``cell`` merged at
    their mean and the triangles that lost a corner dropped (each kept once)."""
    keys = np.floor(vertices / cell).astype(np.int64)
    _, which, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    count = np.bincount(inverse)
    merged = np.stack([np.bincount(inverse, vertices[:, c]) / count for c in range(3)], 1)
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[keep]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    return merged, f[np.sort(first)]


def _meshes(name: str) -> list[dict[str, Any]]:
    """Each visual geometry of the robot ``name``: its joint's name, its placement on it
    (3 x 4) and its triangles, thinned (the module docstring)."""
    import example_robot_data as erd

    robot = erd.load(name)
    model, visual = robot.model, robot.visual_model
    found = []
    for g in visual.geometryObjects:
        shape = g.geometry
        if not hasattr(shape, "num_tris") or shape.num_tris == 0:
            continue  # a primitive or an empty mesh: not drawn
        vertices = np.asarray(shape.vertices(), dtype=float) * np.asarray(g.meshScale)
        faces = np.array([[t[0], t[1], t[2]] for t in
                          (shape.tri_indices(i) for i in range(shape.num_tris))],
                         dtype=np.int64)
        M = g.placement
        found.append({"name": g.name, "joint": model.names[g.parentJoint],
                      "placement": np.c_[M.rotation, M.translation], "vertices": vertices,
                      "faces": faces})
    cell = CELL
    while True:
        out = [{**m, **dict(zip(("vertices", "faces"), thinned(m["vertices"], m["faces"],
                                                               cell), strict=True))}
               for m in found]
        if sum(len(m["faces"]) for m in out) <= MAX_TRIANGLES:
            return out
        cell *= 2


def robot_meshes(name: str, cache: Path | None) -> list[dict[str, Any]]:
    """:func:`_meshes`, from the cache folder ``cache`` where it has them."""
    version = importlib.metadata.version("example-robot-data")
    key = hashlib.sha256(f"{name}|{version}|{VERSION}|{CELL}".encode()).hexdigest()[:32]
    raw = cached_json(cache, f"{key}.json", 64 << 20)
    try:
        if raw is not None:
            return [{**m, "placement": np.array(m["placement"]),
                     "vertices": np.array(m["vertices"]), "faces": np.array(m["faces"])}
                    for m in raw]
    except (ValueError, TypeError, KeyError):
        pass  # damaged: loaded again
    meshes = _meshes(name)
    keep_json(cache, f"{key}.json", [{**m, "placement": m["placement"].tolist(),
                                      "vertices": m["vertices"].round(6).tolist(),
                                      "faces": m["faces"].tolist()} for m in meshes])
    return meshes


def placements(name: str, joints: tuple[str, ...], x: np.ndarray, meshes: list[dict],
               locked: dict[str, float]) -> np.ndarray:
    """The world placements (K, G, 3, 4) of the ``meshes`` at the configurations ``x``
    (K, len(joints)) of the robot ``name``'s ``joints``, its other joints at ``locked``
    (else neutral)."""
    import pinocchio as pin

    model = load_model(name, None)
    data = model.createData()
    q0 = pin.neutral(model)
    for joint, value in locked.items():
        if model.existJointName(joint):
            q0[model.joints[model.getJointId(joint)].idx_q] = value
    index = [model.joints[model.getJointId(j)].idx_q for j in joints]
    ids = [model.getJointId(m["joint"]) for m in meshes]
    local = np.array([np.vstack([m["placement"], [0, 0, 0, 1]]) for m in meshes])
    out = np.empty((len(x), len(meshes), 3, 4))
    for k, q in enumerate(np.asarray(x, dtype=float)):
        full = q0.copy()
        full[index] = q
        pin.forwardKinematics(model, data, full)
        for g, j in enumerate(ids):
            M = data.oMi[j]
            world = np.vstack([np.c_[M.rotation, M.translation], [0, 0, 0, 1]]) @ local[g]
            out[k, g] = world[:3]
    return out
