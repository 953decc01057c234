"""YAML problem file -> validated, immutable :class:`Problem`.

This is the only module that reads YAML.  Every field is checked here, once,
with the YAML line in the error where the parser gives it; later stages trust
the :class:`Problem` they are handed.

The file format (a contract: keys are only ever added)::

    name: two_link_vertical          # optional, default: the file's stem
    description: free text           # optional
    state: [x, y, th1, th2]          # coordinate order
    parameters: {L1: 1, L2: 1}       # optional; numbers or expressions of earlier ones
    constraints:                     # optional
      holonomic: [q_1(x), ...]       # q(x) = 0; gradients are columns of F_c
      nonholonomic: [[w_1..w_n], ...]  # covectors w(x) with w(x) . xdot = 0
    vector_fields: {name: [f_1..f_n]}  # optional admissible fields f_i (eq. 1)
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

import keyword
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from .errors import ProblemFileError, ProblemValueError
from .obstacles import Obstacle, first_entry

if TYPE_CHECKING:
    import sympy as sp

#: Names an expression may use besides the states, the parameters and ``t``, with the
#: sympy object each stands for (looked up when parsing, so that importing this module
#: does not import sympy).
FUNCTIONS: dict[str, str] = {
    "sin": "sin", "cos": "cos", "tan": "tan", "cot": "cot",
    "asin": "asin", "acos": "acos", "atan": "atan", "atan2": "atan2",
    "sinh": "sinh", "cosh": "cosh", "tanh": "tanh",
    "exp": "exp", "log": "log", "sqrt": "sqrt", "abs": "Abs", "Abs": "Abs",
    "sign": "sign", "pi": "pi", "E": "E",
}  # fmt: skip

TOP_KEYS = (
    "name", "description", "state", "parameters", "constraints", "vector_fields",
    "metric", "start", "goal", "sketch", "solver", "obstacles",
)  # fmt: skip
CONSTRAINT_KEYS = ("holonomic", "nonholonomic")
METRIC_KEYS = ("k", "form", "barrier")
BARRIER_KEYS = ("c", "p")
OBSTACLE_KEYS = {
    "circle": ("type", "coords", "center", "radius", "margin"),
    "sphere": ("type", "coords", "center", "radius", "margin"),
    "box": ("type", "coords", "lower", "upper", "margin"),
}
#: Default strength c and power p of the obstacle barrier b = c / g^p.
BARRIER_C, BARRIER_P = 1.0, 2.0
#: Reserved keys of the `sketch` block (not state names).
SKETCH_KEYS = ("perturb",)
METRIC_FORMS = ("seed", "energy")
METHODS = ("flow", "steady", "auto")

#: Largest |q(x)| accepted at the start and the goal.
CONSTRAINT_TOL = 1e-9


@dataclass(frozen=True)
class SolverSettings:
    """How to discretise and integrate the flow (the ``solver:`` block).

    ``points`` grid points in t in [0, 1] (ends included), flow run to
    ``s_max``, ``snapshots`` curves stored at evenly spaced s, integrator
    tolerances ``rtol``/``atol`` and the time integrator ``integrator``.

    ``method``: ``flow`` (the GHF to s_max), ``steady`` (Newton on the s -> oo
    equation, warm-started by backward-Euler steps of the flow at k = min(k,
    ``warm_k``) to s = ``warm_s``, then continuation in k; :mod:`steady`) or
    ``auto`` (the flow, then a Newton polish at k).
    ``correct``: land the extracted controls exactly on the goal by Newton steps
    on the end-point map (:mod:`landing`), kept beside the pure-GHF ones.
    """

    points: int = 250
    s_max: float = 4.0
    snapshots: int = 41
    rtol: float = 1e-6
    atol: float = 1e-9
    integrator: str = "BDF"
    method: str = "flow"
    warm_s: float = 0.1
    warm_k: float = 30.0
    correct: bool = True
    max_steps: int = 20000

    def replace(self, **changes: Any) -> SolverSettings:
        """Return a copy with ``changes`` applied (``None`` values are ignored)."""
        values = {**self.__dict__, **{k: v for k, v in changes.items() if v is not None}}
        return SolverSettings(**values)


@dataclass(frozen=True)
class Problem:
    """A validated motion-planning problem.

    All expressions are sympy expressions in the state symbols only (the
    parameters are substituted); sketch expressions are in ``t`` only.  A
    problem restored from the compile cache (:mod:`cache`) has ``symbolic``
    False and no expressions: its compiled code stands in for them.

    Attributes
    ----------
    state_names : tuple of str, length n
    holonomic : tuple of sympy.Expr
        The q_j(x) with q(x) = 0 on admissible motions.
    nonholonomic : tuple of tuple of sympy.Expr
        Covectors w(x), each of length n, with w(x) . xdot = 0.
    vector_fields : tuple of (str, tuple of sympy.Expr)
        Named admissible fields f_i(x) (eq. 1), each of length n.
    k : float
        Penalty on inadmissible directions, D = diag(k..k, 1..1) (eq. 8).
    start, goal : ndarray, shape (n,)
    sketch : tuple of sympy.Expr, length n
        The initial curve v(t, 0), t in [0, 1], with any ``perturb`` applied.
    obstacles : tuple of Obstacle
    barrier : (float, float)
        (c, p) of the barrier b_j = c / g_j^p.
    """

    name: str
    description: str
    state_names: tuple[str, ...]
    k: float
    form: str
    start: np.ndarray
    goal: np.ndarray
    solver: SolverSettings
    parameters: Mapping[str, sp.Expr] = field(default_factory=dict)
    holonomic: tuple[sp.Expr, ...] = ()
    nonholonomic: tuple[tuple[sp.Expr, ...], ...] = ()
    vector_fields: tuple[tuple[str, tuple[sp.Expr, ...]], ...] = ()
    sketch: tuple[sp.Expr, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    barrier: tuple[float, float] = (BARRIER_C, BARRIER_P)
    source: str = "<string>"
    text: str = ""
    lines: Mapping[str, int] = field(default_factory=dict, repr=False)
    symbolic: bool = True

    @property
    def state(self) -> tuple[sp.Symbol, ...]:
        """The state symbols (real), in coordinate order."""
        import sympy as sp

        return tuple(sp.Symbol(name, real=True) for name in self.state_names)

    @property
    def n(self) -> int:
        return len(self.state_names)

    def line_of(self, field_path: str) -> int | None:
        """The YAML line of ``field_path`` (e.g. ``vector_fields.w1``), if known."""
        return self.lines.get(field_path)

    def sketch_at(self, t: np.ndarray) -> np.ndarray:
        """The sketch evaluated on ``t``, shape (len(t), n)."""
        import sympy as sp
        tt = sp.Symbol("t", real=True)
        t = np.asarray(t, dtype=float)
        cols = [np.broadcast_to(sp.lambdify(tt, e, "numpy")(t), t.shape) for e in self.sketch]
        return np.stack(cols, axis=-1).astype(float)


# --------------------------------------------------------------------------- YAML


def _node_lines(node: yaml.Node, path: str, lines: dict[str, int], source: str) -> None:
    """Record the 1-based line of every node, keyed by its dotted path.

    A mapping entry is located at its key (where a block value starts below it).
    """
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for key_node, value_node in node.value:
            key = str(key_node.value)
            sub = f"{path}.{key}" if path else key
            if key in seen:
                raise ProblemValueError(
                    f"duplicate key `{key}`; give each key once",
                    source=source, field=sub, line=key_node.start_mark.line + 1,
                )
            seen.add(key)
            lines[sub] = key_node.start_mark.line + 1
            _node_lines(value_node, sub, lines, source)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _node_lines(item, f"{path}[{i}]", lines, source)


def _read_yaml(text: str, source: str) -> tuple[dict, dict[str, int]]:
    try:
        data = yaml.safe_load(text)
        node = yaml.compose(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else None
        what = " ".join(str(p) for p in (exc.context, exc.problem) if p)
        raise ProblemFileError(
            f"not valid YAML: {what}", source=source, line=line
        ) from None
    except yaml.YAMLError as exc:
        raise ProblemFileError(f"not valid YAML: {exc}", source=source) from None
    if not isinstance(data, dict):
        raise ProblemFileError(
            "a problem file must be a YAML mapping with keys `state`, `start`, `goal`, ...",
            source=source, line=1,
        )
    lines: dict[str, int] = {}
    _node_lines(node, "", lines, source)
    return data, lines


# --------------------------------------------------------------------------- fields


class _Fields:
    """Typed access to the raw YAML data, raising located errors."""

    def __init__(self, data: dict, lines: dict[str, int], source: str) -> None:
        self.data = data
        self.lines = lines
        self.source = source

    def error(self, field_path: str, message: str) -> ProblemValueError:
        line = self.lines.get(field_path)
        parent = field_path
        while line is None and ("." in parent or "[" in parent):
            parent = parent[: max(parent.rfind("."), parent.rfind("["))]
            line = self.lines.get(parent)
        return ProblemValueError(message, source=self.source, field=field_path, line=line)

    def mapping(self, value: Any, path: str, allowed: tuple[str, ...] | None) -> dict:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise self.error(path, f"expected a mapping, got {type(value).__name__} `{value}`")
        if allowed is not None:
            for key in value:
                if key not in allowed:
                    raise self.error(
                        f"{path}.{key}" if path else str(key),
                        f"unknown key `{key}`; expected one of: {', '.join(allowed)}",
                    )
        return value

    def number(self, value: Any, path: str, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(path, f"expected a number, got `{value}`")
        if not np.isfinite(value) or (positive and value <= 0):
            raise self.error(path, f"expected a {'positive ' if positive else ''}finite number,"
                             f" got `{value}`")
        return float(value)

    def integer(self, value: Any, path: str, *, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.error(path, f"expected a whole number >= {minimum}, got `{value}`")
        return int(value)


def parse_expression(
    text: Any, names: Mapping[str, Any], fields: _Fields, path: str
) -> sp.Expr:
    """Parse one expression, allowing only ``names`` and :data:`FUNCTIONS`.

    Numbers from YAML are taken as they are; strings are parsed by sympy.
    Anything else (an unknown symbol, an unknown function, a list) is an error
    naming ``path``.
    """
    import sympy as sp
    from sympy.parsing.sympy_parser import parse_expr
    if isinstance(text, bool) or text is None or isinstance(text, (list, dict)):
        raise fields.error(path, f"expected an expression, got `{text}`")
    if isinstance(text, (int, float)):
        return sp.nsimplify(text) if isinstance(text, int) else sp.Float(text)
    text = str(text)
    if "__" in text or ";" in text or "lambda" in text.split():
        raise fields.error(path, f"`{text}` is not an arithmetic expression")
    local = {**{name: getattr(sp, attr) for name, attr in FUNCTIONS.items()}, **names}
    try:
        expr = parse_expr(text, local_dict=local, global_dict={"Integer": sp.Integer,
                                                               "Float": sp.Float,
                                                               "Rational": sp.Rational,
                                                               "Symbol": sp.Symbol,
                                                               "Function": sp.Function})
    except Exception as exc:  # sympy raises many kinds on malformed text
        raise fields.error(path, f"cannot parse `{text}`: {exc}") from None
    if not isinstance(expr, sp.Expr):
        raise fields.error(path, f"`{text}` is not a scalar expression")
    undefined = sorted(str(f.func) for f in expr.atoms(sp.core.function.AppliedUndef))
    if undefined:
        raise fields.error(
            path, f"unknown function `{undefined[0]}` in `{text}`; "
            f"known: {', '.join(sorted(k for k in FUNCTIONS if k not in ('pi', 'E')))}"
        )
    allowed = {s for s in names.values() if isinstance(s, sp.Symbol)}
    unknown = sorted(str(s) for s in expr.free_symbols if s not in allowed)
    if unknown:
        known = ", ".join(str(s) for s in names) or "none"
        raise fields.error(path, f"unknown symbol `{unknown[0]}` in `{text}`; known: {known}")
    return expr


def _state(fields: _Fields) -> tuple[sp.Symbol, ...]:
    import sympy as sp
    raw = fields.data.get("state")
    if raw is None:
        raise fields.error("state", "missing key `state`: list the state variables, "
                           "e.g. `state: [x, y, th1, th2]`")
    if not isinstance(raw, list) or not raw:
        raise fields.error("state", f"expected a non-empty list of names, got `{raw}`")
    names: list[str] = []
    for i, name in enumerate(raw):
        path = f"state[{i}]"
        if not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name):
            raise fields.error(path, f"`{name}` is not a valid variable name")
        if name in FUNCTIONS or name == "t" or name in SKETCH_KEYS:
            raise fields.error(path, f"`{name}` is reserved (a function, a constant or `t`)")
        if name in names:
            raise fields.error(path, f"`{name}` appears twice in `state`")
        names.append(name)
    return tuple(sp.Symbol(n, real=True) for n in names)


def _parameters(fields: _Fields, state: tuple[sp.Symbol, ...]) -> dict[str, sp.Expr]:
    raw = fields.mapping(fields.data.get("parameters"), "parameters", None)
    state_names = {s.name for s in state}
    values: dict[str, sp.Expr] = {}
    for name, value in raw.items():
        path = f"parameters.{name}"
        if not isinstance(name, str) or not name.isidentifier() or name in FUNCTIONS \
                or name == "t" or name in state_names:
            raise fields.error(path, f"`{name}` cannot name a parameter (reserved or a state)")
        expr = parse_expression(value, values, fields, path)
        if expr.free_symbols:
            raise fields.error(path, "a parameter must be a constant")
        values[name] = expr
    return values


def _vector(
    raw: Any, n: int, names: Mapping[str, Any], fields: _Fields, path: str, what: str
) -> tuple[sp.Expr, ...]:
    if not isinstance(raw, list):
        raise fields.error(path, f"expected a list of {n} expressions ({what}), got `{raw}`")
    if len(raw) != n:
        raise fields.error(path, f"expected {n} entries (one per state), got {len(raw)}")
    return tuple(parse_expression(e, names, fields, f"{path}[{i}]") for i, e in enumerate(raw))


def _point(
    fields: _Fields, key: str, state: tuple[sp.Symbol, ...], params: Mapping[str, sp.Expr]
) -> np.ndarray:
    raw = fields.data.get(key)
    if raw is None:
        raise fields.error(key, f"missing key `{key}`: give a value for every state")
    n = len(state)
    names = [s.name for s in state]
    if isinstance(raw, list):
        if len(raw) != n:
            raise fields.error(key, f"expected {n} values (state is {names}), got {len(raw)}")
        items = list(zip(names, raw, strict=True))
        paths = [f"{key}[{i}]" for i in range(n)]
    elif isinstance(raw, dict):
        extra = [k for k in raw if k not in names]
        if extra:
            raise fields.error(f"{key}.{extra[0]}", f"`{extra[0]}` is not a state; state is "
                               f"{names}")
        missing = [nm for nm in names if nm not in raw]
        if missing:
            raise fields.error(key, f"expected {n} values (state is {names}), "
                               f"missing `{missing[0]}`")
        items = [(nm, raw[nm]) for nm in names]
        paths = [f"{key}.{nm}" for nm in names]
    else:
        raise fields.error(key, f"expected a mapping from state names to values, got `{raw}`")
    out = np.empty(n)
    for i, ((_, value), path) in enumerate(zip(items, paths, strict=True)):
        expr = parse_expression(value, params, fields, path)
        if expr.free_symbols:
            raise fields.error(path, "expected a constant")
        out[i] = float(expr)
        if not np.isfinite(out[i]):
            raise fields.error(path, f"`{value}` is not finite")
    return out


def _sketch(
    fields: _Fields, state: tuple[sp.Symbol, ...], params: Mapping[str, sp.Expr],
    start: np.ndarray, goal: np.ndarray,
) -> tuple[sp.Expr, ...]:
    import sympy as sp
    names = [s.name for s in state]
    raw = fields.mapping(fields.data.get("sketch"), "sketch", tuple(names) + SKETCH_KEYS)
    t = sp.Symbol("t", real=True)
    eps = fields.number(raw["perturb"], "sketch.perturb") if "perturb" in raw else 0.0
    exprs = []
    for i, name in enumerate(names):
        if name not in raw:
            exprs.append(sp.Float(start[i]) + sp.Float(goal[i] - start[i]) * t)
            continue
        path = f"sketch.{name}"
        expr = parse_expression(raw[name], {**params, "t": t}, fields, path)
        for end, target in ((0, start[i]), (1, goal[i])):
            value = complex(expr.subs(t, end).evalf())
            if abs(value.imag) > 0 or abs(value.real - target) > CONSTRAINT_TOL * max(
                1.0, abs(target)
            ):
                which = "start" if end == 0 else "goal"
                raise fields.error(
                    path, f"the sketch must pass through the {which}: at t={end} it is "
                    f"{value.real:.12g}, `{which}.{name}` is {target:.12g}"
                )
        exprs.append(expr)
    if eps:
        # a smooth bend, zero at both ends, a different harmonic per coordinate so that no
        # symmetry of the straight line survives it
        exprs = [e + sp.Float(eps) * sp.sin((i + 1) * sp.pi * t) for i, e in enumerate(exprs)]
    return tuple(exprs)


def _numbers(fields: _Fields, raw: Any, path: str, size: int,
             params: Mapping[str, sp.Expr]) -> np.ndarray:
    if not isinstance(raw, list) or len(raw) != size:
        raise fields.error(path, f"expected a list of {size} numbers (one per coordinate), "
                           f"got `{raw}`")
    out = np.empty(size)
    for i, value in enumerate(raw):
        expr = parse_expression(value, params, fields, f"{path}[{i}]")
        if expr.free_symbols:
            raise fields.error(f"{path}[{i}]", "expected a constant")
        out[i] = float(expr)
    return out


def _obstacles(fields: _Fields, state: tuple[sp.Symbol, ...],
               params: Mapping[str, sp.Expr]) -> tuple[Obstacle, ...]:
    raw = fields.data.get("obstacles") or []
    if not isinstance(raw, list):
        raise fields.error("obstacles", "expected a list of obstacles")
    names = [s.name for s in state]
    out = []
    for j, item in enumerate(raw):
        path = f"obstacles[{j}]"
        item = fields.mapping(item, path, None)
        kind = item.get("type")
        if kind not in OBSTACLE_KEYS:
            raise fields.error(f"{path}.type", f"expected one of {', '.join(OBSTACLE_KEYS)}, "
                               f"got `{kind}`")
        fields.mapping(item, path, OBSTACLE_KEYS[kind])
        coords = item.get("coords")
        if not isinstance(coords, list) or not coords:
            raise fields.error(f"{path}.coords", "expected a list of state names, e.g. [x, y]")
        for i, c in enumerate(coords):
            if c not in names:
                raise fields.error(f"{path}.coords[{i}]", f"`{c}` is not a state; state is "
                                   f"{names}")
        d = len(coords)
        if kind == "circle" and d != 2:
            raise fields.error(f"{path}.coords", f"a circle lives in 2 coordinates, got {d}; "
                               "use `sphere` for other dimensions")
        margin = fields.number(item.get("margin", 0.0), f"{path}.margin")
        common = dict(type=kind, coords=tuple(names.index(c) for c in coords),
                      coord_names=tuple(coords), margin=margin)
        if kind == "box":
            for key in ("lower", "upper"):
                if key not in item:
                    raise fields.error(path, f"missing key `{key}` of the box")
            lower = _numbers(fields, item["lower"], f"{path}.lower", d, params)
            upper = _numbers(fields, item["upper"], f"{path}.upper", d, params)
            if not (upper > lower).all():
                raise fields.error(f"{path}.upper", "every entry must exceed `lower`'s")
            out.append(Obstacle(lower=lower, upper=upper, **common))
        else:
            for key in ("center", "radius"):
                if key not in item:
                    raise fields.error(path, f"missing key `{key}` of the {kind}")
            center = _numbers(fields, item["center"], f"{path}.center", d, params)
            radius = fields.number(item["radius"], f"{path}.radius", positive=True)
            out.append(Obstacle(center=center, radius=radius, **common))
    return tuple(out)


def _solver(fields: _Fields) -> SolverSettings:
    allowed = tuple(SolverSettings.__dataclass_fields__)
    raw = fields.mapping(fields.data.get("solver"), "solver", allowed)
    default = SolverSettings()
    values: dict[str, Any] = {}
    for key, value in raw.items():
        path = f"solver.{key}"
        if key == "points":
            values[key] = fields.integer(value, path, minimum=5)
        elif key == "max_steps":
            values[key] = fields.integer(value, path, minimum=1)
        elif key == "snapshots":
            values[key] = fields.integer(value, path, minimum=2)
        elif key == "integrator":
            if value not in ("BDF", "Radau"):
                raise fields.error(path, f"expected `BDF` or `Radau`, got `{value}`")
            values[key] = value
        elif key == "correct":
            if not isinstance(value, bool):
                raise fields.error(path, f"expected true or false, got `{value}`")
            values[key] = value
        elif key == "method":
            if value not in METHODS:
                raise fields.error(path, f"expected one of {', '.join(METHODS)}, got `{value}`")
            values[key] = value
        else:
            values[key] = fields.number(value, path, positive=True)
    return default.replace(**values)


def problem_from_text(text: str, source: str = "<string>") -> Problem:
    """Validate the YAML ``text`` of a problem file (see the module docstring).

    Raises
    ------
    ProblemFileError
        The text is not YAML or not a mapping.
    ProblemValueError
        A field is missing, unknown, malformed or inconsistent; the message
        names the field and its line.
    """
    import sympy as sp
    data, lines = _read_yaml(text, source)
    fields = _Fields(data, lines, source)
    fields.mapping(data, "", TOP_KEYS)

    state = _state(fields)
    params = _parameters(fields, state)
    names = {**params, **{s.name: s for s in state}}
    n = len(state)

    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise fields.error("name", f"expected a non-empty string, got `{name}`")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise fields.error("description", "expected a string")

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
        _vector(w, n, names, fields, f"constraints.nonholonomic[{i}]", "a covector w(x)")
        for i, w in enumerate(raw_w)
    )
    raw_f = fields.mapping(data.get("vector_fields"), "vector_fields", None)
    vector_fields = tuple(
        (str(key), _vector(f, n, names, fields, f"vector_fields.{key}", "a vector field f(x)"))
        for key, f in raw_f.items()
    )

    metric = fields.mapping(data.get("metric"), "metric", METRIC_KEYS)
    k = fields.number(metric.get("k", 300), "metric.k", positive=True)
    form = metric.get("form", "seed")
    if form not in METRIC_FORMS:
        raise fields.error("metric.form", f"expected one of {', '.join(METRIC_FORMS)}, "
                           f"got `{form}`")

    start = _point(fields, "start", state, params)
    goal = _point(fields, "goal", state, params)
    for key, point in (("start", start), ("goal", goal)):
        subs = dict(zip(state, point, strict=True))
        for i, q in enumerate(holonomic):
            value = float(sp.N(q.subs(subs)))
            if not abs(value) <= CONSTRAINT_TOL:
                raise fields.error(
                    key, f"violates `constraints.holonomic[{i}]` ({q} = 0): it is {value:.3g} "
                    f"there (tolerance {CONSTRAINT_TOL:g}); move `{key}` onto the constraint"
                )
    sketch = _sketch(fields, state, params, start, goal)
    solver = _solver(fields)

    barrier = fields.mapping(metric.get("barrier"), "metric.barrier", BARRIER_KEYS)
    barrier_c = fields.number(barrier.get("c", BARRIER_C), "metric.barrier.c")
    barrier_p = fields.number(barrier.get("p", BARRIER_P), "metric.barrier.p", positive=True)
    if barrier_c < 0:
        raise fields.error("metric.barrier.c", f"expected c >= 0, got {barrier_c:g}")
    obstacles = _obstacles(fields, state, params)
    for j, obstacle in enumerate(obstacles):
        for key, point in (("start", start), ("goal", goal)):
            if obstacle.clearance(point) <= 0:
                raise fields.error(f"obstacles[{j}]", f"`{key}` lies inside this {obstacle.label}"
                                   f" (clearance {obstacle.clearance(point):.3g}); move one")
    problem = Problem(
        name=name.strip(), description=description, state_names=tuple(s.name for s in state),
        parameters=params,
        holonomic=holonomic, nonholonomic=nonholonomic, vector_fields=vector_fields,
        k=k, form=form, start=start, goal=goal, sketch=sketch, solver=solver,
        obstacles=obstacles, barrier=(barrier_c, barrier_p),
        source=source, text=text, lines=lines,
    )
    if obstacles:
        t = np.linspace(0.0, 1.0, max(solver.points, 1001))
        hit = first_entry(obstacles, problem.sketch_at(t), t)
        if hit:
            j, where = hit
            raise fields.error("sketch", f"the sketch enters `obstacles[{j}]` "
                               f"({obstacles[j].label}) at t = {where:.4g}; a sketch must avoid "
                               "the obstacles: bend it around them")
    return problem


def load_problem(path: str | Path) -> Problem:
    """Read and validate the problem file at ``path``.

    Raises
    ------
    ProblemFileError
        The file cannot be read or is not YAML.
    ProblemValueError
        See :func:`problem_from_text`.
    """
    return problem_from_text(read_problem_text(path), str(path))


def read_problem_text(path: str | Path) -> str:
    """The text of the problem file at ``path``; raises :class:`ProblemFileError`."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProblemFileError("no such file", source=str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"cannot read: {exc}", source=str(path)) from None
