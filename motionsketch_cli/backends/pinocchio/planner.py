"""A sampling planner's path as the sketch (issue 31, deliverable 6): OMPL's RRT-Connect
(the ``planners`` extra) draws a collision-free joint path, shortened here, and the GHF
deforms it into the smooth, minimum-energy, task-keeping path that lands exactly —
MotionSketch's own idea, a rough sketch made admissible, with a sampler drawing the sketch.

The validity of a configuration and of a straight joint-space segment is the robot's
native checker's (:class:`checker.Checker`: the link spheres' forward kinematics and their
distances to the shapes and to each other, in C), called once per segment by OMPL through a
motion validator, so that a Python call checks a whole edge (the checks are the caller's:
:func:`sketch.robot_sketch` keeps a margin, and the superellipse barrier's hulls).  The path
is then shortened greedily (from each waypoint, the farthest later one it
sees in a straight segment) and its corners cut where that is free (:func:`round_corners`),
both deterministic given the planner's path, and the sketch runs along it at a uniform
joint-space speed (:meth:`spec.sketch.Sketch.from_waypoints`).

OMPL gives each of its objects a generator seeded from one generator of seeds per process,
so that a process's later plans would continue its sequence, and depend on what it planned
before.  :func:`reseed` starts that generator again from ``seed`` (OMPL's ``RNG.setSeed``
does, at any time): a problem's planning (:func:`sketch.robot_sketch`) calls it first, and
draws what a fresh process draws, whatever the process planned before (a sweep's worker, a
benchmark, the Python API; tested).  The planned waypoints are kept in the result file
(``sketch/waypoints``).
"""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The planners a problem file may name.
PLANNERS = ("rrt_connect",)
#: The largest joint-space step (radians or metres, 2-norm) between two configurations
#: checked along a segment.
STEP = 0.01
#: RRT-Connect's longest extension (radians or metres, 2-norm).  OMPL's default, a fifth of the
#: box's diagonal (2.4 rad on the Panda), spends its time checking long extensions that fail:
#: MotionBenchMaker's cage request 1 took 5 s, 12 s and more than 20 s in three tries, with
#: 0.5 or 1 rad 0.4-0.85 s (the tall bookshelf's request 2: 0.75-4.6 s, and 0.3-1.6 s).
RANGE = 0.75
#: The rounds of corner cutting of a shortened path (:func:`round_corners`).
ROUNDS = 4
#: The default seconds a plan may take.
TIME = 10.0
#: How far beyond its ends a joint without limits (continuous) is sampled.
UNLIMITED_SPAN = np.pi



class PlannerError(ValueError):
    """No plan (one line): the planner missing, or no path found in time."""


def available() -> bool:
    """Whether OMPL's Python bindings are installed (``pip install 'motionsketch[planners]'``)."""
    return importlib.util.find_spec("ompl") is not None


@dataclass(frozen=True)
class Plan:
    """A planner's joint path: the ``waypoints`` (K, n) from start to goal after shortening
    and corner cutting, how many the planner gave, its wall time and its name."""

    waypoints: np.ndarray
    raw_count: int
    seconds: float
    planner: str


def shorten(waypoints: np.ndarray, motion: Callable[[np.ndarray, np.ndarray], bool]
            ) -> np.ndarray:
    """The waypoints with every one skipped that a straight segment can bypass: from each
    kept waypoint, the farthest later one that ``motion(a, b)`` says is reachable."""
    kept = [0]
    last = len(waypoints) - 1
    while kept[-1] < last:
        i = kept[-1]
        j = last
        while j > i + 1 and not motion(waypoints[i], waypoints[j]):
            j -= 1
        kept.append(j)
    return waypoints[kept]


def round_corners(waypoints: np.ndarray, motion: Callable[[np.ndarray, np.ndarray], bool],
                  rounds: int = ROUNDS) -> np.ndarray:
    """Chaikin's corner cutting, kept where it is free: each round replaces every interior
    waypoint b (between a and c) by b + (a - b) / 4 and b + (c - b) / 4 where the segment
    between them is free (``motion``), else keeps b; the ends stay.  The polygon tends to a
    quadratic B-spline (a curve with continuous tangents) where nothing is in the way."""
    points = np.asarray(waypoints, dtype=float)
    for _ in range(rounds):
        out = [points[0]]
        for a, b, c in zip(points[:-2], points[1:-1], points[2:], strict=True):
            p, q = b + (a - b) / 4, b + (c - b) / 4
            out += [p, q] if motion(p, q) else [b]
        out.append(points[-1])
        points = np.array(out)
    return points


