"""Checks of meaning of a model on its problem's sketch, on the grid solved on: the sketch
finite, the domain guards of the expressions (``tan`` away from pi/2), a mechanical system's
mass matrix positive definite, the frame finite and of full rank, the fields orthogonal to
the covectors (F_f^T F_c = 0, eq. 7)."""

from __future__ import annotations

import numpy as np

from motionsketch_cli.errors import GeometryError
from motionsketch_cli.model.base import Model
from motionsketch_cli.model.rank import check_along
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.spec.sections import GUARD_REFINE, guard_failure

#: Largest |F_f^T F_c| relative to the column norms accepted along the sketch.
ORTHO_TOL = 1e-8
#: A mass matrix whose smallest eigenvalue is below this share of its largest is refused:
#: not positive definite (or singular to rounding), it describes no mechanical system.
MASS_RCOND = 1e-12
#: Where a mechanical system's mass matrix comes from, in the order a file may give it.
MASS_FIELDS = ("mechanics.mass_matrix", "mechanics.kinetic", "robot.urdf", "robot")


def indefinite_mass(model: Model, x: np.ndarray) -> tuple[int, float] | None:
    """(the first point, M's smallest eigenvalue there) where the mass matrix M(q) of a
    mechanical ``model`` at the points ``x`` (N, n) is not positive definite
    (:data:`MASS_RCOND`, or not finite), else None (also for a model without one)."""
    if model.mass is None:
        return None
    M = np.asarray(model.mass(x), dtype=float)
    finite = np.isfinite(M).all(axis=(-2, -1))
    lam = np.full(len(x), -np.inf)
    if finite.any():
        lam[finite] = np.linalg.eigvalsh(0.5 * (M[finite] + np.swapaxes(M[finite], -1, -2)))[
            :, 0] - MASS_RCOND * np.abs(M[finite]).max(axis=(-2, -1))
    bad = ~(lam > 0)
    if not bad.any():
        return None
    i = int(np.argmax(bad))
    smallest = float(np.linalg.eigvalsh(M[i])[0]) if finite[i] else float("nan")
    return i, smallest


def mass_field(problem: Problem) -> str:
    """The field a problem's mass matrix comes from (:data:`MASS_FIELDS`)."""
    return next((f for f in MASS_FIELDS if problem.line_of(f) is not None), "mechanics")


def verify_mass(model: Model, problem: Problem, v: np.ndarray, t: np.ndarray,
                curve: str = "sketch") -> None:
    """Raise GeometryError naming the mass matrix's field where M(q) along the ``curve``
    ``v`` (on ``t``) is not positive definite: the metric G = blockdiag(k I, M W M) is
    definite either way, so nothing else would see it."""
    found = indefinite_mass(model, v)
    if found is None:
        return
    i, smallest = found
    where = mass_field(problem)
    q = np.round(v[i, : v.shape[1] // 2], 6).tolist()
    what = (f"its smallest eigenvalue is {smallest:.3g}" if not smallest > 0 else
            f"it is singular to rounding: its smallest eigenvalue {smallest:.3g} is below "
            f"{MASS_RCOND:g} of its largest entry")  # (1e300 and 1 in one M)
    raise GeometryError(
        f"the mass matrix is not positive definite on the {curve} at t={t[i]:.4g} (q = {q}): "
        f"{what}; a kinetic energy must be positive for every nonzero velocity",
        source=problem.source, field=where, line=problem.line_of(where))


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
        failed = guard_failure(model.guards, model.guard_values(problem.sketch(dense)),
                               problem.sketch, dense, problem.source, problem.lines)
        if failed is not None:
            raise failed
    verify_mass(model, problem, v, t)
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
