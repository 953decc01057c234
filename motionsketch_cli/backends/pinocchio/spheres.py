"""A robot's collision model as spheres on its links (issue 31).

Every sphere is (link, centre in the link's frame, radius).  They come from

* a spheres file in cuRobo's robot-YAML form, ``collision_spheres: {link: [{center: [x, y,
  z], radius: r}, ...]}`` (at its top, or under ``robot_cfg.kinematics`` as cuRobo writes
  it): :func:`from_curobo`;
* the URDF's own ``<collision>`` elements (:func:`from_urdf`): a sphere is itself; a box, a
  cylinder or a capsule is covered by spheres along its longest axis (below); meshes are
  left out (their count is returned, so the caller can say so);
* for the Panda, the spherized model of the MotionBenchMaker community (VAMP's
  ``panda_spherized.urdf``, 59 spheres), shipped as ``data/panda_spheres.yml``
  (:func:`shipped`; its source is named in the file, its licence is
  ``data/LICENSE-vamp.txt``).

Covering a box, a cylinder or a capsule: with L its length along the axis and w the
half-diagonal of its cross-section (a cylinder's or capsule's radius; for a box the other
two half-sizes' hypotenuse), k = ceil(L / (2 w)) spheres centred on the axis at the
middles of k equal segments, of radius sqrt(w^2 + (L / 2k)^2), each covering its slab (a
capsule adds its two end caps, spheres of radius w at the ends of L).  The cover contains
the shape; it bulges past it by at most sqrt(2) w - w.

Each sphere becomes an operational frame of the Pinocchio model (:func:`add_frames`), named
``LINK/sphereI``, so that the kinematics' frame jets serve the obstacles' barrier and
clearance as they serve a task frame's.
"""

from __future__ import annotations

import functools
import math
import xml.parsers.expat
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio.meshspheres import MeshError
from motionsketch_cli.spec.yaml import read_yaml

#: The shipped spheres files, by the example-robot-data model they belong to.
SHIPPED = {"panda": "panda_spheres.yml"}
DATA = Path(__file__).parent / "data"
#: Most spheres of a robot's model (VAMP's Panda has 59; cuRobo's about 60).
MAX_SPHERES = 400


@dataclass(frozen=True)
class LinkSphere:
    """A sphere of ``radius`` centred at ``center`` (3,) in the frame of ``link``."""

    link: str
    center: tuple[float, float, float]
    radius: float

    def frame_name(self, index: int) -> str:
        return f"{self.link}/sphere{index}"


class SpheresError(ValueError):
    """A spheres file or a collision element that gives no usable spheres (one line)."""


def _finite(value: Any, what: str, size: int | None = None) -> Any:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SpheresError(f"{what}: expected numbers, got `{str(value)[:60]}`") from None
    if size is not None and array.shape != (size,):
        raise SpheresError(f"{what}: expected {size} numbers, got `{str(value)[:60]}`")
    if not np.isfinite(array).all():
        raise SpheresError(f"{what}: expected finite numbers")
    return array


def from_curobo(data: Any) -> list[LinkSphere]:
    """The spheres of a cuRobo robot-YAML mapping (see the module docstring); a negative
    radius (cuRobo's marker of a disabled sphere) is skipped."""
    if isinstance(data, dict) and "robot_cfg" in data:
        data = (data.get("robot_cfg") or {}).get("kinematics") or {}
    spheres = data.get("collision_spheres") if isinstance(data, dict) else None
    if not isinstance(spheres, dict) or not spheres:
        raise SpheresError("expected `collision_spheres: {LINK: [{center: [x, y, z], "
                           "radius: r}, ...]}`")
    out = []
    for link, items in spheres.items():
        if not isinstance(items, list):
            raise SpheresError(f"collision_spheres.{link}: expected a list of spheres")
        for i, item in enumerate(items):
            where = f"collision_spheres.{link}[{i}]"
            if not isinstance(item, dict) or set(item) - {"center", "radius"}:
                raise SpheresError(f"{where}: expected {{center: [x, y, z], radius: r}}")
            center = _finite(item.get("center"), f"{where}.center", 3)
            radius = float(_finite(item.get("radius"), f"{where}.radius"))
            if radius < 0:
                continue
            if radius == 0:
                raise SpheresError(f"{where}.radius: expected a positive radius")
            out.append(LinkSphere(str(link), tuple(map(float, center)), radius))
    if len(out) > MAX_SPHERES:
        raise SpheresError(f"{len(out)} spheres; at most {MAX_SPHERES} are supported")
    return out


@functools.cache
def shipped(model: str) -> tuple[LinkSphere, ...] | None:
    """The shipped spheres of the example-robot-data ``model``, or None (read once a
    process)."""
    name = SHIPPED.get(model)
    if name is None:
        return None
    path = DATA / name
    return tuple(from_curobo(read_yaml(path.read_text(), str(path))[0]))


