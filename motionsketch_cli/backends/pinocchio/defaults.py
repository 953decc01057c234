"""The solver's defaults for a robot problem among obstacles, where the file does not say.

* From a planner's sketch (a polygon through a sampler's waypoints), the steady solve: the
  flow by lines takes minutes from it (the Panda past a post: 105 s), the steady solve a
  fraction of a second (0.23 s).
* The descent on the action's differences first (:mod:`solvers.descent`,
  ``discretisation: differences``), from a planner's sketch (Newton from a polygon mostly
  fails: MotionBenchMaker, 32 of 70 ``newton_failed``), and in a scene by exact distances
  (``metric.barrier.form: distance``), where a straight sketch that is clear still runs close
  by (the nodes' polynomial left a 3e-5 tail on 64 nodes: ``under_resolved``).
* In joint space (no ``tasks``) among spheres alone, whose barrier function is the same in
  both forms: the steady solve with the descent, as by exact distances (PHLAME's Kinova worlds
  from a straight sketch: the flow to s = 4 and Newton, 1.5 s; the descent, 0.2 s).  With
  tasks the Chebyshev steady solve stays the default (the shipped problems' numbers).
* A robot with its dynamics among obstacles (or with self pairs): the steady solve by the
  descent on the action's squares, and the landing by least change from the plan's controls:
  the least-energy landing of a system with drift lands on the free optimum, through the
  obstacle (PHLAME's single swing-up past a sphere: 0.167 into it; by least change 0.106
  clear, landed to 1e-8).  So does one with torque limits (:mod:`efforts`): the descent's
  action holds them, and the least-energy landing would land on the free optimum again; and
  one with weights on its effort per joint (the least-energy landing is of the unweighted
  int |u|^2 dt: it would undo the weighting).
"""

from __future__ import annotations

from typing import Any

from motionsketch_cli.spec.solver import SolverSettings


def robot_solver(solver: SolverSettings, given: dict[str, Any], *, planned: bool, form: str,
                 tasks: bool, obstacles: tuple) -> SolverSettings:
    """``solver`` (the file's over the kind's defaults) with the defaults above for the keys
    the file's ``solver`` block does not give (``given``)."""
    spheres = bool(obstacles) and not tasks and all(o.shape.kind == "sphere"
                                                    for o in obstacles)
    if (planned or spheres) and "method" not in given:
        solver = solver.replace(method="steady")
    if (planned or form == "distance" or spheres) and not {"descent", "discretisation"} & set(
            given):
        solver = solver.replace(descent=True, discretisation="differences")
    return solver


def descent_first(solver: SolverSettings, given: dict[str, Any]) -> SolverSettings:
    """``solver`` of a robot with its dynamics in free space, its steady solve by the descent
    with its fallbacks (``solver.fallback``: the descent on the Hermite path, then the warm-up
    route; :data:`pipeline.FALLBACKS`), where the file's ``solver`` block (``given``) chooses
    neither the descent nor a discretisation, nor a fallback: the descent is the faster
    (PHLAME's single swing-up: 0.07 s steady and landing against the warm-up's 3-4 s), the
    Hermite path lands where the midpoint rule's minimum does not (its chains of two to four
    links: efforts 53.55, 70.02, 194.2; the warm-up route's 62.64, 86.36, and no landing)."""
    if solver.method != "steady" or {"descent", "discretisation", "fallback"} & set(given):
        return solver
    return solver.replace(descent=True, discretisation="differences", fallback=True)


def dynamics_solver(solver: SolverSettings, given: dict[str, Any]) -> SolverSettings:
    """``solver`` of a robot with its dynamics among obstacles, with torque limits or effort
    weights, with
    the defaults above for the keys the file's ``solver`` block does not give (``given``)."""
    if "method" not in given:
        solver = solver.replace(method="steady")
    if not {"descent", "discretisation"} & set(given):
        solver = solver.replace(descent=True, discretisation="differences")
    if "landing" not in given:
        solver = solver.replace(landing="change")
    return solver