def reseed(seed: int) -> None:
    """Start OMPL's generator of seeds again from ``seed`` (OMPL takes a positive one: 0 is
    1): the plans that follow draw what a fresh process's first plans draw (the module
    docstring).  Nothing where OMPL is missing."""
    if not available():
        return
    import ompl.util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)  # (OMPL notes a seed set after its first draw)
    ou.RNG.setSeed(max(int(seed), 1))


def plan(valid: Callable[[np.ndarray], bool], motion: Callable[[np.ndarray, np.ndarray], bool],
         start: np.ndarray, goal: np.ndarray, lower: np.ndarray, upper: np.ndarray, *,
         planner: str = "rrt_connect", seconds: float = TIME) -> Plan:
    """A collision-free joint path from ``start`` to ``goal`` within [lower, upper] by OMPL's
    RRT-Connect, ``valid(q)`` and ``motion(a, b)`` the checks; :class:`PlannerError` where
    OMPL is missing or finds none within ``seconds``.  Its random numbers continue OMPL's
    sequence: :func:`reseed` starts it again."""
    if planner not in PLANNERS:
        raise PlannerError(f"unknown planner `{planner}`; one of {', '.join(PLANNERS)}")
    if not available():
        raise PlannerError("the planner sketch needs OMPL: pip install 'motionsketch[planners]'"
                           " (or give a sketch that avoids the obstacles)")
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    begin = time.perf_counter()
    raw = _solve(ob, og, valid, motion, np.asarray(start, float), np.asarray(goal, float),
                 _bounds(start, goal, lower, upper), seconds)
    if raw is None:
        raise PlannerError(f"{planner} found no collision-free path in {seconds:g} s")
    waypoints = round_corners(shorten(raw, motion), motion)
    return Plan(waypoints, len(raw), time.perf_counter() - begin, planner)


def _bounds(start: np.ndarray, goal: np.ndarray, lower: np.ndarray, upper: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """The sampled box: the limits; a continuous joint's, its ends' span widened by
    :data:`UNLIMITED_SPAN` on both sides."""
    ends = np.stack([start, goal]).astype(float)
    lo = np.where(np.isfinite(lower), lower, ends.min(axis=0) - UNLIMITED_SPAN)
    hi = np.where(np.isfinite(upper), upper, ends.max(axis=0) + UNLIMITED_SPAN)
    return lo, hi


def _solve(ob: Any, og: Any, valid: Callable, motion: Callable, start: np.ndarray,
           goal: np.ndarray, box: tuple[np.ndarray, np.ndarray], seconds: float
           ) -> np.ndarray | None:
    """RRT-Connect's raw path (K, n), or None.  Every OMPL object lives in this call: none
    outlives it (nanobind reports the survivors at exit)."""
    n = len(start)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(box[0][i]))
        bounds.setHigh(i, float(box[1][i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)

    def vector(state: Any) -> np.ndarray:
        return np.array([state[i] for i in range(n)])

    setup.setStateValidityChecker(lambda state: bool(valid(vector(state))))
    info = setup.getSpaceInformation()

    class Segments(ob.MotionValidator):
        """A straight segment checked in one call of the native checker."""

        def checkMotion(self, a: Any, b: Any, *_: Any) -> bool:  # noqa: N802 (OMPL's name)
            return bool(motion(vector(a), vector(b)))

    validator = Segments(info)
    info.setMotionValidator(validator)
    ends = space.allocState(), space.allocState()
    for i in range(n):
        ends[0][i], ends[1][i] = float(start[i]), float(goal[i])
    setup.setStartAndGoalStates(*ends)
    planner = og.RRTConnect(info)
    planner.setRange(RANGE)
    setup.setPlanner(planner)
    solved = setup.solve(float(seconds))
    if not solved or not setup.haveExactSolutionPath():
        return None
    path = setup.getSolutionPath()
    return np.array([vector(path.getState(k)) for k in range(path.getStateCount())])
