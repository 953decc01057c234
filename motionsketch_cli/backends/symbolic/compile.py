"""compile(system, problem) -> GeneratedModel: the symbolic backend's build, a pure function.

The geometry (:mod:`geometry`), its Lie brackets (eq. 2) up to the depth asked, the domain
guards of its expressions, and their numpy code (:mod:`codegen`) as a :class:`GeneratedModel`.
It does not check the model on the sketch (:mod:`checks` does, on the grid solved on), and
knows nothing of the compile cache, which wraps it from outside (:mod:`io.cache`, keyed by
:func:`code_key`).
"""

from __future__ import annotations

import functools
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.backends.symbolic.codegen import generate_source
from motionsketch_cli.backends.symbolic.generated import LIE_DEPTH, GeneratedModel, load_source
from motionsketch_cli.backends.symbolic.geometry import (
    Geometry,
    build_geometry,
    domain_guards,
    lie_brackets,
)
from motionsketch_cli.backends.symbolic.spec import SymbolicSystem
from motionsketch_cli.errors import GeometryError, ProblemError, shorten
from motionsketch_cli.lazy import library
from motionsketch_cli.model.rank import BRACKET_RANK_TOL
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.spec.sections import GUARD_REFINE, guard_failure

if TYPE_CHECKING:
    import sympy as sp

    from motionsketch_cli.spec.settings import NativeOptions
else:
    sp = library("sympy")

#: The deepest bracket compiled for a system with drift: a mechanical system's drift is
#: rational in its coordinates and its brackets grow fast (the cart-pole's to depth 3 take
#: 55 s of sympy, to depth 2 0.6 s; depth 2 reaches full rank on every shipped one).
DRIFT_LIE_DEPTH = 3
#: Where :func:`_full_rank_on_sketch` looks (fractions of the horizon).
RANK_SAMPLES = (0.0, 0.25, 0.5, 0.75, 1.0)


def code_key(system: SymbolicSystem, problem: Problem, lie_depth: int = LIE_DEPTH) -> list:
    """Everything the generated code depends on, as plain data (not start, goal, k, the
    sketch or the grid): the compile cache's key of the code (:mod:`io.cache` hashes it)."""
    mechanics = system.mechanics
    if mechanics is not None:
        mechanics = [sp.srepr(mechanics.mass), sp.srepr(mechanics.potential),
                     mechanics.input_matrix.tolist(), list(mechanics.input_names)]
    obstacles = [{key: value.tolist() if isinstance(value, np.ndarray) else value
                  for key, value in o.to_dict().items()} for o in problem.obstacles]
    return ["code", lie_depth, problem.form, list(problem.state_names),
            sp.srepr(system.holonomic), sp.srepr(system.nonholonomic),
            [[name, sp.srepr(f)] for name, f in system.vector_fields], obstacles,
            list(problem.barrier), sp.srepr(system.drift), mechanics]


def _section(system: SymbolicSystem, problem: Problem, *, mass: bool = False) -> str:
    """The field of the file a failed derivation is blamed on: a section the file has
    (``mechanics`` derives its frame from ``mass_matrix`` or ``kinetic`` and ``potential``;
    it has no ``constraints`` or ``vector_fields``), or with ``mass`` the mass matrix's."""
    if system.mechanics is not None:
        if mass:
            for key in ("mechanics.mass_matrix", "mechanics.kinetic"):
                if problem.line_of(key) is not None:
                    return key
        return "mechanics"
    return "vector_fields" if system.vector_fields else "constraints"


def _full_rank_on_sketch(x: tuple, points: np.ndarray, target: int, fields: list) -> bool:
    """Whether ``fields`` (sympy columns) reach rank ``target`` at the sketch's ``points``
    (at :data:`RANK_SAMPLES`): deeper brackets are then not compiled (a fully actuated
    pendulum needs none, and each costs seconds of sympy); the check along the whole sketch
    is :func:`controllability.controllability`'s."""
    columns = sp.lambdify(x, sp.Matrix.hstack(*fields), "numpy")
    for point in points:
        with np.errstate(all="ignore"):  # numpy scalars: a pole is inf, not ZeroDivisionError
            B = np.asarray(columns(*(np.float64(v) for v in point)), dtype=float)
        norms = np.linalg.norm(B, axis=0)
        B = B[:, norms > 0] / norms[norms > 0]
        if not np.isfinite(B).all() or B.shape[1] < target:
            return False
        sv = np.linalg.svd(B, compute_uv=False)
        if (sv > BRACKET_RANK_TOL * sv[0]).sum() < target:
            return False
    return True


