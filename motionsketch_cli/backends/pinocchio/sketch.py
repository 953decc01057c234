"""A robot problem's ``sketch``: expressions in t (as for every problem), or a sampling
planner's path (issue 31, deliverable 6).

::

    sketch: {planner: rrt_connect}     # always plan
    sketch: {planner: auto}            # plan where the straight line collides (the default
                                       #   of a problem with obstacles or self-collision)
    sketch: {planner: none}            # the expressions (default: the straight line)
    sketch: {planner: auto, planner_time: 5, seed: 1}

The planner (:mod:`planner`) checks configurations with the robot's native checker
(:class:`checker.Checker`): the link spheres against the shapes and each other, and every
shape's barrier function positive (so that the sketch has a barrier value everywhere), with
the joint limits as its sampling box.  Its waypoints become the sketch
(:meth:`spec.sketch.Sketch.from_waypoints`), then checked as any sketch.
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.backends.pinocchio import planner as planner_
from motionsketch_cli.backends.pinocchio.checker import shared
from motionsketch_cli.backends.pinocchio.planner import Plan, PlannerError
from motionsketch_cli.errors import shorten
from motionsketch_cli.lazy import library
from motionsketch_cli.spec import poses, sections
from motionsketch_cli.spec.obstacles import BOX_POWER, Box, Capsule, Cylinder, Obstacle
from motionsketch_cli.spec.settings import reading_native
from motionsketch_cli.spec.sketch import Sketch
from motionsketch_cli.spec.yaml import Fields

if TYPE_CHECKING:
    import sympy as sp
else:  # only for a sketch the file writes as expressions
    sp = library("sympy")

#: The keys of ``sketch`` that choose the planner.
PLANNER_KEYS = ("planner", "planner_time", "seed", "planner_margin")
#: The choices of ``sketch.planner``.
CHOICES = ("auto", "none", *planner_.PLANNERS)
#: The clearance (m) the planner keeps by default (``planner_margin``): a sketch that grazes a
#: shape starts the flow where the barrier is steepest.
MARGIN = 0.01
#: The longest ``planner_time`` (seconds).
MAX_PLANNER_TIME = 600.0
#: The planner keeps the margin for at most this long (seconds; and half its time), then plans
#: without it: a margin closes narrow passages (MotionBenchMaker's tall bookshelf: 4.7 s with
#: 1 cm, where RRT-Connect without one takes 0.04 s at the median), and the descent starts
#: as well from a sketch that grazes (:mod:`solvers.descent`).  RRT-Connect with the margin
#: finds its path in 0.03 s at the median; where it has none in 0.3 s the passage is tight
#: (MotionBenchMaker's thin bookshelf 89: 1 s of a 2.4 s request went into the margin).
MARGIN_TIME = 0.3
#: An end at least this clear (m) by the native checker needs no located check
#: (:func:`ends_clear`): the C and the numpy distances agree far closer than this.
ENDS_TOL = 1e-9


def robot_sketch(fields: Fields, names: tuple[str, ...], start: np.ndarray,
                 goal: np.ndarray, points: int, obstacles: tuple, pairs: Any, kin: Any,
                 form: str = "superellipse") -> tuple[Sketch, Plan | None, bool]:
    """The sketch of the file (the module docstring), the plan it came from (or None) and
    whether it is known to keep clear of the obstacles and itself on the points of the
    file's checks and more (by the native checker: :func:`_clear`; a planner's sketch on
    twice as many); ``form`` the barrier's (``metric.barrier.form``: the superellipses'
    hulls are planned around, :func:`barrier_hull`)."""
    raw = fields.data.get("sketch")
    raw = raw if isinstance(raw, dict) else {}
    choice = raw.get("planner", "auto" if obstacles or pairs is not None else "none")
    if choice not in CHOICES:
        raise fields.error("sketch.planner", f"expected one of {', '.join(CHOICES)}, got "
                           f"`{shorten(choice)}`")
    seconds = fields.number(raw.get("planner_time", planner_.TIME), "sketch.planner_time",
                            positive=True)
    if seconds > MAX_PLANNER_TIME:
        raise fields.error("sketch.planner_time", f"{seconds:g} s; at most "
                           f"{MAX_PLANNER_TIME:g}")
    margin = fields.number(raw.get("planner_margin", MARGIN), "sketch.planner_margin")
    if not 0 <= margin <= 1:
        raise fields.error("sketch.planner_margin", f"expected a clearance in [0, 1] m, got "
                           f"{margin:g}")
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**31:
        raise fields.error("sketch.seed", f"expected an integer in [0, 2^31), got "
                           f"`{shorten(seed)}`")
    given = [key for key in names if key in raw]
    if choice not in ("none", "auto") and given:
        raise fields.error(f"sketch.{given[0]}", "a planner draws the sketch: drop the "
                           "expressions, or `planner: none`")
    if given or raw.get("perturb"):  # the file's expressions (sympy only for them)
        state = tuple(sp.Symbol(name, real=True) for name in names)
        expressions = sections.sketch_expressions(fields, state, {}, start, goal,
                                                  extra_keys=PLANNER_KEYS)
        sketch = sections.sketch(fields, names, expressions, points)
    else:  # the straight line, its keys checked as sketch_expressions checks them
        fields.mapping(fields.data.get("sketch"), "sketch",
                       tuple(names) + sections.SKETCH_KEYS + PLANNER_KEYS)
        sketch = Sketch.from_line(start, goal)
    if choice == "none" or given:
        return sketch, None, _clear(sketch, obstacles, pairs, kin, points)
    if choice == "auto" and _clear(sketch, obstacles, pairs, kin, points):
        return sketch, None, True
    native = reading_native()  # the compile cache's folder: the checker is built once
    hulls = tuple(dataclasses.replace(o, shape=barrier_hull(o.shape)) for o in obstacles) \
        if form == "superellipse" else obstacles
    checker = shared(kin, hulls, pairs, native.folder, native=native.enabled)
    for key, point in (("start", start), ("goal", goal)):
        if not checker.valid(point[None])[0]:
            raise fields.error(key, f"`{key}` is inside a shape's barrier (its superellipse "
                               "reaches past a box's faces): move it, or give a sketch")
    # the margin kept where the ends allow it: near an end, what the end has
    ends = min(float(checker.clearance(start[None])[0]), float(checker.clearance(goal[None])[0]))
    keep = min(margin, 0.5 * ends)
    name = "rrt_connect" if choice == "auto" else choice
    where = "sketch.planner" if "planner" in raw else "sketch"
    # twice the file's check's points, and those themselves (the file's check of the sketch,
    # :func:`sections.check_sketch_clear`, is then this one, and not run again)
    dense = np.union1d(np.linspace(0.0, 1.0, 2 * max(points, 1001)),
                       np.linspace(0.0, 1.0, max(points, 1001)))
    deadline = time.perf_counter() + seconds
    planner_.reseed(seed)  # what a fresh process draws, whatever this one planned before
    # with the margin for half the time (at most MARGIN_TIME), then (a tight passage) without
    # it; a path whose polygon grazes something between the planner's samples is drawn again
    for clearance, share in ((keep, 0.5), (0.0, 1.0)) if keep > 0 else ((0.0, 1.0),):
        now = time.perf_counter()
        until = now + share * (deadline - now)
        if clearance > 0:
            until = min(until, now + MARGIN_TIME)
        while (budget := until - time.perf_counter()) > 0.01 * seconds:
            try:
                found = planner_.plan(
                    lambda q, m=clearance: checker.valid(q[None], m)[0],
                    lambda a, b, m=clearance: checker.motion(a, b, planner_.STEP, m),
                    start, goal, kin.lower, kin.upper, planner=name, seconds=budget)
            except PlannerError as exc:
                if "found no" not in str(exc):
                    raise fields.error(where, f"{exc}") from None
                break  # this margin found nothing in its time: the next
            sketch = Sketch.from_waypoints(found.waypoints)
            if checker.clearance(sketch(dense)).min() > 0:  # a self margin: numpy's check
                return sketch, found, not (pairs is not None and len(pairs) and pairs.margin)
    raise fields.error(where, f"{name} found no collision-free path in {seconds:g} s "
                       "(`sketch.planner_time`)")


def barrier_hull(shape: Obstacle) -> Obstacle:
    """A shape, with the same margin, that holds the set where ``shape``'s barrier function
    is not positive (g <= 0, :meth:`spec.obstacles.Obstacle.g`): a configuration outside
    it has a barrier value.  A sphere's barrier is its ball: itself.  A box's superellipse
    (mean_i (z_i / H_i)^8 <= 1, H the inflated half-widths, d coordinates) lies within the
    box of half-widths d^(1/8) H; the axial superellipse of a cylinder or a capsule
    ((s / rho^2)^4 + (t / H)^8 <= 2) within the cylinder of radius 2^(1/8) rho and
    half-length 2^(1/8) H."""
    m = shape.margin
    if isinstance(shape, Box):
        grow = len(shape.lower) ** (1 / BOX_POWER)
        mid, half = (shape.lower + shape.upper) / 2, (shape.upper - shape.lower) / 2 + m
        return dataclasses.replace(shape, lower=mid - (grow * half - m),
                                   upper=mid + (grow * half - m))
    if isinstance(shape, (Cylinder, Capsule)):
        grow = 2 ** (1 / BOX_POWER)
        radius, half = grow * shape.radial - m, grow * shape.axial - m
        u, v = poses.perpendicular(shape.axis)
        R = np.column_stack([u, v, shape.axis])
        if np.linalg.det(R) < 0:
            R[:, :2] = R[:, 1::-1]
        return Cylinder(coords=shape.coords, coord_names=shape.coord_names, margin=m,
                        center=np.array(shape.middle, dtype=float), radius=float(radius),
                        length=float(2 * half), orientation=poses.quaternion(R))
    return shape


def ends_clear(obstacles: tuple, pairs: Any, kin: Any, start: np.ndarray, goal: np.ndarray
               ) -> bool:
    """Whether the native checker (the one :func:`_clear` and the planner share) finds the
    start and the goal clear of every shape and every pair by more than :data:`ENDS_TOL`:
    then the located check of each obstacle at both ends (:func:`sections.check_ends_clear`,
    a forward kinematics per obstacle: 40 ms on a MotionBenchMaker bookshelf's 165) has
    nothing to find.  False where it cannot tell (no compiler: that check decides)."""
    checker = _checker(obstacles, pairs, kin)
    return checker.native and bool((checker.clearance(np.stack([start, goal])) > ENDS_TOL)
                                   .all())


def _own_margin(pairs: Any) -> bool:
    """Whether the self pairs keep a margin of their own (checked by their numpy, the
    native checker's one margin being the world's)."""
    return bool(pairs is not None and len(pairs) and pairs.margin > 0)


def _checker(obstacles: tuple, pairs: Any, kin: Any) -> Any:
    """The shared native checker (:func:`checker.shared`) of the world's shapes and the
    self pairs without a margin of their own, in the compile cache's folder."""
    native = reading_native()
    return shared(kin, obstacles, None if _own_margin(pairs) else pairs, native.folder,
                  native=native.enabled)


def _clear(sketch: Sketch, obstacles: tuple, pairs: Any, kin: Any, points: int) -> bool:
    """Whether the sketch keeps clear of the obstacles and itself on the points that the
    file's checks use (:func:`sections.check_sketch_clear`, the self-collision check of
    ``spec.robot_problem``), by the native checker's exact distances (the same numbers: 0.13
    s in numpy on a MotionBenchMaker scene's 1001 points); a self margin by the pairs' own
    numpy (the checker's one margin is the world's)."""
    t = np.linspace(0.0, 1.0, max(points, 1001))
    x = sketch(t)
    own = _own_margin(pairs)
    if (obstacles or (pairs is not None and len(pairs) and not own)) and \
            not _checker(obstacles, pairs, kin).clearance(x).min() > 0:
        return False
    if own:
        gap, _ = pairs.clearance(kin, x)
        return bool((gap - pairs.margin > 0).all())
    return True
