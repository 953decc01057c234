"""The robot's body in a problem file: its collision spheres (:mod:`spheres`), and the
obstacles kept from them.

``robot.collision`` says where the spheres come from: a spheres file beside the problem
(cuRobo's form), ``urdf`` (the URDF's own collision elements), or ``none``; without it, a
shipped model's spheres (the Panda's: VAMP's) or the URDF's collision elements.  An obstacle
without ``frames`` is kept from the whole body: from every sphere, the shape inflated by the
sphere's radius (the distance from a sphere of radius r to a shape is the distance from its
centre to the shape grown by r), one :class:`spec.obstacles.FrameObstacle` per radius, so
that the barrier and the clearance treat the spheres' centres as they treat any frame.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from motionsketch_cli.backends.pinocchio import meshspheres
from motionsketch_cli.backends.pinocchio import spheres as spheres_
from motionsketch_cli.backends.pinocchio.spheres import LinkSphere, SpheresError
from motionsketch_cli.errors import shorten
from motionsketch_cli.spec import limits
from motionsketch_cli.spec.obstacles import FrameObstacle, Obstacle
from motionsketch_cli.spec.settings import cache_dir, reading_native
from motionsketch_cli.spec.yaml import Fields, read_yaml

#: The largest spheres file read (bytes).
SPHERES_BYTES = 1024 * 1024


@dataclass(frozen=True)
class Body:
    """The robot's collision spheres, their frames' names (in the same order) and where
    they came from (for ``msketch check``)."""

    spheres: tuple[LinkSphere, ...]
    frames: tuple[str, ...]
    source: str

    def describe(self) -> str:
        links = len({s.link for s in self.spheres})
        return f"{len(self.spheres)} collision spheres on {links} links ({self.source})"


def needs_body(data: dict) -> bool:
    """Whether any obstacle of the file is kept from the whole body (has no ``frames``)."""
    raw = data.get("obstacles")
    return isinstance(raw, list) and any(isinstance(o, dict) and "frames" not in o
                                         for o in raw)


def load_body(fields: Fields, raw: dict, model_name: str | None, urdf_text: str | None,
              full: Any, urdf_path: Path | None = None) -> Body | None:
    """The body of ``robot.collision`` (see the module docstring), its spheres added to the
    Pinocchio model ``full`` as frames; None for ``none`` or a robot without any.  A URDF's
    collision meshes (``urdf_path`` its file) get spheres fitted to them where trimesh is
    installed (:mod:`meshspheres`), else are left out and counted."""
    choice = raw.get("collision")
    path = "robot.collision"
    try:
        if choice == "none":
            return None
        own = spheres_.shipped(model_name) if choice is None and model_name else None
        if own:
            found, source = list(own), f"the shipped {model_name} spheres"
        elif choice in (None, "urdf"):
            if urdf_text is None:
                if choice == "urdf":
                    raise fields.error(path, "`urdf` needs `robot.urdf`")
                return None
            loader = None
            if urdf_path is not None and meshspheres.available():
                base = Path(fields.source).parent if fields.source != "<string>" else Path(".")
                cached = reading_native().folder is not None  # not with --no-cache
                loader = meshspheres.mesh_loader(urdf_path.parent, [base, *fields.allow],
                                                 cache_dir() / "spheres" if cached else None)
            found, meshes = spheres_.from_urdf(urdf_text, loader)
            source = "the URDF's collision elements" + (
                f", {meshes} meshes left out (pip install 'motionsketch[meshes]' fits "
                "spheres to them)" if meshes else
                ", spheres fitted to its meshes" if loader is not None and "<mesh" in urdf_text
                else "")
        else:
            where, text = fields.file(choice, path, SPHERES_BYTES)
            found = spheres_.from_curobo(read_yaml(text, str(where))[0])
            source = f"`{shorten(choice)}`"
        if not found:
            return None
        radii = len({s.radius for s in found})
        if radii > limits.MAX_SPHERE_RADII:
            raise SpheresError(f"{radii} distinct sphere radii; at most "
                               f"{limits.MAX_SPHERE_RADII} (round them up to fewer)")
        names = spheres_.add_frames(full, found)
    except SpheresError as exc:
        raise fields.error(path, str(exc)) from None
    return Body(tuple(found), names, source)


def body_obstacles(shape: Obstacle, body: Body, positions: Any,
                   allowed: frozenset[str] = frozenset()) -> tuple[FrameObstacle, ...]:
    """``shape`` kept from every sphere of ``body`` but those of the ``allowed`` links: per
    radius r, the shape with its margin grown by r kept from the centres of the spheres of
    that radius; ``positions(q, names)`` are the kinematics' frame positions."""
    by_radius: dict[float, list[str]] = {}
    for sphere, name in zip(body.spheres, body.frames, strict=True):
        if sphere.link not in allowed:
            by_radius.setdefault(sphere.radius, []).append(name)
    return tuple(
        FrameObstacle(dataclasses.replace(shape, margin=shape.margin + r), frames=tuple(names),
                      positions=functools.partial(positions, names=tuple(names)))
        for r, names in sorted(by_radius.items()))


def allowed_links(fields: Fields, path: str, item: dict, body: Body | None,
                  scene_allowed: frozenset[frozenset[str]] = frozenset(),
                  object_id: str | None = None) -> frozenset[str]:
    """The links whose spheres an obstacle may touch (not kept from it): its item's
    ``allowed_links`` and, for a MoveIt object, the links its scene's allowed collision
    matrix pairs with the object's ``id`` (MoveIt's link-object entries).  Raises the
    located error for a name that is not a link with collision spheres."""
    raw = item.get("allowed_links")
    links = {s.link for s in body.spheres} if body is not None else set()
    if raw is not None:
        at = f"{path}.allowed_links"
        if body is None or item.get("frames") is not None:
            raise fields.error(at, "links are allowed to touch an obstacle kept from the "
                               "robot's collision spheres (one without `frames`)")
        if not isinstance(raw, list) or not all(isinstance(n, str) for n in raw):
            raise fields.error(at, f"expected a list of link names, got `{shorten(raw)}`")
        for i, name in enumerate(raw):
            if name not in links:
                raise fields.error(f"{at}[{i}]", f"`{shorten(name)}` is not a link with "
                                   f"collision spheres; those are {', '.join(sorted(links))}")
    named = set(raw or ())
    if object_id is not None:
        named |= {name for pair in scene_allowed if object_id in pair
                  for name in pair if name != object_id and name in links}
    return frozenset(named)
