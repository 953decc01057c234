"""The symbolic backend's model: numpy code generated from sympy, as a :class:`Model`.

:class:`GeneratedModel` holds a generated module's functions (:mod:`codegen`) and evaluates
the frame, the metric's jet and the brackets at any batch of points (k is an argument).
Executing generated code needs numpy only: a model loaded from the compile cache
(:mod:`io.cache`) never imports sympy.  It holds no problem numbers (no start, goal or
sketch): one model serves every problem of the same geometry.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from motionsketch_cli.model import connection
from motionsketch_cli.model.base import Model
from motionsketch_cli.model.projector import covector_metric
from motionsketch_cli.native import replay, terms
from motionsketch_cli.native.replay import NativeReplay, velocity_replay

if TYPE_CHECKING:
    from motionsketch_cli.spec.settings import NativeOptions

#: The functions of a generated module.
FUNCTIONS = ("F", "jet1", "jet2", "q", "barrier", "brackets", "guards",
             "metric0", "metric1", "metric2", "active", "metric_form", "covectors0",
             "covectors1", "covectors2", "drift0", "drift1", "drift2", "drift_active",
             "native_metric", "native_covectors", "mass", "velocity", "native_velocity")
#: Default depth of the Lie brackets of the controllability check (eq. 2).
LIE_DEPTH = 3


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
#: The facts of a generated model besides its code (what the compile cache keeps).
FACTS = ("state_names", "field_names", "n", "m", "p", "n_holonomic", "form", "has_barrier",
         "bracket_labels", "bracket_depths", "lie_depth", "guards", "fields_given",
         "has_drift")


@dataclass(frozen=True)
class GeneratedModel(Model):
    """A geometry as numpy code generated from sympy (see the module docstring).

    Attributes
    ----------
    n, m, p : int
        States, inadmissible covectors (columns of F_c), admissible fields (columns
        of F_f; 0 in the projector form without ``vector_fields``).
    form : str
        ``seed`` (G = F D F^T, eq. 8), ``energy`` (G = F^-T D F^-1) or ``projector``
        (G = k Q + P, :mod:`model.projector`).
    source : str
        The generated numpy module.
    native : NativeOptions or None
        Whether and where its C tables may be built (:meth:`native_terms`); None: never.
    compile_time_s : float
        Wall time of the build (geometry, code generation) or of the cache's load.
    fields_given : bool
        Whether F_f came from the problem's ``vector_fields`` (else derived or none).
    cached : bool
        Whether the generated code came from the compile cache.
    """

    #: Exact derivatives of the frame and the metric: up to the second.
    max_order: ClassVar[int] = 2

    state_names: tuple[str, ...]
    field_names: tuple[str, ...]
    n: int
    m: int
    p: int
    n_holonomic: int
    form: str
    source: str
    functions: dict[str, Callable] = field(repr=False, compare=False)
    native: NativeOptions | None = field(default=None, compare=False)
    compile_time_s: float = 0.0
    has_barrier: bool = False
    bracket_labels: tuple[str, ...] = ()
    bracket_depths: tuple[int, ...] = ()
    lie_depth: int = LIE_DEPTH
    guards: tuple[tuple[str, str, str], ...] = ()
    fields_given: bool = False
    cached: bool = False
    has_drift: bool = False

    def __post_init__(self) -> None:
        # a mechanical system's M(q) where its code has one (the capability's default: None)
        object.__setattr__(self, "mass", self.functions.get("mass"))

    # ---- the Model contract (x: shape (..., n)) ---------------------------------------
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
            return covector_metric(self, x, k, order)
        if "metric0" in fn and fn["metric_form"]() == self.form and not (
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
            return super().drift(x, order)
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

    def guard_values(self, x: np.ndarray) -> np.ndarray:
        """The domain guards' expressions at x, shape (..., len(guards))."""
        return self.functions["guards"](x)

    def F(self, x: np.ndarray) -> np.ndarray:
        """F = [F_c F_f], shape (..., n, m + p) (eq. 7)."""
        return self.functions["F"](x)

    def facts(self) -> dict[str, Any]:
        """:data:`FACTS` by name (the compile cache's entry beside the source)."""
        return {name: getattr(self, name) for name in FACTS}

    # ---- native code ---------------------------------------------------------------
    def _table(self, name: str) -> tuple | None:
        """The generated C table ``name`` (``native_metric``, ``native_covectors``): (table,
        size, gathers, active), or None where native code is off or the model has none (a
        system with drift keeps the numpy path)."""
        options = self.native
        if options is None or not options.enabled or self.has_drift or \
                name not in self.functions:
            return None
        table, nu, *gathers = self.functions[name]()
        return table, nu, gathers, np.asarray(self.functions["active"](), dtype=np.int64)

    def _terms_table(self) -> tuple[tuple, tuple[str, ...]] | None:
        """The table the native terms are built from, and its driver: the covectors' for the
        projector form (with covectors), else the metric's where its table is of the
        model's form; None where there is none (:meth:`_table`)."""
        if self.form == "projector":
            found = self._table("native_covectors") if self.m else None
            return None if found is None else (found, terms.PROJECTOR)
        found = self._table("native_metric")
        if found is None or self.functions["metric_form"]() != self.form:
            return None
        return found, terms.METRIC

    def native_terms(self) -> terms.NativeTerms | None:
        """The generated metric's terms in C (:func:`native.terms.metric_terms`), or None: a
        projector form, a metric the table is not of, native code off, no library."""
        found = self._terms_table() if self.form != "projector" else None
        if found is None:
            return None
        table, nu, gathers, active = found[0]
        return terms.metric_terms(table, nu, gathers, active, self.n, self.native.folder)

    def prepare_native(self) -> None:
        """The C compiler started, in the background, on the libraries of
        :meth:`native_terms` or :meth:`native_projector` and of :meth:`native_replay`
        (:func:`native.terms.build_table_in_background`): two builds of 0.1-0.3 s each on a
        first solve, beside its imports and set-up; where they are built already, their
        check."""
        options = self.native
        if options is None or not options.enabled:
            return
        found = self._terms_table()
        if found is not None:
            terms.build_table_in_background(found[0][0], found[1], options.folder)
        if "native_velocity" in self.functions:
            terms.build_table_in_background(self.functions["native_velocity"]()[0],
                                            replay.DRIVER, options.folder)

    @functools.cached_property
    def _native_replay(self) -> NativeReplay | None:
        options = self.native
        if options is None or not options.enabled or "native_velocity" not in self.functions:
            return None
        table, nu, gf, gB = self.functions["native_velocity"]()
        return velocity_replay(table, nu, gf, gB, self.n, self.p, options.folder)

    def native_replay(self) -> NativeReplay | None:
        """The system's velocity and the replay of its controls in C, built once
        (:func:`native.replay.velocity_replay`), or None: no fields, native code off, no
        library."""
        return self._native_replay

    def native_projector(self) -> terms.NativeProjector | None:
        """The projector form's terms in C from the covectors' table
        (:func:`native.terms.projector_terms`), or None."""
        found = self._terms_table() if self.form == "projector" else None
        if found is None:
            return None
        table, nu, gathers, active = found[0]
        return terms.projector_terms(table, nu, gathers, active, self.n, self.m,
                                     self.native.folder)


#: The name of :class:`GeneratedModel` before the families of issue 29 (kept for one release).
CompiledProblem = GeneratedModel
