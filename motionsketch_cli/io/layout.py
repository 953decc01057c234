"""The layout of a result file, one row per key (:data:`LAYOUT`): the contract users'
scripts read (keys are only ever added), the one description the docs' table is generated
from and the written files are held to (``tests/contract/test_layout_table.py``).  Shapes
use N grid points, n states, p controls, S stored curves of the flow, M Chebyshev nodes,
K, L knots of the GHF and the landed controls, Q samples of a timed path and J joints of a
robot.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Entry:
    """One key of the result file: ``kind`` ``attr`` (an attribute of the root or of a
    group), ``dataset`` (an array), ``scalar`` (a dataset of one number or text) or
    ``group``; ``when`` the results that have it (``always`` for every one)."""

    key: str
    kind: str
    shape: str
    when: str
    meaning: str


#: The layout of a result file (``{J}``, ``{NAME}``: one entry per obstacle, per frame).
LAYOUT: tuple[Entry, ...] = (
    Entry("/.name", "attr", "", "always", "the problem's name"),
    Entry("/.state", "attr", "[n]", "always", "the states' names"),
    Entry("/.problem_yaml", "attr", "", "always", "the problem file's text"),
    Entry("/.version", "attr", "", "always", "the motionsketch version that wrote it"),
    Entry("/.status", "attr", "", "always", "the solve's status (finished, newton_failed, "
          "...: msketch's exit code follows from it)"),
    Entry("/.message", "attr", "", "always", "the solve's message, one line"),
    Entry("/.source", "attr", "", "always", "the problem file's path"),
    Entry("/.sweep_overrides", "attr", "", "a run of msketch sweep",
          "the run's overrides (JSON)"),
    Entry("/.sweep_problem_sha256", "attr", "", "a run of msketch sweep",
          "the SHA-256 of the sweep's problem text"),
    Entry("/.robot_model", "attr", "", "a robot", "the robot's model name"),
    Entry("/.robot_urdf", "attr", "", "a robot from a URDF file", "the URDF's text"),
    Entry("t", "dataset", "[N]", "always", "the grid in t, over [0, T] (T the horizon)"),
    Entry("flow/s", "dataset", "[S]", "always", "flow times of the stored curves"),
    Entry("flow/v", "dataset", "[S, N, n]", "always", "the curve along the flow (v[0] is "
          "the sketch; a steady solve's warm-up)"),
    Entry("path", "dataset", "[N, n]", "always", "the final curve: the plan"),
    Entry("controls/u", "dataset", "[N, p]", "always", "the plan's controls (eq. 13); attr "
          "names: the controls' names"),
    Entry("followed/x", "dataset", "[N, n]", "always", "the path obtained by integrating "
          "the controls from the start"),
    Entry("errors/mean_abs", "dataset", "[n]", "always", "mean over t of |followed - "
          "planned| (the paper's Table II); attr names: the states"),
    *(Entry(f"errors/{key}", "scalar", "", when, meaning) for key, when, meaning in (
        ("final_state_error", "always", "|x_followed(T) - goal|"),
        ("max_admissibility", "always", "max_t |F_c^T v_t| / |v_t|, unit covectors"),
        ("max_constraint", "always", "max |q(v)| over the plan"),
        ("max_constraint_followed", "always", "max |q(x)| over the followed path"),
        ("length", "always", "the plan's length in G (eq. 5)"),
        ("energy", "always", "int |u|^2 dt of the controls"),
        ("min_clearance", "always", "least clearance of the followed path to the obstacles "
         "(+inf without obstacles)"),
        ("min_clearance_planned", "always", "the same for the plan"),
        ("max_limit_excess", "a robot", "how far the followed joints leave their limits "
         "(0 within them)"),
        ("max_limit_excess_planned", "a robot", "the same for the plan"),
        ("integration_error", "a system with drift", "the followed path's estimated error "
         "(RK4 on the controls' knots, extrapolated)"),
        ("max_control_excess", "a robot with torque limits", "how far the controls leave "
         "their limits, on their knots and between them (0 within them)"),
        ("weighted_energy", "a robot with effort weights", "int sum_i w_i u_i^2 dt, the "
         "effort its plan minimises"))),
    *(Entry(f"{group}/{key}", "dataset", shape.replace("K", letter), when, meaning)
      for group, letter, when in (("controls", "K", "always"),
                                  ("corrected", "L", "solver.correct"))
      for key, shape, meaning in (
          ("knots_t", "[K]", "the times of the knots the controls were integrated from (the "
           "grid, the landing grid, or the Chebyshev nodes; in [0, T] like t)"),
          ("knots_u", "[K, p]", "the controls there; attr interpolation (cubic_spline or "
           "chebyshev) and attr replay (how to rebuild u(t) so that integrating it from "
           "the start gives the stored path and errors)"))),
    Entry("corrected/u", "dataset", "[N, p]", "solver.correct", "the controls landed on "
          "the goal; attr names"),
    Entry("corrected/x", "dataset", "[N, n]", "solver.correct", "the path they produce"),
    Entry("errors_corrected/*", "scalar", "", "solver.correct", "the error table of "
          "corrected/ against the same plan (the keys of errors/, mean_abs with its attr)"),
    *(Entry(f"{group}.worst_pair", "attr", "", "obstacles or self-collision", "where the "
            f"{what} comes nearest to a collision: FRAME – obstacles/J, or LINK/sphereI – "
            "LINK/sphereJ (a robot's self-collision)")
      for group, what in (("errors", "followed path"), ("errors_corrected", "landed path"))),
    Entry("sketch/waypoints", "dataset", "[W, n]", "a planner's sketch",
          "the waypoints of the sketch (v at s = 0 runs along their polygon at a uniform "
          "joint-space speed): a sampling planner's path, shortened, its corners cut"),
    Entry("body/radius", "dataset", "[B]", "a robot with collision spheres",
          "the radii of the robot's B collision spheres (m)"),
    Entry("body/delivered", "dataset", "[N, B, 3]", "a robot with collision spheres",
          "their centres in the world along the delivered path (corrected/x, else "
          "followed/x)"),
    *(Entry(f"trajectory/{key}", "dataset", shape, "timing", meaning)
      for key, shape, meaning in (
          ("t", "[Q]", "the timed path's times (s), from 0 to its duration"),
          ("s", "[Q]", "the plan's parameter t / T there (the grid's points among them, "
           "every timing.samples-th)"),
          ("q", "[Q, n]", "the states there (at the grid's points: the delivered path's)"),
          ("qd", "[Q, n]", "their velocities (per s)"),
          ("qdd", "[Q, n]", "their accelerations (per s^2; constant path acceleration "
           "between grid points: they jump there)"),
          ("velocity_limit", "[n]", "the velocity limits it keeps (|qd| <= them)"),
          ("acceleration_limit", "[n]", "the acceleration limits it keeps"),
          ("qddd", "[Q, n]", "with timing.jerk: the jerks there (per s^3)"),
          ("jerk_limit", "[n]", "with timing.jerk: the jerk limits it keeps"))),
    *(Entry(f"trajectory.{key}", "attr", "", "timing", meaning) for key, meaning in (
        ("duration", "its duration (s)"),
        ("source", "the path timed: corrected (the landed controls') or followed"),
        ("method", "toppra (time-optimal along the path), or with jerk limits minimum-jerk "
         "blend (s = 10 u^3 - 15 u^4 + 6 u^5 of u = t / T, T the least within the limits)"),
        ("rounds", "the timings run (more than 1: limits scaled down where the path "
         "exceeded them between toppra's points)"))),
    Entry("skeleton/joints", "dataset", "[N, J, 3]", "a robot", "its J joints' world "
          "positions along the delivered path; attr names: the joints"),
    Entry("skeleton/parents", "dataset", "[J]", "a robot", "each joint's parent's index "
          "in skeleton/joints (-1: the world's origin)"),
    Entry("obstacles", "group", "", "always", "one group per obstacle, J = 0, 1, ..."),
    *(Entry(f"obstacles/{{J}}.{key}", "attr", "", "an obstacle", meaning)
      for key, meaning in (
          ("type", "circle, sphere, box, cylinder or capsule"),
          ("coords", "the coordinates it lives in (a robot's: x, y, z of the world)"),
          ("margin", "its inflation"),
          ("center", "a circle's, sphere's or cylinder's centre"), ("radius", "its radius"),
          ("lower", "a box's lower corner"), ("upper", "its upper corner (in its own axes)"),
          ("orientation", "a turned box's or a cylinder's unit quaternion [qx, qy, qz, qw]"),
          ("length", "a cylinder's length along its axis (its turned z)"),
          ("a", "a capsule's segment's first end"), ("b", "its other end"),
          ("frames", "a robot's: the frames kept from it"))),
    *(Entry(f"solver/{key}", "scalar", "", when, meaning) for key, when, meaning in (
        ("points", "always", "grid points in t"), ("s_max", "always", "the flow time asked"),
        ("snapshots", "always", "curves stored"), ("rtol", "always", "the flow's rtol"),
        ("atol", "always", "the flow's atol"), ("integrator", "always", "BDF or Radau"),
        ("k", "always", "the penalty solved at"), ("form", "always", "the metric's form"),
        ("status", "always", "the solve's status"), ("message", "always", "its message"),
        ("wall_time_s", "always", "the solve's time (flow, Newton, landing)"),
        ("compile_time_s", "always", "the model's build or load time; attr cached: from "
         "the compile cache or not"),
        ("method", "always", "flow, steady or auto"),
        ("flow_status", "always", "the flow's (or the warm-up's) status"),
        ("correct", "always", "whether the controls were landed"),
        ("warm_s", "always", "the warm-up's flow time"), ("horizon", "always", "T: t runs "
         "over [0, T]"), ("drift", "always", "whether the system has drift (the affine GHF)"),
        ("warm_ds_max", "always", "the warm-up's longest step (0: uncapped)"),
        ("warm_ds0", "always", "its first step"),
        ("newton_test", "always", "residual or natural"),
        ("landing", "always", "change or energy"),
        ("landing_points", "always", "points landed on (0: the grid's)"),
        ("tolerance", "always", "the delivered path's largest final-state error that "
         "reaches the goal (above it: missed)"),
        ("final_state_error", "always", "|x(T) - goal| of the delivered path (corrected/ "
         "where the controls were landed, else controls/): what missed is judged by"),
        ("geodesic_terms", "always", "native (compiled C) or numpy"),
        ("steps", "always", "the flow's steps (the warm-up's)"),
        ("nfev", "always", "right-hand sides"), ("njev", "always", "Jacobians"),
        ("nlu", "always", "LU factorisations"),
        ("flow_wall_time_s", "always", "the flow's (the warm-up's) time"),
        ("newton_iterations", "methods steady and auto", "Newton iterations, all stages"),
        ("newton_converged", "methods steady and auto", "whether Newton converged at k"),
        ("newton_k_reached", "methods steady and auto", "the largest k Newton converged at"),
        ("newton_message", "methods steady and auto", "Newton's message"),
        ("newton_wall_time_s", "methods steady and auto", "Newton's and the continuation's "
         "time"),
        ("newton_stages", "methods steady and auto", "continuation stages"),
        ("newton_residual", "methods steady and auto", "max |v_tt + Gamma(v_t, v_t)| at the "
         "solution"),
        ("warm_k", "methods steady and auto", "the warm-up's k"),
        ("warm_steps", "methods steady and auto", "backward-Euler warm-up steps"),
        ("descent", "methods steady and auto", "whether the warm-up was the descent on the "
         "discrete action (solver.descent; then warm_steps are its kept implicit steps and "
         "s_max the flow time they reached)"),
        ("flowed_on", "methods steady and auto", "how many times the warm-up flow went on, for "
         "as long again, where Newton did not converge from its curve (s_max is then "
         "solver.warm_s times 2^flowed_on)"),
        ("correction_steps", "solver.correct", "the landing's Newton steps"),
        ("correction_landed", "solver.correct", "whether it landed"),
        ("correction_message", "solver.correct", "its message"),
        ("correction_wall_time_s", "solver.correct", "its time"),
        ("discretisation", "method steady", "chebyshev or differences"),
        ("nodes", "a Chebyshev steady solve", "nodes of the plan"),
        ("nodes_tried", "a Chebyshev steady solve", "node counts solved on"),
        ("nodes_tail", "a Chebyshev steady solve", "its trailing Chebyshev coefficients, "
         "relative"),
        ("nodes_resolved", "a Chebyshev steady solve", "whether the tail is below the "
         "tolerance"))),
    *(Entry(f"frames/{{NAME}}/{which}", "dataset", "[N, 3]", "a robot with tasks",
            f"a task frame's world position along the {what}")
      for which, what in (("planned", "plan"), ("followed", "followed path"),
                          ("corrected", "landed controls' path"))),
    Entry("nodes/t", "dataset", "[M]", "a Chebyshev steady solve", "the plan's nodes"),
    Entry("nodes/v", "dataset", "[M, n]", "a Chebyshev steady solve", "the plan there"),
    Entry("nodes/coefficients", "dataset", "[M, n]", "a Chebyshev steady solve",
          "its Chebyshev coefficients"),
    Entry("nodes/u_corrected", "dataset", "[M, p]", "a Chebyshev steady solve, landed",
          "the landed controls at the nodes"),
    Entry("hermite/t", "dataset", "[M]", "a plan on its Hermite path (the descent's fallback "
          "of a robot's dynamics)", "the path's nodes, evenly spaced"),
    Entry("hermite/v", "dataset", "[M, n]", "a plan on its Hermite path", "the nodes' "
          "states (q, q_dot): the plan is the cubic Hermite path through them, path/ its "
          "samples"),
)

#: The ``solver/*`` keys that hold text; every other one holds a number or a flag.
SOLVER_TEXT = frozenset({"integrator", "form", "status", "message", "method", "flow_status",
                         "newton_message", "correction_message", "discretisation",
                         "nodes_tried", "newton_test", "landing", "geodesic_terms"})
ERROR_KEYS = ("final_state_error", "max_admissibility", "max_constraint",
              "max_constraint_followed", "length", "energy", "min_clearance",
              "min_clearance_planned", "max_limit_excess", "max_limit_excess_planned",
              "integration_error", "max_control_excess", "weighted_energy")
