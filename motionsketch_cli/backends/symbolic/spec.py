"""The sections the symbolic backend owns: ``constraints``, ``vector_fields``, ``drift`` and
``mechanics``, parsed into a :class:`SymbolicSystem` of sympy expressions, and the whole
file into a :class:`spec.problem.Problem` (:func:`parse`).

The file format (a contract: keys are only ever added)::

    name: two_link_vertical          # optional, default: the file's stem
    description: free text           # optional
    state: [x, y, th1, th2]          # coordinate order
    parameters: {L1: 1, L2: 1}       # optional; numbers or expressions of earlier ones
    constraints:                     # optional
      holonomic: [q_1(x), ...]       # q(x) = 0; gradients are columns of F_c
      nonholonomic: [[w_1..w_n], ...]  # covectors w(x) with w(x) . xdot = 0
    vector_fields: {name: [f_1..f_n]}  # optional admissible fields f_i (eq. 1)
    drift: {x: expr, ...}            # optional f0(x): xdot = f0 + F_d u (the affine GHF);
                                     # the vector_fields are then the actuated F_d
    horizon: 1                       # optional final time T: t runs over [0, T]
    mechanics: {kinetic: .., potential: .., actuated: [..]}  # optional, :mod:`mechanics`
    metric: {k: 300, form: seed,     # seed: G = F D F^T (eq. 8); energy: G = F^-T D F^-1
             barrier: {c: 1, p: 2}}  # obstacle barrier G_b = (1 + sum_j c / g_j^p) G
    start: {x: ..., ...}             # or a list in state order
    goal:  {x: ..., ...}
    sketch: {y: expr in t, ...,      # optional; missing coordinates: straight line
             perturb: 0.05}          # optional: + EPS sin((i+1) pi t) on coordinate i
    obstacles:                       # optional
      - {type: circle, coords: [x, y], center: [0, 0.5], radius: 0.2, margin: 0.05}
      - {type: box, coords: [x, y], lower: [1, 1], upper: [2, 3]}
    solver: {points: 250, s_max: 4, snapshots: 41, rtol: 1e-6, atol: 1e-9}
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.backends.symbolic.mechanics import Mechanics
from motionsketch_cli.errors import shorten
from motionsketch_cli.lazy import library
from motionsketch_cli.spec import sections
from motionsketch_cli.spec.problem import DRIFT_FORM, METRIC_FORMS, Problem
from motionsketch_cli.spec.sections import (
    CONSTRAINT_TOL,
    METRIC_KEYS,
    NAME_MAX,
    VELOCITY_SUFFIX,
    constant,
    parse_expression,
    velocity_names,
)
from motionsketch_cli.spec.solver import defaults, parse_solver
from motionsketch_cli.spec.timing import parse_timing
from motionsketch_cli.spec.yaml import Fields

if TYPE_CHECKING:
    import sympy as sp
else:
    sp = library("sympy")

#: The top-level keys of a symbolic problem file.
TOP_KEYS = (
    "name", "description", "state", "parameters", "constraints", "vector_fields",
    "metric", "start", "goal", "sketch", "solver", "obstacles", "scene", "drift", "horizon",
    "mechanics", "timing",
)  # fmt: skip
#: The sections only this backend reads (the registry picks a backend by them).
SECTIONS = ("constraints", "vector_fields", "drift", "mechanics")
CONSTRAINT_KEYS = ("holonomic", "nonholonomic")


@dataclass(frozen=True)
class SymbolicSystem:
    """The symbolic backend's sections, as sympy expressions in the state symbols (the
    parameters substituted).

    Attributes
    ----------
    state : tuple of sympy.Symbol
    parameters : mapping of str to sympy.Expr
    holonomic : tuple of sympy.Expr
        The q_j(x) with q(x) = 0 on admissible motions.
    nonholonomic : tuple of tuple of sympy.Expr
        Covectors w(x), each of length n, with w(x) . xdot = 0.
    vector_fields : tuple of (str, tuple of sympy.Expr)
        Named admissible fields f_i(x) (eq. 1), each of length n.
    drift : tuple of sympy.Expr
        f0(x) of xdot = f0(x) + F_d(x) u (length n), or () for a driftless system.
    mechanics : Mechanics or None
        A Lagrangian mechanical system (then the drift and the fields are derived from it).
    """

    state: tuple[sp.Symbol, ...]
    parameters: Mapping[str, sp.Expr] = field(default_factory=dict)
    holonomic: tuple[sp.Expr, ...] = ()
    nonholonomic: tuple[tuple[sp.Expr, ...], ...] = ()
    vector_fields: tuple[tuple[str, tuple[sp.Expr, ...]], ...] = ()
    drift: tuple[sp.Expr, ...] = ()
    mechanics: Mechanics | None = None


def parse(fields: Fields, text: str, source: str) -> Problem:
    """Validate a symbolic problem file (see the module docstring): the problem's numbers,
    its :class:`SymbolicSystem` as ``Problem.system``."""
    data, lines = fields.data, fields.lines
    fields.mapping(data, "", TOP_KEYS)

    state = sections.state_symbols(fields)
    params = sections.parameter_values(fields, state)
    names = {**params, **{s.name: s for s in state}}
    n = len(state)

    name, description = sections.name_and_description(fields, source)

    constraints = fields.mapping(data.get("constraints"), "constraints", CONSTRAINT_KEYS)
    raw_q = constraints.get("holonomic") or []
    if not isinstance(raw_q, list):
        raise fields.error("constraints.holonomic", "expected a list of expressions q(x)")
    holonomic = tuple(
        parse_expression(q, names, fields, f"constraints.holonomic[{i}]")
        for i, q in enumerate(raw_q)
    )
    raw_w = constraints.get("nonholonomic") or []
    if not isinstance(raw_w, list):
        raise fields.error("constraints.nonholonomic", "expected a list of covectors")
    nonholonomic = tuple(
        vector(w, n, names, fields, f"constraints.nonholonomic[{i}]", "a covector w(x)")
        for i, w in enumerate(raw_w)
    )
    raw_f = fields.mapping(data.get("vector_fields"), "vector_fields", None)
    for key in raw_f:
        if not key.isprintable() or not 0 < len(key) <= NAME_MAX:
            raise fields.error(f"vector_fields.{key}", f"`{shorten(key)}` cannot name a control:"
                               f" use up to {NAME_MAX} printable characters")
    vector_fields = tuple(
        (key, vector(f, n, names, fields, f"vector_fields.{key}", "a vector field f(x)"))
        for key, f in raw_f.items()
    )

    horizon = fields.number(data.get("horizon", 1.0), "horizon", positive=True)
    mechanics = None
    if "mechanics" in data:
        if vector_fields or holonomic or nonholonomic or "drift" in data:
            raise fields.error("mechanics", "a mechanical system derives its drift and its "
                               "fields from `mechanics`: give no `drift`, `vector_fields` or "
                               "`constraints` beside it")
        mechanics = parse_mechanics(fields, state, names)
    f0 = drift(fields, state, names)
    if f0 and not vector_fields:
        raise fields.error("drift", "a system with drift needs its actuated fields: give "
                           "`vector_fields` (xdot = f0(x) + F_d(x) u)")
    if f0 and (holonomic or nonholonomic):
        raise fields.error("constraints", "a system with drift takes its inadmissible "
                           "directions from the complement of its `vector_fields`; "
                           "`constraints` beside `drift` are not supported")

    metric = fields.mapping(data.get("metric"), "metric", METRIC_KEYS)
    k = sections.metric_k(fields, metric)
    # without fields the metric needs no admissible basis: the projector form (issue 9);
    # a file that names its form, or gives fields, keeps today's seed form by default; the
    # affine GHF's action k |a_c|^2 + |u|^2 is the energy form's (issue 12)
    drifting = bool(f0) or mechanics is not None
    default_form = "energy" if drifting else "seed" if vector_fields else "projector"
    form = fields.choice(metric.get("form", default_form), "metric.form", METRIC_FORMS)
    if drifting and form != "energy":
        raise fields.error("metric.form", DRIFT_FORM)

    start = sections.point(fields, "start", state, params)
    goal = sections.point(fields, "goal", state, params)
    for key, point in (("start", start), ("goal", goal)):
        subs = dict(zip(state, map(sp.Float, point), strict=True))
        for i, q in enumerate(holonomic):
            value = constant(q.xreplace(subs), fields, f"constraints.holonomic[{i}]")
            if not abs(value) <= CONSTRAINT_TOL:
                raise fields.error(
                    key, f"violates `constraints.holonomic[{i}]` ({shorten(q)} = 0): it is "
                    f"{value:.3g} "
                    f"there (tolerance {CONSTRAINT_TOL:g}); move `{key}` onto the constraint"
                )
    default_sketch = None
    if mechanics is not None:
        default_sketch = sections.consistent_sketch(start, goal, mechanics.n_q, horizon)
    expressions = sections.sketch_expressions(fields, state, params, start, goal, horizon,
                                              default_sketch)
    barrier = sections.barrier_parameters(fields, metric)
    state_names = tuple(s.name for s in state)
    obstacles, places = sections.located_obstacles(fields, state_names, params)
    sections.check_ends_clear(fields, obstacles, start, goal, places)
    # F_c the holonomic gradients alone: given, and no non-holonomic covector beside them
    solver = parse_solver(fields, defaults(
        drifting=drifting, holonomic_projector=form == "projector" and bool(holonomic)
        and not nonholonomic, obstacles=bool(obstacles)))
    sketch = sections.sketch(fields, state_names, expressions, solver.points)
    sections.check_sketch_clear(fields, obstacles, sketch, solver.points, places)
    system = SymbolicSystem(state=state, parameters=params, holonomic=holonomic,
                            nonholonomic=nonholonomic, vector_fields=vector_fields,
                            drift=f0, mechanics=mechanics)
    return Problem(
        name=name, description=description, state_names=state_names, k=k, form=form,
        start=start, goal=goal, solver=solver, sketch=sketch, obstacles=obstacles,
        barrier=barrier, horizon=horizon, drifting=drifting, backend="symbolic",
        system=system, source=source, text=text, lines=lines,
        timing=parse_timing(fields, state_names, None, drifting),
    )


def vector(
    raw: Any, n: int, names: Mapping[str, Any], fields: Fields, path: str, what: str
) -> tuple[sp.Expr, ...]:
    """A list of ``n`` expressions (a covector, a field)."""
    if not isinstance(raw, list):
        raise fields.error(path, f"expected a list of {n} expressions ({what}), got "
                           f"`{shorten(raw)}`")
    if len(raw) != n:
        raise fields.error(path, f"expected {n} entries (one per state), got {len(raw)}")
    return tuple(parse_expression(e, names, fields, f"{path}[{i}]") for i, e in enumerate(raw))


def drift(fields: Fields, state: tuple[sp.Symbol, ...], names: Mapping[str, Any]
          ) -> tuple[sp.Expr, ...]:
    """``drift:`` f0 as a map state -> expression (missing entries 0), or () without it."""
    raw = fields.data.get("drift")
    if raw is None:
        return ()
    state_names = [s.name for s in state]
    raw = fields.mapping(raw, "drift", None)
    for key in raw:
        if key not in state_names:
            raise fields.error(f"drift.{key}", f"`{shorten(key)}` is not a state; state is "
                               f"{state_names}")
    return tuple(parse_expression(raw[name], names, fields, f"drift.{name}") if name in raw
                 else sp.Integer(0) for name in state_names)


MECHANICS_KEYS = ("kinetic", "mass_matrix", "potential", "actuated", "input_matrix")
#: Most coordinates of a mechanical system written as expressions (its M^-1 is derived
#: symbolically); a larger robot enters as a URDF with ``dynamics: true``.
MAX_COORDINATES = 6
#: Random points at which the mass matrix's symmetry and the kinetic energy's form are
#: checked (numerically: a symbolic simplify of hostile expressions could take forever).
CHECK_POINTS = 3


def parse_mechanics(fields: Fields, state: tuple[sp.Symbol, ...],
                    names: dict[str, Any]) -> Mechanics:
    """The ``mechanics:`` block (:mod:`backends.symbolic.mechanics`), checked."""
    raw = fields.mapping(fields.data.get("mechanics"), "mechanics", MECHANICS_KEYS)
    n = len(state)
    state_names = [s.name for s in state]
    if n % 2:
        raise fields.error("state", f"a mechanical system's state is (q, q_dot): an even "
                           f"number of entries, got {n}")
    nq = n // 2
    if nq > MAX_COORDINATES:
        raise fields.error("state", f"{nq} coordinates; a mechanical system written as "
                           f"expressions has at most {MAX_COORDINATES} (a larger robot: its "
                           "URDF with `robot: {dynamics: true}`)")
    v = state[nq:]
    expected = velocity_names(state_names[:nq])
    if state_names[nq:] != expected:
        raise fields.error("state", f"with `mechanics` the state lists the coordinates, then "
                           f"their velocities named `<coordinate>{VELOCITY_SUFFIX}`: expected "
                           f"{state_names[:nq] + expected}")
    if ("kinetic" in raw) == ("mass_matrix" in raw):
        raise fields.error("mechanics", "give exactly one of `kinetic` (an expression in q and "
                           "q_dot) and `mass_matrix` (a list of rows in q)")
    if "kinetic" in raw:
        K = parse_expression(raw["kinetic"], names, fields, "mechanics.kinetic")
        mass = [[sp.diff(K, v[i], v[j]) for j in range(nq)] for i in range(nq)]
        rest = K - sum(mass[i][j] * v[i] * v[j] for i in range(nq) for j in range(nq)) / 2
        if any(e.has(*v) for row in mass for e in row) or not _vanishes(rest, state):
            raise fields.error("mechanics.kinetic", "the kinetic energy must be a quadratic "
                               "form 1/2 q_dot^T M(q) q_dot in the velocities")
    else:
        rows = raw["mass_matrix"]
        if not isinstance(rows, list) or len(rows) != nq:
            raise fields.error("mechanics.mass_matrix", f"expected {nq} rows of {nq} "
                               "expressions in the coordinates")
        mass = []
        for i, row in enumerate(rows):
            path = f"mechanics.mass_matrix[{i}]"
            if not isinstance(row, list) or len(row) != nq:
                raise fields.error(path, f"expected a row of {nq} expressions")
            mass.append([parse_expression(e, names, fields, f"{path}[{j}]")
                         for j, e in enumerate(row)])
        if not all(_vanishes(mass[i][j] - mass[j][i], state) for i in range(nq)
                   for j in range(i)):
            raise fields.error("mechanics.mass_matrix", "the mass matrix must be symmetric")
        if any(e.has(*v) for row in mass for e in row):
            raise fields.error("mechanics.mass_matrix", "the mass matrix depends on the "
                               "coordinates only, not on their velocities")
    V = parse_expression(raw.get("potential", 0), names, fields, "mechanics.potential")
    if V.has(*v):
        raise fields.error("mechanics.potential", "the potential depends on the coordinates "
                           "only, not on their velocities")
    coords = state_names[:nq]
    if ("actuated" in raw) == ("input_matrix" in raw):
        raise fields.error("mechanics", "give exactly one of `actuated` (the coordinates with "
                           "an input) and `input_matrix` (n_q rows of p numbers)")
    if "actuated" in raw:
        act = raw["actuated"]
        if not isinstance(act, list) or not act:
            raise fields.error("mechanics.actuated", f"expected a list of coordinates out of "
                               f"{coords}")
        for i, c in enumerate(act):
            if c not in coords or c in act[:i]:
                raise fields.error(f"mechanics.actuated[{i}]", f"`{shorten(c)}` is not a "
                                   f"coordinate (once); coordinates are {coords}")
        B = np.eye(nq)[:, [coords.index(c) for c in act]]
        input_names = tuple(f"tau_{c}" for c in act)
    else:
        rows = raw["input_matrix"]
        if not isinstance(rows, list) or len(rows) != nq or not all(
                isinstance(r, list) and r and len(r) == len(rows[0]) for r in rows):
            raise fields.error("mechanics.input_matrix", f"expected {nq} rows of p numbers")
        B = np.array([[constant(parse_expression(e, names, fields,
                                                  f"mechanics.input_matrix[{i}][{j}]"),
                                 fields, f"mechanics.input_matrix[{i}][{j}]")
                       for j, e in enumerate(r)] for i, r in enumerate(rows)])
        if B.shape[1] > nq or np.linalg.matrix_rank(B) < B.shape[1]:
            raise fields.error("mechanics.input_matrix", "the input matrix needs independent "
                               f"columns, at most {nq}")
        input_names = tuple(f"u{j + 1}" for j in range(B.shape[1]))
    # M must be positive definite: checked along the sketch with F's rank (M^-1 in F_d)
    return Mechanics(n_q=nq, mass=tuple(tuple(r) for r in mass), potential=V,
                     input_matrix=B, input_names=input_names)


def _vanishes(expr: sp.Expr, state: tuple[sp.Symbol, ...]) -> bool:
    """Whether ``expr`` is zero, judged at CHECK_POINTS random states (bounded time, unlike
    a symbolic simplify; an identity that fails at random points is no identity)."""

    if expr == 0:
        return True
    rng = np.random.default_rng(0)
    for _ in range(CHECK_POINTS):
        point = {s: sp.Float(float(value)) for s, value in zip(state, rng.uniform(-1.3, 1.3,
                                                                             len(state)),
                                                           strict=True)}
        try:
            value = complex(expr.xreplace(point).evalf(15))
        except (TypeError, ValueError, ZeroDivisionError, OverflowError):
            return False
        if not abs(value) <= 1e-9:
            return False
    return True
