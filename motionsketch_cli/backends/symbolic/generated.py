"""The compiled problem: the sympy-generated implementation of the Model protocol.

:func:`compile_problem` builds the geometry (:mod:`geometry`), generates numpy
code for it (:mod:`codegen`) and checks the result on the sketch; a
:class:`CompiledProblem` holds that code's functions and evaluates the frame,
the metric's jet and the brackets at any batch of points (:mod:`model`'s
protocol: k is an argument).  Executing generated code needs numpy only: a
problem loaded from the compile cache (:mod:`cache`) never imports sympy.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from motionsketch_cli.errors import GeometryError, ProblemError, shorten
from motionsketch_cli.model import connection
from motionsketch_cli.model.projector import projector_jet, projector_metric
from motionsketch_cli.spec.obstacles import Obstacle
from motionsketch_cli.spec.problem import GUARD_REFINE, guard_violated

if TYPE_CHECKING:
    from motionsketch_cli.backends.symbolic.geometry import Geometry
    from motionsketch_cli.model.base import Model
    from motionsketch_cli.spec.problem import Problem

#: The functions of a generated module.
FUNCTIONS = ("F", "jet1", "jet2", "q", "sketch", "barrier", "brackets", "guards",
             "metric0", "metric1", "metric2", "active", "metric_form", "covectors0",
             "covectors1", "covectors2", "drift0", "drift1", "drift2", "drift_active",
             "native_metric", "native_covectors")
#: Default depth of the Lie brackets of the controllability check (eq. 2).
LIE_DEPTH = 3
#: The deepest bracket compiled for a system with drift: a mechanical system's drift is
#: rational in its coordinates and its brackets grow fast (the cart-pole's to depth 3 take
#: 55 s of sympy, to depth 2 0.6 s; depth 2 reaches full rank on every shipped one).
DRIFT_LIE_DEPTH = 3
#: Smallest rank measure of F (|det F| / prod |F columns|, or the covectors' smallest
#: relative singular value) accepted along a curve.
RANK_TOL = 1e-9
#: Largest |F_f^T F_c| relative to the column norms accepted along the sketch.
ORTHO_TOL = 1e-8


def load_source(source: str) -> dict[str, Callable]:
    """Execute generated ``source`` and return its functions (no sympy needed)."""
    namespace: dict = {}
    exec(compile(source, "<motionsketch generated>", "exec"), namespace)
    return {name: namespace[name] for name in FUNCTIONS if name in namespace}


#: A generated metric jet of more statements than this is evaluated numerically instead, from
#: the frame's generated jet (:func:`connection.metric_jet`), on at most NUMERIC_METRIC_POINTS
#: points: there every generated statement is a numpy call of fixed cost (about 1 us on the
#: Chebyshev default's 14 nodes) and the numeric products cost some 25 calls whatever the
#: metric.  At 14 nodes: two_link_circular (360 statements) 335 against 110 us, brockett (170)
#: 143-182 against 89 us, two_link_vertical (71) 47 against 96 us.  On hundreds of points the
#: generated code's elementwise work wins (circular, 248 points: 83 against 1474 us).
GENERATED_METRIC_MAX, NUMERIC_METRIC_POINTS = 120, 64


@dataclass(frozen=True)
class CompiledProblem:
    """A problem's geometry as numpy code generated from sympy (a :class:`model.Model`).

    Attributes
    ----------
    n, m, p : int
        States, inadmissible covectors (columns of F_c), admissible fields (columns
        of F_f; 0 in the projector form without ``vector_fields``).
    form : str
        ``seed`` (G = F D F^T, eq. 8), ``energy`` (G = F^-T D F^-1) or ``projector``
        (G = k Q + P, :mod:`projector`).
    start, goal, obstacles
        The problem's numbers, kept beside its code for the stages' convenience.
    source : str
        The generated numpy module.
    compile_time_s : float
        Wall time of :func:`compile_problem` (geometry, code generation, checks).
    fields_given : bool
        Whether F_f came from the problem's ``vector_fields`` (else derived or none).
    cached : bool
        Whether the generated code came from the compile cache.
    """

    #: Exact derivatives of the frame and the metric: up to the second.
    max_order: ClassVar[int] = 2

    name: str
    state_names: tuple[str, ...]
    field_names: tuple[str, ...]
    n: int
    m: int
    p: int
    n_holonomic: int
    form: str
    start: np.ndarray
    goal: np.ndarray
    source: str
    functions: dict[str, Callable] = field(repr=False, compare=False)
    compile_time_s: float = 0.0
    obstacles: tuple[Obstacle, ...] = ()
    has_barrier: bool = False
    bracket_labels: tuple[str, ...] = ()
    bracket_depths: tuple[int, ...] = ()
    lie_depth: int = LIE_DEPTH
    guards: tuple[tuple[str, str, str], ...] = ()
    fields_given: bool = False
    cached: bool = False
    has_drift: bool = False
    horizon: float = 1.0

    # ---- the Model protocol (x: shape (..., n)) ---------------------------------------
    def frame(self, x: np.ndarray, order: int = 0) -> tuple[np.ndarray, ...]:
        """The jet of F = [F_c F_f] (eq. 7), derivative axes over all n states."""
        name = ("F", "jet1", "jet2")[order]
        jet = self.functions[name](x)
        return (jet,) if order == 0 else jet

    def covectors(self, x: np.ndarray, order: int = 0
                  ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """The jet of F_c over the states it depends on (all n outside the projector form)."""
        fn = self.functions
        if f"covectors{order}" in fn:
            A = fn[f"covectors{order}"](x)
            return ((A,) if order == 0 else A), np.asarray(fn["active"](), dtype=np.intp)
        return tuple(J[..., : self.m] for J in self.frame(x, order)), np.arange(self.n)

    def metric(self, x: np.ndarray, k: float, order: int = 0
               ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """The jet of G at penalty ``k`` over the states G depends on, and those states.

        Returns ``((G, dG, ddG)[:order + 1], active)`` (``active`` an integer array)
        with ``dG[..., a, i, j] = dG_ij/dx_active[a]``: for the unicycle G depends on
        theta alone, so ddG has one entry per (i, j) instead of n^2.
        """
        fn = self.functions
        if self.form == "projector":
            A, active = self.covectors(x, order)
            jet = projector_metric(projector_jet(*A), k)
        elif "metric0" in fn and fn["metric_form"]() == self.form and not (
                self.metric_statements > GENERATED_METRIC_MAX
                and np.prod(np.shape(x)[:-1]) <= NUMERIC_METRIC_POINTS):
            jet = fn[f"metric{order}"](x, k)
            active = np.asarray(fn["active"](), dtype=np.intp)
        else:
            jet = connection.metric_jet(*self.frame(x, order), k=k, m=self.m, form=self.form)
            active = np.arange(self.n)
        if self.has_barrier:
            b, db, ddb = self.barrier(x)
            jet = connection.conformal(jet, (b, db[..., active],
                                             ddb[..., active[:, None], active]))
        return jet, active

    @functools.cached_property
    def metric_statements(self) -> int:
        """How many statements the generated second metric jet has (0 without one): its cost
        on a few points (:data:`GENERATED_METRIC_MAX`)."""
        begin = self.source.find("def metric2(")
        if begin < 0:
            return 0
        end = self.source.find("\ndef ", begin + 1)
        body = self.source[begin:end if end > 0 else None]
        return body.count("\n    _c") + body.count("\n    _u[")

    def drift(self, x: np.ndarray, order: int = 0
              ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """((f0, df0, ddf0)[:order + 1], active): the drift's jet over the states it depends
        on (``df0[..., a, i] = d f0_i / d x_active[a]``); f0 = 0 without drift."""
        fn = self.functions
        if not self.has_drift:
            x = np.asarray(x, dtype=float)
            zero = (np.zeros(x.shape), np.zeros(x.shape[:-1] + (0, self.n)),
                    np.zeros(x.shape[:-1] + (0, 0, self.n)))
            return zero[: order + 1], np.zeros(0, dtype=np.intp)
        jet = fn[f"drift{order}"](x)
        return ((jet,) if order == 0 else jet), np.asarray(fn["drift_active"](), dtype=np.intp)

    def barrier(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(beta, dbeta, ddbeta), shapes (...), (..., n), (..., n, n): the jet of the obstacle
        factor of G_b = beta G over all n states (``has_barrier`` only)."""
        return self.functions["barrier"](x)

    def q(self, x: np.ndarray) -> np.ndarray:
        """Holonomic constraint values, shape (..., n_holonomic)."""
        return self.functions["q"](x)

    def brackets(self, x: np.ndarray) -> np.ndarray:
        """F_f's fields and their Lie brackets as columns, shape (..., n, nb) (eq. 2)."""
        return self.functions["brackets"](x)

    # ---- conveniences --------------------------------------------------------------
    def F(self, x: np.ndarray) -> np.ndarray:
        """F = [F_c F_f], shape (..., n, m + p) (eq. 7)."""
        return self.functions["F"](x)

    def Fc(self, x: np.ndarray) -> np.ndarray:
        """Inadmissible covectors as columns, shape (..., n, m)."""
        return self.F(x)[..., : self.m]

    def Ff(self, x: np.ndarray) -> np.ndarray:
        """Admissible fields as columns, shape (..., n, p)."""
        return self.F(x)[..., self.m :]

    def sketch(self, t: np.ndarray) -> np.ndarray:
        """The sketch v(t, 0), shape (len(t), n)."""
        t = np.asarray(t, dtype=float)
        return self.functions["sketch"](t)

    def full_metric(self, x: np.ndarray, k: float, order: int = 0) -> tuple[np.ndarray, ...]:
        """(G,), (G, dG) or (G, dG, ddG) with derivative axes over all n states (zeros where
        G does not depend on a state); :meth:`metric` leaves those out."""
        jet, active = self.metric(x, k, order)
        if len(active) == self.n:
            return jet
        n, batch = self.n, np.shape(x)[:-1]
        out = [jet[0]]
        if order >= 1:
            dG = np.zeros(batch + (n, n, n))
            dG[..., active, :, :] = jet[1]
            out.append(dG)
        if order >= 2:
            ddG = np.zeros(batch + (n, n, n, n))
            ddG[..., active[:, None], active[None, :], :, :] = jet[2]
            out.append(ddG)
        return tuple(out)

    def G(self, x: np.ndarray, k: float) -> np.ndarray:
        """The metric G at penalty ``k``, shape (..., n, n)."""
        return self.metric(x, k)[0][0]

    def acceleration(self, x: np.ndarray, p: np.ndarray, k: float) -> np.ndarray:
        """Gamma(x)(p, p), the Christoffel term of eq. (9), shape (..., n)."""
        G, dG = self.full_metric(x, k, order=1)
        return connection.acceleration(G, dG, p)

    def christoffel(self, x: np.ndarray, k: float) -> np.ndarray:
        """Gamma^i_jk(x) (eq. 10), shape (..., n, n, n), by polarisation of Gamma(p, p)."""
        G, dG = self.full_metric(x, k, order=1)
        return connection.christoffel(G, dG)


