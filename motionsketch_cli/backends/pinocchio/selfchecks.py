"""A robot file's self-collision: which of its collision spheres' pairs are kept apart
(``robot.self_collision``, ``robot.self_margin``, the SRDF's disabled pairs), and the ends
and the sketch checked clear of them (the one-line error naming ``start``, ``goal`` or
``sketch``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from motionsketch_cli.backends.pinocchio import kinematics, selfcollision
from motionsketch_cli.backends.pinocchio.collision import Body
from motionsketch_cli.backends.pinocchio.selfcollision import SelfPairs, SrdfError, self_pairs
from motionsketch_cli.errors import shorten
from motionsketch_cli.spec.obstacles import FrameObstacle
from motionsketch_cli.spec.yaml import Fields


def parse_self_pairs(fields: Fields, kin: kinematics.Kinematics, body: Body | None,
                    obstacles: tuple[FrameObstacle, ...],
                    allowed: frozenset[frozenset[str]] = frozenset()) -> SelfPairs | None:
    """``robot.self_collision`` (default: on where the body is in use, ``robot.collision``
    given or an obstacle kept from the spheres), ``robot.self_margin`` and the SRDF
    (``robot.srdf``, the ``.srdf`` beside the URDF, or example-robot-data's): the pairs
    checked (:func:`selfcollision.self_pairs`; the scene's ``allowed`` link pairs left
    out), or None."""
    raw = fields.data.get("robot") or {}
    used = body is not None and (raw.get("collision") not in (None, "none") or any(
        set(o.frames) <= set(body.frames) for o in obstacles))
    on = raw.get("self_collision", used)
    if not isinstance(on, bool):
        raise fields.error("robot.self_collision", f"expected true or false, got "
                           f"`{shorten(on)}`")
    margin = fields.number(raw.get("self_margin", 0.0), "robot.self_margin")
    if margin < 0:
        raise fields.error("robot.self_margin", f"expected a margin >= 0, got {margin:g}")
    if not on:
        return None
    if body is None:
        raise fields.error("robot.self_collision", "the robot has no collision spheres; "
                           "give `robot.collision`")
    path, found = "robot.srdf", None
    if "srdf" in raw:
        found = fields.file(raw["srdf"], path, selfcollision.SRDF_BYTES)
    elif "urdf" in raw and isinstance(raw["urdf"], str):
        beside = str(Path(raw["urdf"]).with_suffix(".srdf"))
        base = Path(fields.source).parent if fields.source != "<string>" else Path(".")
        if (base / beside).is_file():
            path, found = "robot.urdf", fields.file(beside, "robot.urdf",
                                                   selfcollision.SRDF_BYTES)
    elif isinstance(raw.get("model"), str):
        found = kinematics.named_srdf(raw["model"])
    try:
        disabled = selfcollision.srdf_disabled(found[1]) if found else set()
    except SrdfError as exc:
        raise fields.error(path, f"the SRDF `{shorten(str(found[0]))}` {exc}") from None
    return self_pairs(body, kin, disabled, margin,
                      Path(found[0]).name if found else None, allowed)


def check_self_clear(fields: Fields, key: str, pairs: SelfPairs | None,
                      kin: kinematics.Kinematics, x: np.ndarray, t: np.ndarray | None = None
                      ) -> None:
    """``key`` (the start, the goal: one point; the sketch on ``t``) clear of
    self-collision, the margin included."""
    if pairs is None or not len(pairs):
        return
    gap, worst = pairs.clearance(kin, x)
    inside = gap - pairs.margin <= 0
    if inside.any():
        i = int(np.argmax(inside))
        at = f" at t = {t[i]:.4g}" if t is not None else ""
        margin = f" with the margin {pairs.margin:g}" if pairs.margin else ""
        raise fields.error(key, f"`{key}` is in self-collision{at}: {worst[i]} overlap "
                           f"(clearance {gap[i]:.3g} m{margin}); "
                           + ("bend it away" if t is not None else "move it")
                           + ", or disable that link pair in the SRDF (`robot.srdf`)")
