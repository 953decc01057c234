"""Peer benchmark for robot problems: CasADi + IPOPT on the joint path with the tasks at the nodes.

    python scripts/peers_robots.py problems/panda_plane.yaml [--N 100 250] [--repeats 5]

The pin wheel has no ``pinocchio.casadi``, so the forward kinematics are built in CasADi SX
by chaining the reduced model's joint placements and joint motions (revolute about the
local x, y or z axis or an unaligned axis: Rodrigues' formula; prismatic: a translation),
as a CasADi user would without Pinocchio's CasADi bindings; it matches pin's placements to
1e-12 (checked at the start and the goal).  The NLP, for the joints q in R^n:

    minimise   h sum_k |U_k|^2                      (int |qdot|^2 for piecewise-constant U)
    subject to X_{k+1} = X_k + h U_k,  X_0 = start,  X_{N-1} = goal,
               c(X_k) = 0 at the interior nodes     (every task equation, as motionsketch's)
               |p_f(X_k) - c|^2 >= (r + margin)^2   (spheres; boxes: the superellipse >= 1)

on N nodes (h = 1 / (N - 1)); exact Hessian, MUMPS, IPOPT's default tolerance.  The initial
guess is the straight line in joint space (motionsketch's default sketch).  Reported:
``time_s`` (the median IPOPT call), ``build_s`` (the SX graph and ``nlpsol``), iterations,
status, ``energy``, ``final_state_error`` (|X_{N-1} - goal|: qdot = u integrates exactly),
``max_task`` (the largest task residual at the nodes and at the interval midpoints of the
piecewise-linear path, where the nodes' constraints do not reach).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from peers import timed_solves  # noqa: E402

from motionsketch_cli import compile_problem, load_problem  # noqa: E402


def rotation(ca: Any, axis: np.ndarray, angle: Any) -> Any:
    """Rodrigues: the rotation by ``angle`` about the unit ``axis``, as an SX matrix."""
    K = ca.SX(np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]],
                        [-axis[1], axis[0], 0]], dtype=float))
    return ca.SX.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


def joint_motion(joint: Any) -> tuple[str, np.ndarray]:
    """("revolute" | "prismatic", its unit axis) of a one-coordinate Pinocchio joint."""
    name = joint.shortname()
    for kind, prefix in (("revolute", "JointModelR"), ("prismatic", "JointModelP")):
        if name in (prefix + "X", prefix + "Y", prefix + "Z"):
            return kind, np.eye(3)["XYZ".index(name[-1])]
    # a model's joints are of the generic type, whose extract() is the joint itself
    axis = getattr(joint, "axis", None)
    if axis is None and hasattr(joint, "extract"):
        axis = joint.extract().axis
    if "RevoluteUnaligned" in name:
        return "revolute", np.asarray(axis, dtype=float)
    if "PrismaticUnaligned" in name:
        return "prismatic", np.asarray(axis, dtype=float)
    raise ValueError(f"no CasADi kinematics for joint type {name}")


def forward_kinematics(ca: Any, model: Any, q: Any, frames: tuple[str, ...]
                       ) -> dict[str, tuple[Any, Any]]:
    """{frame: (p (3,), R (3, 3))} as SX expressions in the SX joint vector ``q``."""
    placements: list[tuple[Any, Any]] = [(ca.SX.eye(3), ca.SX.zeros(3))]
    for j in range(1, model.njoints):
        Rp, pp = placements[model.parents[j]]
        M = model.jointPlacements[j]
        R = ca.mtimes(Rp, ca.SX(M.rotation))
        p = pp + ca.mtimes(Rp, ca.SX(M.translation))
        kind, axis = joint_motion(model.joints[j])
        qj = q[model.joints[j].idx_q]
        if kind == "revolute":
            R = ca.mtimes(R, rotation(ca, axis, qj))
        else:
            p = p + ca.mtimes(R, ca.SX(axis)) * qj
        placements.append((R, p))
    out = {}
    for name in frames:
        frame = model.frames[model.getFrameId(name)]
        R, p = placements[frame.parentJoint]
        out[name] = (p + ca.mtimes(R, ca.SX(frame.placement.translation)),
                     ca.mtimes(R, ca.SX(frame.placement.rotation)))
    return out


def solve_robot(path: str | Path, N: int | None = None, *, repeats: int = 1,
                between: Callable[[], Any] | None = None) -> dict[str, Any]:
    """Solve the robot problem file ``path`` with CasADi + IPOPT (module docstring);
    ``between``: :func:`peers.timed_solves`'."""
    import casadi as ca

    problem = load_problem(path)
    if problem.backend != "pinocchio" or problem.drifting:
        raise ValueError(f"{problem.source}: not a kinematic robot problem (this peer takes "
                         "`robot:` files without `dynamics`; a system with drift: "
                         "scripts/peers_drift.py)")
    spec = problem.system  # the Pinocchio backend's RobotSpec
    model = spec.kinematics.model
    N = problem.solver.points if N is None else int(N)
    n, h = problem.n, 1.0 / (N - 1)
    begin = time.perf_counter()
    q = ca.SX.sym("q", n)
    frames = tuple(dict.fromkeys(spec.frames + tuple(f for o in problem.obstacles
                                                     for f in o.frames)))
    kin = forward_kinematics(ca, model, q, frames)
    residuals = []
    for eq in spec.equations:
        p, R = kin[eq.frame]
        if eq.kind == "position":
            residuals.append(ca.dot(ca.SX(eq.e), p - ca.SX(eq.p0)))
        else:
            residuals.append(ca.dot(ca.SX(eq.e), ca.mtimes(R, ca.SX(eq.axis))))
    tasks = ca.Function("tasks", [q], [ca.vertcat(*residuals)])
    X = ca.SX.sym("X", n, N)
    U = ca.SX.sym("U", n, N - 1)
    g = [ca.vec(X[:, 1:] - X[:, :-1] - h * U), X[:, 0] - problem.start,
         X[:, -1] - problem.goal, ca.vec(tasks.map(N - 2)(X[:, 1:-1]))]
    lbg = [0.0] * sum(int(np.prod(e.shape)) for e in g)
    # obstacles: the frames' distance at the interior nodes, as the symbolic peer does
    for o in problem.obstacles:
        shape = o.shape  # a FrameObstacle: the world shape kept from its frames
        for frame in o.frames:
            p = kin[frame][0]
            if o.type == "box":
                mid = (shape.lower + shape.upper) / 2
                half = (shape.upper - shape.lower) / 2 + o.margin
                gap = sum(((p[i] - mid[i]) / half[i]) ** 8 for i in range(3)) / 3
                bound = 1.0
            else:
                gap = ca.sumsqr(p - ca.SX(shape.center))
                bound = (shape.radius + o.margin) ** 2
            g.append(ca.vec(ca.Function("gap", [q], [gap]).map(N - 2)(X[:, 1:-1])))
            lbg += [bound] * (N - 2)
    equalities = len(lbg) - (N - 2) * sum(len(o.frames) for o in problem.obstacles)
    ubg = [0.0] * equalities + [np.inf] * (len(lbg) - equalities)
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": h * ca.sumsqr(U), "g": ca.vertcat(*g)}
    solver = ca.nlpsol("robot", "ipopt", nlp, {"print_time": False, "ipopt.print_level": 0,
                                               "ipopt.sb": "yes"})
    build_s = time.perf_counter() - begin
    t = np.linspace(0.0, 1.0, N)
    x0 = problem.start + np.outer(t, problem.goal - problem.start)
    u0 = np.tile((problem.goal - problem.start), (N - 1, 1))
    z0 = np.concatenate([x0.ravel(), u0.ravel()])
    z, time_s, stats = timed_solves(solver, z0, lbg, ubg, repeats, between)
    x = z[: n * N].reshape(N, n)
    u = z[n * N:].reshape(N - 1, n)
    ours = compile_problem(problem, check=False)
    for end in (problem.start, problem.goal):  # the SX kinematics are pin's
        assert np.abs(np.asarray(tasks(end), float).ravel() - ours.q(end)).max() < 1e-10
    mid = 0.5 * (x[1:] + x[:-1])
    return {
        "problem": problem.name, "N": N, "time_s": time_s,
        "build_s": build_s, "iterations": int(stats["iter_count"]),
        "status": str(stats["return_status"]), "success": bool(stats["success"]),
        "final_state_error": float(np.linalg.norm(x[-1] - problem.goal)),
        "energy": float(h * np.sum(u * u)),
        "max_task": float(max(np.abs(ours.q(x)).max(), np.abs(ours.q(mid)).max())),
        "min_clearance": (float(min(o.clearance(np.concatenate([x, mid])).min()
                                    for o in problem.obstacles)) if problem.obstacles else None),
        "t": t, "x": x, "u": u,
    }


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problems", nargs="+")
    parser.add_argument("--N", type=int, nargs="+", default=[100, 250])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print("| problem | N | CasADi s | build s | iterations | energy | final err | max task "
          "(nodes and midpoints) | status |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in args.problems:
        for N in args.N:
            r = solve_robot(path, N, repeats=args.repeats)
            print(f"| {r['problem']} | {N} | {r['time_s']:.4f} | {r['build_s']:.2f} | "
                  f"{r['iterations']} | {r['energy']:.6f} | {r['final_state_error']:.1e} | "
                  f"{r['max_task']:.1e} | {r['status']} |", flush=True)


if __name__ == "__main__":
    main()