def check_along(model: Model, v: np.ndarray, t: np.ndarray) -> str | None:
    """Why the frame is unusable along the curve ``v`` (shape (N, n)), or None if it is fine.

    A square F = [F_c F_f] must be finite and of full rank (:func:`full_rank_measure`);
    covectors alone (the projector form) must be finite and of full column rank
    (:func:`covector_rank_measure`).  Both measures are scale-free and 1 for
    orthonormal columns.
    """
    F = model.frame(v)[0]
    label = "F = [F_c F_f]" if F.shape[-1] == model.n else "F_c"
    bad = ~np.isfinite(F).all(axis=(-2, -1))
    if bad.any():
        i = int(np.argmax(bad))
        return f"{label} is not finite at t={t[i]:.4g} (x = {np.round(v[i], 6).tolist()})"
    rank = frame_rank_measure(model, F)
    if (rank < RANK_TOL).any():
        i = int(np.argmin(rank))
        return (f"{label} loses rank at t={t[i]:.4g} (x = {np.round(v[i], 6).tolist()}, "
                f"rank measure {rank[i]:.2g})")
    return None


def frame_rank_measure(model: Model, F: np.ndarray) -> np.ndarray:
    """The rank measure of a frame: :func:`full_rank_measure` of a square F, else
    :func:`covector_rank_measure` of its covectors (1 where there are none)."""
    if F.shape[-1] == model.n:
        return full_rank_measure(F)
    return covector_rank_measure(F[..., : model.m])


