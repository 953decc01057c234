"""Checks of meaning of a model on its problem's sketch, on the grid solved on: the sketch
finite, the domain guards of the expressions (``tan`` away from pi/2), the frame finite and
of full rank, the fields orthogonal to the covectors (F_f^T F_c = 0, eq. 7)."""

from __future__ import annotations

import numpy as np

from motionsketch_cli.errors import GeometryError
from motionsketch_cli.model.base import Model
from motionsketch_cli.model.rank import check_along
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.spec.sections import GUARD_REFINE, guard_violated

#: Largest |F_f^T F_c| relative to the column norms accepted along the sketch.
ORTHO_TOL = 1e-8


#: Where F comes from, by the sections a file may have, the first it has blamed: a mechanical
#: system's F holds M^-1 (its mass matrix or kinetic energy), a robot's its URDF or tasks.
FRAME_SECTIONS = ("mechanics.mass_matrix", "mechanics.kinetic", "mechanics", "vector_fields",
                  "constraints", "tasks", "robot", "drift")


def frame_section(model: Model, problem: Problem) -> str:
    """The field of ``problem``'s file that a failure of F on the sketch is about: one the
    file has (a mechanical system's has no ``constraints`` or ``vector_fields``)."""
    given = "vector_fields" if model.fields_given else "constraints"
    if given in problem.lines:
        return given
    return next((key for key in FRAME_SECTIONS if key in problem.lines), given)


def verify(model: Model, problem: Problem, points: int | None = None) -> None:
    """Checks of meaning on the sketch, on ``points`` grid points (default: the file's):
    F finite and of full rank, F_f^T F_c = 0, the domain guards of every expression.

    ``points`` is the grid the solve runs on (:attr:`spec.settings.Settings.points`); the
    guards are checked on GUARD_REFINE times as many.

    Raises
    ------
    GeometryError
        Naming the field (:func:`frame_section`: ``vector_fields``, ``constraints``,
        ``mechanics.mass_matrix``, ...) and the t where the check fails.
    """
    t = np.linspace(0.0, 1.0, points or problem.solver.points)
    v = problem.sketch(t)
    where = frame_section(model, problem)

    def fail(message: str, field_path: str = where) -> GeometryError:
        return GeometryError(message, source=problem.source, field=field_path,
                             line=problem.line_of(field_path))

    if not np.isfinite(v).all():
        i = int(np.argmax(~np.isfinite(v).all(axis=1)))
        raise fail(f"the sketch is not finite at t={t[i]:.4g}", "sketch")
    if model.guards:
        dense = np.linspace(0.0, 1.0, GUARD_REFINE * (len(t) - 1) + 1)
        g = model.guard_values(problem.sketch(dense))
        for j, (path, kind, what) in enumerate(model.guards):
            bad = guard_violated(kind, g[:, j])
            if bad.any():
                i = int(np.argmax(bad))
                raise fail(f"{what} on the sketch at t={dense[i]:.4g} "
                           f"(x = {np.round(problem.sketch(dense[i:i + 1])[0], 6).tolist()}); "
                           "change the sketch or the expression", path)
    why = check_along(model, v, t)
    if why:
        fix = ("M(q) must be invertible along the sketch" if where.startswith("mechanics")
               else "choose other fields or another sketch")
        raise fail(f"on the sketch: {why}; {fix}")
    if model.has_drift:  # F_c spans directions beside F_d's (a complement): F invertible
        return
    F = model.F(v)
    Fc, Ff = F[..., : model.m], F[..., model.m :]
    cross = np.abs(np.swapaxes(Ff, -1, -2) @ Fc)
    scale = np.linalg.norm(Ff, axis=-2)[..., :, None] * np.linalg.norm(Fc, axis=-2)[..., None, :]
    rel = cross / np.maximum(scale, 1e-300)
    if rel.size and rel.max() > ORTHO_TOL:
        i, a, _ = np.unravel_index(np.argmax(rel), rel.shape)
        name = model.field_names[a]
        field_path = f"vector_fields.{name}" if model.fields_given else "constraints"
        raise fail(
            f"field `{name}` is not admissible: |f^T F_c| / (|f||F_c|) = {rel.max():.2g} at "
            f"t={t[i]:.4g}; every field must be orthogonal to every constraint covector",
            field_path)