def _rotation(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def cover(kind: str, size: dict[str, float], origin: np.ndarray, rotation: np.ndarray
          ) -> list[tuple[np.ndarray, float]]:
    """Spheres (centre in the link's frame, radius) covering a collision primitive of
    ``kind`` (sphere, box, cylinder, capsule) at ``origin`` with ``rotation`` (the module
    docstring)."""
    if kind == "sphere":
        return [(origin, size["radius"])]
    if kind == "box":
        half = np.asarray(size["size"], dtype=float) / 2
        axis = int(np.argmax(half))
        others = [h for i, h in enumerate(half) if i != axis]
        length, w, capped = 2 * half[axis], math.hypot(*others), False
        direction = rotation[:, axis]
    else:  # cylinder, capsule: along the rotated z
        length, w, capped = size["length"], size["radius"], kind == "capsule"
        direction = rotation[:, 2]
    if w <= 0 and length <= 0:
        return []
    k = max(1, math.ceil(length / (2 * w))) if w > 0 else max(1, math.ceil(length / 0.01))
    segment = length / k
    offsets = (np.arange(k) + 0.5) * segment - length / 2
    spheres = [(origin + s * direction, math.hypot(w, segment / 2)) for s in offsets]
    if capped:  # the hemispheres at the ends are spheres of the capsule's radius
        spheres += [(origin + s * direction, w) for s in (-length / 2, length / 2)]
    return spheres


def from_urdf(text: str, meshes: Callable[[str, np.ndarray], list] | None = None
              ) -> tuple[list[LinkSphere], int]:
    """The spheres of a URDF's ``<collision>`` elements (checked by :func:`urdf.check`
    before): (spheres, the number of mesh elements left out).  With ``meshes``
    (``load(filename, scale)`` -> [(centre, radius)] in the mesh's frame:
    :func:`meshspheres.mesh_loader`) a mesh gets the spheres fitted to it, else it is left
    out."""
    spheres: list[LinkSphere] = []
    left_out = 0
    state: dict[str, Any] = {"link": None, "collision": None}

    def start(tag: str, attrs: dict[str, str]) -> None:
        nonlocal meshes
        if tag == "link":
            state["link"] = attrs.get("name")
        elif tag == "collision" and state["link"] is not None:
            state["collision"] = {"xyz": np.zeros(3), "rpy": np.zeros(3), "shape": None}
        elif state["collision"] is not None:
            c = state["collision"]
            if tag == "origin":
                c["xyz"] = _finite(attrs.get("xyz", "0 0 0").split(), "origin.xyz", 3)
                c["rpy"] = _finite(attrs.get("rpy", "0 0 0").split(), "origin.rpy", 3)
            elif tag == "sphere":
                c["shape"] = ("sphere", {"radius": float(attrs.get("radius", "nan"))})
            elif tag == "box":
                c["shape"] = ("box", {"size": _finite(attrs.get("size", "").split(),
                                                      "box.size", 3)})
            elif tag in ("cylinder", "capsule"):
                c["shape"] = (tag, {"radius": float(attrs.get("radius", "nan")),
                                    "length": float(attrs.get("length", "nan"))})
            elif tag == "mesh":
                scale = _finite(attrs.get("scale", "1 1 1").split(), "mesh.scale", 3)
                c["shape"] = ("mesh", {"filename": attrs.get("filename", ""),
                                       "scale": scale})

    def end(tag: str) -> None:
        if tag == "link":
            state["link"] = None
        elif tag == "collision" and state["collision"] is not None:
            c, state["collision"] = state["collision"], None
            if c["shape"] is None:
                return
            kind, size = c["shape"]
            if kind == "mesh":
                nonlocal left_out
                if meshes is None:
                    left_out += 1
                    return
                R = _rotation(c["rpy"])
                for center, radius in meshes(size["filename"], size["scale"]):
                    spheres.append(LinkSphere(state["link"],
                                              tuple(map(float, c["xyz"] + R @ center)),
                                              float(radius)))
                return
            if not all(math.isfinite(v) and v >= 0 for v in np.ravel(list(size.values()))):
                raise SpheresError(f"link `{state['link']}`: a {kind} of sizes that are not "
                                   "finite and non-negative")
            for center, radius in cover(kind, size, c["xyz"], _rotation(c["rpy"])):
                if radius > 0:
                    spheres.append(LinkSphere(state["link"], tuple(map(float, center)),
                                              float(radius)))

    parser = xml.parsers.expat.ParserCreate()
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(text, True)
    except MeshError as exc:
        raise SpheresError(str(exc)) from None
    except (xml.parsers.expat.ExpatError, ValueError) as exc:
        raise SpheresError(f"its collision elements cannot be read: {exc}") from None
    if len(spheres) > MAX_SPHERES:
        raise SpheresError(f"{len(spheres)} collision spheres; at most {MAX_SPHERES}")
    return spheres, left_out


def add_frames(model: Any, spheres: list[LinkSphere]) -> tuple[str, ...]:
    """Add each sphere's centre to the Pinocchio ``model`` as an operational frame on its
    link's body frame (named ``LINK/sphereI``); returns the frames' names in the order of
    ``spheres``.  Raises SpheresError naming a link the model lacks."""
    import pinocchio as pin

    names = []
    count: dict[str, int] = {}
    for sphere in spheres:
        if not model.existBodyName(sphere.link):
            raise SpheresError(f"no link `{sphere.link}` in the robot")
        body = model.getFrameId(sphere.link, pin.BODY)
        parent = model.frames[body]
        i = count[sphere.link] = count.get(sphere.link, -1) + 1
        name = sphere.frame_name(i)
        placement = parent.placement * pin.SE3(np.eye(3), np.asarray(sphere.center))
        model.addFrame(pin.Frame(name, parent.parentJoint, body, placement,
                                 pin.FrameType.OP_FRAME))
        names.append(name)
    return tuple(names)