def full_rank_measure(F: np.ndarray) -> np.ndarray:
    """min(|det F| / prod |columns|, smallest / largest column norm), shape (...).

    The first is blind to a column shrinking to nothing (it normalises each
    column); the second catches that.  Both are 1 for orthonormal columns.
    """
    with np.errstate(over="ignore", invalid="ignore"):  # columns of 1e300: inf, rank lost
        norms = np.linalg.norm(F, axis=-2)
        return np.minimum(connection.rank_measure(F, norms),
                          norms.min(axis=-1) / np.maximum(norms.max(axis=-1), 1e-300))


def covector_rank_measure(A: np.ndarray) -> np.ndarray:
    """The smallest singular value of A (shape (..., n, m)) with its columns scaled to unit
    length, over the largest: 0 where the covectors are dependent; 1 where none."""
    if A.shape[-1] == 0:
        return np.ones(A.shape[:-2])
    norms = np.linalg.norm(A, axis=-2, keepdims=True)
    sv = np.linalg.svd(A / np.maximum(norms, 1e-300), compute_uv=False)
    return np.minimum(sv[..., -1] / np.maximum(sv[..., 0], 1e-300),
                      norms.min(axis=(-2, -1)) / np.maximum(norms.max(axis=(-2, -1)), 1e-300))