def _check_guards(system: SymbolicSystem, problem: Problem,
                  guards: list[tuple[str, str, Any, str]]) -> None:
    """The domain guards on the file's sketch, on :data:`sections.GUARD_REFINE` times its
    points: ``sqrt(q1)`` in a potential is refused at once, not after the geometry's and
    the code's generation (27 s for a double pendulum); :func:`checks.verify` checks them
    again on the grid solved on."""
    if not guards:
        return
    dense = np.linspace(0.0, 1.0, GUARD_REFINE * (problem.solver.points - 1) + 1)
    x = problem.sketch(dense)
    values = np.empty((len(dense), len(guards)))
    with np.errstate(all="ignore"):
        for j, (_, _, g, _) in enumerate(guards):
            f = sp.lambdify(system.state, g, "numpy")
            values[:, j] = np.broadcast_to(np.asarray(f(*x.T), dtype=float), dense.shape)
    failed = guard_failure([(path, kind, what) for path, kind, _, what in guards], values,
                           problem.sketch, dense, problem.source, problem.lines)
    if failed is not None:
        raise failed


def compile_model(
    system: SymbolicSystem, problem: Problem, *, native: NativeOptions | None = None,
    lie_depth: int = LIE_DEPTH, geometry: Geometry | None = None,
) -> GeneratedModel:
    """Build the geometry of the symbolic ``system`` and generate its numpy code (eq. 2,
    7-10).

    ``geometry`` may be passed if it was built already; ``lie_depth`` is the deepest Lie
    bracket compiled for the controllability check; ``native`` says whether and where the
    model may build its C tables (:meth:`GeneratedModel.native_terms`).

    Raises
    ------
    GeometryError
        The expressions give no usable frame, or are beyond what sympy or Python can
        compile.
    """
    begin = time.perf_counter()
    where = _section(system, problem)
    try:
        guards = domain_guards(system)
        _check_guards(system, problem, guards)  # before the geometry's minutes of sympy
        geometry = build_geometry(system, problem) if geometry is None else geometry
        # with F of full rank the fields alone span p directions; where the holonomic
        # constraints leave no more (p = n - n_q, the arms), no bracket can add one
        needed = problem.n - len(system.holonomic) > geometry.Ff.shape[1]
        generators, labels = geometry.Ff, geometry.field_names
        depth = lie_depth if needed else 0
        enough = None
        if geometry.f0 is not None:  # the accessibility algebra: f0 joins the generators
            generators, labels = geometry.f0.row_join(geometry.Ff), ("f0", *labels)
            depth = min(depth, DRIFT_LIE_DEPTH)
            enough = functools.partial(_full_rank_on_sketch, geometry.x,
                                       problem.sketch(np.array(RANK_SAMPLES)),
                                       problem.n - len(system.holonomic))
        brackets = lie_brackets(generators, labels, geometry.x, depth,
                                simplify=geometry.f0 is None, enough=enough)
        source = generate_source(geometry, [f for _, _, f in brackets],
                                 [g for _, _, g, _ in guards])
        functions = load_source(source)
    except ProblemError:
        raise
    except (RecursionError, MemoryError):  # Python's compiler on the generated code
        raise GeometryError(
            "the expressions are too large: their metric's generated code is beyond what "
            "Python can compile; write them more simply", source=problem.source, field=where,
            line=problem.line_of(where)) from None
    except Exception as exc:  # noqa: BLE001 -- sympy's limits on unusual expressions
        if system.mechanics is not None and isinstance(
                exc, sp.matrices.exceptions.NonInvertibleMatrixError):
            where = _section(system, problem, mass=True)
            raise GeometryError(
                "the mass matrix is singular (det M = 0 for every q): every coordinate needs "
                "inertia; give M positive definite", source=problem.source, field=where,
                line=problem.line_of(where)) from None
        raise GeometryError(
            f"sympy cannot derive the geometry of these expressions ({type(exc).__name__}: "
            f"{shorten(exc)}); write them more simply", source=problem.source, field=where,
            line=problem.line_of(where)) from None
    return GeneratedModel(
        state_names=problem.state_names, field_names=geometry.field_names, n=problem.n,
        m=geometry.Fc.shape[1], p=geometry.Ff.shape[1], n_holonomic=len(system.holonomic),
        form=problem.form, source=source, functions=functions, native=native,
        has_barrier=geometry.beta is not None,
        bracket_labels=tuple(label for label, _, _ in brackets),
        bracket_depths=tuple(d for _, d, _ in brackets), lie_depth=depth,
        guards=tuple((path, kind, what) for path, kind, _, what in guards),
        fields_given=geometry.Ff_given, has_drift=geometry.f0 is not None,
        compile_time_s=time.perf_counter() - begin,
    )


def from_source(source: str, facts: dict[str, Any], native: NativeOptions | None
                ) -> GeneratedModel:
    """The model of a cached generated ``source`` and its :meth:`GeneratedModel.facts`."""
    values = dict(facts)
    for name in ("state_names", "field_names", "bracket_labels", "bracket_depths"):
        values[name] = tuple(values[name])
    values["guards"] = tuple(tuple(g) for g in values["guards"])
    return GeneratedModel(source=source, functions=load_source(source), native=native,
                          cached=True, **values)
