"""What ``msketch check`` prints of a problem: its states, covectors and controls, its frame
and metric (the backend's :meth:`backends.base.Backend.describe`), its obstacles, the frame's
rank along the sketch and Chow's condition (with drift: the accessibility rank condition)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionsketch_cli.backends import backend
from motionsketch_cli.controllability import Controllability, controllability
from motionsketch_cli.errors import printable
from motionsketch_cli.model.base import Model
from motionsketch_cli.model.rank import frame_rank_measure
from motionsketch_cli.spec.obstacles import FrameObstacle
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.systems import control_system


@dataclass(frozen=True)
class Inspection:
    """``msketch check``'s findings: the headline (rich markup, the file's names escaped), the
    lines after it (plain text, printable: :func:`errors.printable`) and Chow's (or the
    accessibility) check along the sketch."""

    headline: str
    lines: tuple[str, ...]
    chow: Controllability


#: The most obstacles listed one by one (a mesh's cover or a scene's are hundreds).
LISTED = 40


def inspect(problem: Problem, model: Model, depth: int | None = None) -> Inspection:
    """Describe ``problem`` and its ``model`` and check them along the sketch, with Lie
    brackets up to ``depth``."""
    from rich.markup import escape

    names = problem.state_names
    system = control_system(model, problem.horizon)

    def text(value: str) -> str:  # a name of the file (a URDF's joint): shown, not read
        return escape(printable(value))

    headline = (f"[bold]{text(problem.name)}[/]: {problem.n} states "
                f"({text(', '.join(names))}), {model.m} inadmissible covectors, {system.p} "
                f"controls ({text(', '.join(system.names))}); {problem.form} metric, "
                f"k = {problem.k:g}")
    lines = list(backend(problem.backend).describe(problem, model))
    if problem.form == "projector" and not model.m and not model.p:
        lines.append("\nno constraint: Q = 0, so G = I whatever k (the energy is int |v_t|^2, "
                     "whose minimum without obstacles is the straight line); the controls are "
                     "the velocity itself, u = v_t")
    elif problem.form == "projector":
        lines.append("\nG = k Q + P with Q = F_c (F_c^T F_c)^-1 F_c^T the projector on the "
                     "covectors and P = I - Q (evaluated numerically; cond G = k); the controls "
                     + ("are the fields' (u = F_f^+ v_t)" if model.p else
                        "are the admissible velocity u = P(v) v_t"))
    if model.has_drift:
        lines.append(f"\nthe affine GHF over [0, {problem.horizon:g}]: minimises the action of "
                     "L = (xdot - f0)^T G (xdot - f0) = k |a_c|^2 + |u|^2 (xdot - f0 = F_c a_c "
                     "+ F_d u); the controls are u = [0 I] F^-1 (xdot - f0)")
    if problem.obstacles:
        lines.append(f"\nobstacles, barrier G_b = (1 + sum_j {problem.barrier[0]:g} / "
                     f"g_j^{problem.barrier[1]:g}) G:")
        listed = [f"  [{j}] {o.label}, margin {o.margin:g}"
                  for j, o in enumerate(problem.obstacles)]
        if len(listed) > LISTED:  # a scene's or a mesh's hundreds: the first and the last
            listed[LISTED - 5:-5] = [f"  ... {len(listed) - LISTED} more (a result "
                                     "file's `obstacles/` holds every one)"]
        lines += listed
        meshes = {id(o.covers): o.covers for o in problem.obstacles
                  if isinstance(o, FrameObstacle) and o.covers is not None}
        lines += [f"  {mesh.path}: a {'closed' if mesh.closed else 'open'} mesh of "
                  f"{len(mesh.faces)} triangles, kept out by the spheres of its cover (by "
                  "its own distance in the barrier of `form: distance`); the delivered "
                  "path's clearance is measured against its triangles"
                  for mesh in meshes.values()]
    t = np.linspace(0, 1, problem.solver.points)
    v = problem.sketch(t)
    rank = frame_rank_measure(model, model.F(v))
    label = "F" if model.m + model.p == model.n else "F_c"
    if model.m + model.p:
        lines.append(f"\nsketch: {label} finite and of full rank at all {len(t)} points "
                     f"(min rank measure {rank.min():.3g})"
                     + ("; F_f^T F_c = 0 there" if model.p and not model.has_drift else ""))
    else:
        lines.append(f"\nsketch: no covectors and no fields, every velocity admissible "
                     f"({len(t)} points)")
    chow = controllability(model, system, v, t, depth)
    lines.append(chow.summary())
    # a backend's description quotes the file (a URDF's frame names): nothing raw on screen
    return Inspection(headline=headline, lines=tuple(printable(line, keep="\n")
                                                     for line in lines), chow=chow)
