"""What `msketch check` prints of a robot problem (:func:`describe`)."""

from __future__ import annotations

from motionsketch_cli.spec.problem import Problem


def describe(problem: Problem) -> list[str]:
    """What ``msketch check`` prints of a robot problem: the model, its joints and limits,
    the tasks and their equations, and the goal's inverse kinematics."""
    spec = problem.system
    kin = spec.kinematics
    lines = [f"\nrobot `{spec.model}`" + (" (URDF)" if spec.urdf else " (example-robot-data)")
             + (f", locked: {', '.join(f'{j} = {v:g}' for j, v in spec.locked.items())}"
                if spec.locked else ""), "joints (start, goal, limits):"]
    if spec.dynamics:
        lines = [lines[0] + f", with its dynamics over [0, {problem.horizon:g}]: the state is "
                 "the joints and their velocities; xdot = f0 + F_d u with f0 = (v, aba(q, v, "
                 "0)) and F_d = (0, M^-1 B) from Pinocchio (crba, aba and their derivatives); "
                 "G = blockdiag(k I, M W M) (the mechanical form); inputs "
                 + ", ".join(spec.input_names), "state (start -> goal, limits):"]
        speed = [v if v > 0 else float("inf") for v in kin.velocity]
        bounds = [(lo, hi) for lo, hi in zip(kin.lower, kin.upper, strict=True)]
        bounds += [(-v, v) for v in speed]
        for i, name in enumerate(problem.state_names):
            lines.append(f"  {name}: {problem.start[i]:.6g} -> {problem.goal[i]:.6g}  "
                         f"[{bounds[i][0]:g}, {bounds[i][1]:g}]")
        if spec.torque_limits is not None:
            lines.append("torque limits |u| <= " + ", ".join(
                f"{name} {limit:g}" for name, limit in zip(spec.input_names, spec.torque_limits,
                                                           strict=True)))
        if spec.effort_weights is not None:
            lines.append("effort int sum w_i u_i^2 dt, weights " + ", ".join(
                f"{name} {w:g}" for name, w in zip(spec.input_names, spec.effort_weights,
                                                   strict=True)))
        return lines
    for i, name in enumerate(problem.state_names):
        lines.append(f"  {name}: {problem.start[i]:.6g} -> {problem.goal[i]:.6g}  "
                     f"[{kin.lower[i]:g}, {kin.upper[i]:g}]")
    if spec.equations:
        lines.append(f"tasks on frames {', '.join(spec.frames)} ({len(spec.equations)} "
                     "equations c(q) = 0, the holonomic constraints; F_c = dc/dq^T, dF_c and "
                     "ddF_c exact from the frames' Jacobians through the joints' twists):")
        for eq in spec.equations:
            lines.append(f"  {eq.label}")
    else:
        lines.append("no tasks: a motion in joint space, with no holonomic constraint (F_c "
                     "empty, m = 0; the controls are the joint velocities)")
    if spec.body is not None:
        links: dict[str, int] = {}
        for sphere in spec.body.spheres:
            links[sphere.link] = links.get(sphere.link, 0) + 1
        lines.append(f"collision model: {spec.body.describe()}; obstacles without `frames` "
                     "are kept from all of them")
        lines.append("  " + ", ".join(f"{link} {k}" for link, k in links.items()))
    if spec.self_pairs is not None:
        lines += spec.self_pairs.describe()
    if spec.barrier_form != "superellipse":
        lines.append("barrier: the world shapes by their exact distance (metric.barrier.form: "
                     "distance)" + ("" if spec.barrier_reach is None else
                                    f", each term faded out between {spec.barrier_reach / 2:g} "
                                    f"and {spec.barrier_reach:g} m (reach)"))
    if spec.plan is not None:
        plan = spec.plan
        lines.append(f"sketch: {plan.planner}'s collision-free path ({plan.raw_count} "
                     f"waypoints, shortened and its corners cut to {len(plan.waypoints)}, "
                     f"{plan.seconds:.3g} s), at a uniform joint-space speed")
    poses = dict(spec.poses)
    for end in ("start", "goal"):
        if end in poses:
            pose = poses[end]
            at = ", ".join(f"{c:.6g}" for c in pose.position)
            turn = ("" if pose.orientation is None else
                    f", orientation [{', '.join(f'{c:.6g}' for c in pose.orientation)}]")
            lines.append(
                f"{end} by inverse kinematics: `{pose.frame}` at [{at}]{turn}, "
                f"from the {pose.seed}: {pose.iterations} iterations, residual "
                f"{pose.residual:.1e} (position {pose.position_error:.1e} m, orientation "
                f"{pose.orientation_error:.1e} rad), within the joint limits")
    if spec.ik_iterations and "goal" not in poses:
        lines.append(f"goal by inverse kinematics: {spec.ik_iterations} iterations, residual "
                     f"{spec.ik_residual:.1e}")
    return lines