def verify(compiled: CompiledProblem, problem: Problem, points: int | None = None) -> None:
    """Checks of meaning on the sketch, on ``points`` grid points (default: the file's):
    F finite and of full rank, F_f^T F_c = 0, the domain guards of every expression.

    Raises
    ------
    GeometryError
        Naming the field (``vector_fields`` or ``constraints``) and the t where
        the check fails.
    """
    t = np.linspace(0.0, 1.0, points or problem.solver.points)
    v = compiled.sketch(t)
    where = "vector_fields" if compiled.fields_given else "constraints"

    def fail(message: str, field_path: str = where) -> GeometryError:
        return GeometryError(message, source=problem.source, field=field_path,
                             line=problem.line_of(field_path))

    if not np.isfinite(v).all():
        i = int(np.argmax(~np.isfinite(v).all(axis=1)))
        raise fail(f"the sketch is not finite at t={t[i]:.4g}", "sketch")
    if compiled.guards:
        dense = np.linspace(0.0, 1.0, GUARD_REFINE * (len(t) - 1) + 1)
        g = compiled.functions["guards"](compiled.sketch(dense))
        for j, (path, kind, what) in enumerate(compiled.guards):
            bad = guard_violated(kind, g[:, j])
            if bad.any():
                i = int(np.argmax(bad))
                raise fail(f"{what} on the sketch at t={dense[i]:.4g} "
                           f"(x = {np.round(compiled.sketch(dense[i:i + 1])[0], 6).tolist()}); "
                           "change the sketch or the expression", path)
    why = check_along(compiled, v, t)
    if why:
        raise fail(f"on the sketch: {why}; choose other fields or another sketch")
    if compiled.has_drift:  # F_c spans directions beside F_d's (a complement): F invertible
        return
    F = compiled.F(v)
    Fc, Ff = F[..., : compiled.m], F[..., compiled.m :]
    cross = np.abs(np.swapaxes(Ff, -1, -2) @ Fc)
    scale = np.linalg.norm(Ff, axis=-2)[..., :, None] * np.linalg.norm(Fc, axis=-2)[..., None, :]
    rel = cross / np.maximum(scale, 1e-300)
    if rel.size and rel.max() > ORTHO_TOL:
        i, a, _ = np.unravel_index(np.argmax(rel), rel.shape)
        name = compiled.field_names[a]
        field_path = f"vector_fields.{name}" if compiled.fields_given else "constraints"
        raise fail(
            f"field `{name}` is not admissible: |f^T F_c| / (|f||F_c|) = {rel.max():.2g} at "
            f"t={t[i]:.4g}; every field must be orthogonal to every constraint covector", field_path
        )


#: Where :func:`_full_rank_on_sketch` looks (fractions of the horizon).
RANK_SAMPLES = (0.0, 0.25, 0.5, 0.75, 1.0)


def _full_rank_on_sketch(x: tuple, sketch: tuple, target: int, fields: list) -> bool:
    """Whether ``fields`` (sympy columns) reach rank ``target`` at the sketch's points
    RANK_SAMPLES: deeper brackets are then not compiled (a fully actuated pendulum needs
    none, and each costs seconds of sympy); the check along the whole sketch is
    :func:`controllability.controllability`'s."""
    import sympy as sp

    from motionsketch_cli.controllability import RANK_TOL

    t = sp.Symbol("t", real=True)
    columns = sp.lambdify(x, sp.Matrix.hstack(*fields), "numpy")
    for s in RANK_SAMPLES:
        point = [float(sp.sympify(e).subs(t, s)) for e in sketch]
        with np.errstate(all="ignore"):
            B = np.asarray(columns(*point), dtype=float)
        norms = np.linalg.norm(B, axis=0)
        B = B[:, norms > 0] / norms[norms > 0]
        if not np.isfinite(B).all() or B.shape[1] < target:
            return False
        sv = np.linalg.svd(B, compute_uv=False)
        if (sv > RANK_TOL * sv[0]).sum() < target:
            return False
    return True


def compile_problem(
    problem: Problem, *, check: bool = True, geometry: Geometry | None = None,
    lie_depth: int = LIE_DEPTH, points: int | None = None,
) -> CompiledProblem:
    """Build the geometry of ``problem`` and generate its numpy code (eq. 2, 7-10).

    With ``check`` the result is verified on the sketch (:func:`verify`).
    ``geometry`` may be passed if it was built already; ``lie_depth`` is the
    deepest Lie bracket compiled for the controllability check.  A pure
    function: :func:`cache.compile_cached` wraps it with the compile cache.
    """
    if problem.robot is not None:  # the geometry comes from Pinocchio, not from sympy
        from motionsketch_cli.backends.pinocchio.kinematic import robot_model

        model = robot_model(problem)
        if check:
            verify(model, problem, points)
        return model
    from motionsketch_cli.backends.symbolic.codegen import generate_source
    from motionsketch_cli.backends.symbolic.geometry import (
        build_geometry,
        domain_guards,
        lie_brackets,
    )

    begin = time.perf_counter()
    try:
        geometry = build_geometry(problem) if geometry is None else geometry
        # with F of full rank the fields alone span p directions; where the holonomic
        # constraints leave no more (p = n - n_q, the arms), no bracket can add one
        needed = problem.n - len(problem.holonomic) > geometry.Ff.shape[1]
        generators, labels = geometry.Ff, geometry.field_names
        depth = lie_depth if needed else 0
        if geometry.f0 is not None:  # the accessibility algebra: f0 joins the generators
            generators, labels = geometry.f0.row_join(geometry.Ff), ("f0", *labels)
            depth = min(depth, DRIFT_LIE_DEPTH)
        enough = None
        if geometry.f0 is not None:
            enough = functools.partial(_full_rank_on_sketch, geometry.x, problem.sketch,
                                       problem.n - len(problem.holonomic))
        brackets = lie_brackets(generators, labels, geometry.x, depth,
                                simplify=geometry.f0 is None, enough=enough)
        guards = domain_guards(problem)
        source = generate_source(geometry, problem.sketch, [f for _, _, f in brackets],
                                 [g for _, _, g, _ in guards])
        functions = load_source(source)
    except ProblemError:
        raise
    except (RecursionError, MemoryError):  # Python's compiler on the generated code
        where = "vector_fields" if problem.vector_fields else "constraints"
        raise GeometryError(
            "the expressions are too large: their metric's generated code is beyond what "
            "Python can compile; write them more simply", source=problem.source, field=where,
            line=problem.line_of(where)) from None
    except Exception as exc:  # noqa: BLE001 -- sympy's limits on unusual expressions
        where = "vector_fields" if problem.vector_fields else "constraints"
        raise GeometryError(
            f"sympy cannot derive the geometry of these expressions ({type(exc).__name__}: "
            f"{shorten(exc)}); write them more simply", source=problem.source, field=where,
            line=problem.line_of(where)) from None
    compiled = CompiledProblem(
        name=problem.name, state_names=problem.state_names,
        field_names=geometry.field_names, n=problem.n, m=geometry.Fc.shape[1],
        p=geometry.Ff.shape[1], n_holonomic=len(problem.holonomic), form=problem.form,
        start=problem.start, goal=problem.goal, source=source,
        functions=functions, obstacles=problem.obstacles,
        has_barrier=geometry.beta is not None,
        bracket_labels=tuple(label for label, _, _ in brackets),
        bracket_depths=tuple(d for _, d, _ in brackets), lie_depth=depth,
        guards=tuple((path, kind, what) for path, kind, _, what in guards),
        fields_given=geometry.Ff_given, has_drift=geometry.f0 is not None,
        horizon=problem.horizon,
    )
    if check:
        verify(compiled, problem, points)
    return replace(compiled, compile_time_s=time.perf_counter() - begin)
