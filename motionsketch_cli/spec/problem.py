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

import keyword
import os
import re
import stat
import unicodedata
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from motionsketch_cli.errors import ProblemFileError, ProblemValueError, display_path, shorten
from motionsketch_cli.spec import limits
from motionsketch_cli.spec.obstacles import Obstacle, first_entry

if TYPE_CHECKING:
    import sympy as sp

#: Names an expression may use besides the states, the parameters and ``t``: the functions
#: and constants of :mod:`expressions` (listed here so that importing this module, as a
#: cached solve does, imports no sympy).
RESERVED = frozenset({
    "sin", "cos", "tan", "cot", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
    "exp", "log", "sqrt", "abs", "Abs", "sign", "pi", "E",
})  # fmt: skip
#: A result name (``name:``) is a plain file stem: letters, digits, ``_ - .``, not starting
#: with a dot, at most this long.
NAME_MAX = 100
_NAME = re.compile(r"[^\W][\w.-]*\Z")

TOP_KEYS = (
    "name", "description", "state", "parameters", "constraints", "vector_fields",
    "metric", "start", "goal", "sketch", "solver", "obstacles", "drift", "horizon",
    "mechanics",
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
METRIC_FORMS = ("seed", "energy", "projector")
METHODS = ("flow", "steady", "auto")
DISCRETISATIONS = ("chebyshev", "differences")
INTEGRATORS = ("BDF", "Radau")

#: Largest |q(x)| accepted at the start and the goal.
CONSTRAINT_TOL = 1e-9
#: The sketch is checked on this many times the grid's points (at least 1001) ...
GUARD_REFINE = 8
#: ... and a guard within this of zero counts as zero (cos(pi/2) is 6e-17 in floating point).
GUARD_TOL = 1e-9


@dataclass(frozen=True)
class SolverSettings:
    """How to discretise and integrate the flow (the ``solver:`` block).

    ``points`` grid points in t in [0, 1] (ends included), flow run to
    ``s_max``, ``snapshots`` curves stored at evenly spaced s, integrator
    tolerances ``rtol``/``atol`` and the time integrator ``integrator``.

    ``method``: ``flow`` (the GHF to s_max), ``steady`` (Newton on the s -> oo
    equation, warm-started by backward-Euler steps of the flow at k = min(k,
    ``warm_k``) to s = ``warm_s``, then continuation in k; :mod:`steady`) or
    ``auto`` (the flow, then a Newton polish at k).  The warm-up's steps grow 4x from
    ``warm_ds0``; ``warm_ds_max`` caps them (0: uncapped).  ``newton_test``: how Newton
    accepts a step, ``residual`` (|R|_2 decreases) or ``natural`` (Deuflhard's natural
    monotonicity, :func:`steady.newton`).
    A system with drift defaults to a genuine flow and the natural test (issue 12):
    ``warm_s`` 10, ``warm_k`` 1000, ``warm_ds_max`` 0.2 (:data:`DRIFT_SOLVER`); the
    projector form on holonomic constraints alone to ``warm_s`` 0.05 from ``warm_ds0``
    4e-3 (:data:`HOLONOMIC_PROJECTOR_SOLVER`; 1e-3 near obstacles).
    ``landing``: each landing step takes the least ``change`` of the controls, or the
    controls of least ``energy`` (:func:`landing.correct_controls`; the default with
    drift, where the pure controls miss by O(1) and the change is no longer small);
    ``landing_points``: land on that many points (0: the grid's) from the plan's spline.
    ``correct``: land the extracted controls exactly on the goal by Newton steps
    on the end-point map (:mod:`landing`), kept beside the pure-GHF ones.
    ``discretisation`` of the steady solve: ``chebyshev`` (collocation on Chebyshev
    nodes, ``nodes`` of them, 0 for adaptive; :mod:`chebyshev`) or ``differences``
    (second-order differences on the ``points``).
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
    warm_ds_max: float = 0.0
    warm_ds0: float = 1e-3
    newton_test: str = "residual"
    landing: str = "change"
    landing_points: int = 0
    correct: bool = True
    max_steps: int = 20000
    discretisation: str = "chebyshev"
    nodes: int = 0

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
        The initial curve v(t, 0) with any ``perturb`` applied, in t in [0, 1]: the
        fraction of the ``horizon`` (the file's sketch is in the time t in [0, T]).
    drift : tuple of sympy.Expr
        f0(x) of xdot = f0(x) + F_d(x) u (length n), or () for a driftless system.
    horizon : float
        The final time T.
    mechanics : mechanics.Mechanics or None
        A Lagrangian mechanical system (then ``drift`` and ``vector_fields`` are derived
        from it by :mod:`geometry`).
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
    robot: Any = field(default=None, compare=False)  # robots.problem.RobotSpec
    drift: tuple[sp.Expr, ...] = ()
    horizon: float = 1.0
    mechanics: Any = None  # mechanics.Mechanics
    #: Whether the system has drift (restored from the cache without its expressions).
    drifting: bool = False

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
        with np.errstate(all="ignore"):  # non-finite values are the callers' to report
            cols = [np.broadcast_to(sp.lambdify(tt, e, "numpy")(t), t.shape)
                    for e in self.sketch]
        return np.stack(cols, axis=-1).astype(float)


# --------------------------------------------------------------------------- YAML


def _node_lines(root: yaml.Node, lines: dict[str, int], source: str) -> None:
    """Record the 1-based line of every node, keyed by its dotted path.

    A mapping entry is located at its key (where a block value starts below it).
    Duplicate keys, which PyYAML accepts silently, are refused here.
    """
    stack: list[tuple[yaml.Node, str]] = [(root, "")]
    while stack:
        node, path = stack.pop()
        lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            seen: set[str] = set()
            values = []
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
                values.append((value_node, sub))
            stack.extend(reversed(values))  # depth first in document order
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(reversed([(item, f"{path}[{i}]") for i, item in enumerate(node.value)]))


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, bounded: nesting depth and alias expansion are limited
    (:mod:`limits`), and ``1e3`` is a number as in YAML 1.2 (YAML 1.1 wants ``1.0e+3``)."""

    yaml_implicit_resolvers = {key: list(value) for key, value in
                               yaml.SafeLoader.yaml_implicit_resolvers.items()}

    def __init__(self, text: str, source: str) -> None:
        super().__init__(text)
        self.source = source
        self.depth = 0

    def compose_node(self, parent: Any, index: Any) -> yaml.Node:
        self.depth += 1
        if self.depth > limits.MAX_YAML_DEPTH:
            mark = self.peek_event().start_mark
            raise ProblemFileError(f"YAML nested more than {limits.MAX_YAML_DEPTH} levels deep",
                                   source=self.source, line=mark.line + 1)
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _expanded_size(root: yaml.Node, source: str) -> int:
    """The number of nodes of the document with every alias expanded (without expanding).

    Aliases share their anchor's node, so sizes are memoised per node; a node
    reached again while its own size is being computed is a recursive alias.
    """
    size: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    open_nodes: set[int] = set()
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            children = _children(node)
            size[key] = 1 + sum(size[id(c)] for c in children)
            open_nodes.discard(key)
            continue
        if key in size:
            continue
        if key in open_nodes:
            raise ProblemFileError("a YAML alias refers to the node that contains it",
                                   source=source, line=node.start_mark.line + 1)
        open_nodes.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)
    return size[id(root)]


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _unique_size(root: yaml.Node) -> int:
    seen: set[int] = set()
    stack = [root]
    while stack:
        node = stack.pop()
        if id(node) not in seen:
            seen.add(id(node))
            stack.extend(_children(node))
    return len(seen)


def _read_yaml(text: str, source: str) -> tuple[dict, dict[str, int]]:
    loader = None
    try:
        loader = _Loader(text, source)  # its reader refuses NUL and control characters
        node = loader.get_single_node()
        if node is None:
            data = None
        else:
            expanded, unique = _expanded_size(node, source), _unique_size(node)
            if expanded > limits.MAX_YAML_EXPANSION * unique + limits.YAML_EXPANSION_SLACK:
                raise ProblemFileError(
                    f"YAML aliases expand this document to {expanded} nodes from {unique}; at "
                    f"most {limits.MAX_YAML_EXPANSION}x (+{limits.YAML_EXPANSION_SLACK}) is "
                    "accepted", source=source, line=1)
            data = loader.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else None
        what = " ".join(str(p) for p in (exc.context, exc.problem) if p)
        raise ProblemFileError(
            f"not valid YAML: {what}", source=source, line=line
        ) from None
    except yaml.reader.ReaderError as exc:
        line = text[: exc.position].count("\n") + 1
        raise ProblemFileError(f"not valid YAML: the character {exc.character!r} is not allowed "
                               "in YAML text", source=source, line=line) from None
    except yaml.YAMLError as exc:
        raise ProblemFileError(f"not valid YAML: {exc}", source=source) from None
    except (ValueError, TypeError, OverflowError) as exc:  # a constructor: a huge int, a date
        raise ProblemFileError(f"not valid YAML: {exc}", source=source) from None
    finally:
        if loader is not None:
            loader.dispose()
    if not isinstance(data, dict):
        raise ProblemFileError(
            "a problem file must be a YAML mapping with keys `state`, `start`, `goal`, ...",
            source=source, line=1,
        )
    lines: dict[str, int] = {}
    _node_lines(node, lines, source)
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
            raise self.error(path, f"expected a mapping, got {type(value).__name__} "
                             f"`{shorten(value)}`")
        for key in value:
            if not isinstance(key, str):
                raise self.error(f"{path}.{key}" if path else str(key),
                                 f"a key must be a name, got {type(key).__name__} "
                                 f"`{shorten(key)}`")
            if allowed is not None and key not in allowed:
                raise self.error(
                    f"{path}.{key}" if path else key,
                    f"unknown key `{shorten(key)}`; expected one of: {', '.join(allowed)}",
                )
        return value

    def number(self, value: Any, path: str, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(path, f"expected a number, got `{shorten(value)}`")
        why = limits.out_of_range(path, value)
        if why is None and positive and not value > 0:
            why = f"expected a positive number, got `{value}`"
        if why:
            raise self.error(path, why)
        return float(value)

    def integer(self, value: Any, path: str, *, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.error(path, f"expected a whole number >= {minimum}, got "
                             f"`{shorten(value)}`")
        why = limits.out_of_range(path, value)
        if why:
            raise self.error(path, why)
        return int(value)

    def choice(self, value: Any, path: str, choices: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in choices:
            raise self.error(path, f"expected one of {', '.join(choices)}, got "
                             f"`{shorten(value)}`")
        return value


def parse_expression(
    text: Any, names: Mapping[str, Any], fields: _Fields, path: str
) -> sp.Expr:
    """Parse one expression of the language of :mod:`expressions` (no Python evaluated).

    Numbers from YAML are taken as they are.  Anything outside the language (an
    unknown symbol or function, an attribute, a string, a list), too large or
    undefined (a division by zero) is an error naming ``path`` and the piece.
    """
    from motionsketch_cli.spec.expressions import ExpressionError, parse

    try:
        return parse(text, names)
    except ExpressionError as exc:
        raise fields.error(path, exc.message) from None


def _constant(expr: sp.Expr, fields: _Fields, path: str, what: str = "expected a constant"
              ) -> float:
    """The finite real value of the constant ``expr``, or a located error."""
    if expr.free_symbols:
        raise fields.error(path, what)
    try:
        value = complex(expr.evalf(17))
    except (TypeError, ValueError, OverflowError):
        value = complex(np.nan)
    if value.imag != 0 or not np.isfinite(value.real):
        raise fields.error(path, f"`{shorten(expr)}` is not a finite real number")
    return value.real


def _check_name(fields: _Fields, name: Any, path: str, what: str) -> str:
    """A state or parameter name: an identifier in NFKC normal form, not reserved.

    Python folds identifiers to NFKC when it parses an expression (``ﬁ`` reads as
    ``fi``), so a name that is not NFKC-normal could never be referred to, and two
    names folding together would be confused.
    """
    if not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name):
        raise fields.error(path, f"`{shorten(name)}` is not a valid {what} name: use letters, "
                           "digits and _, not starting with a digit")
    folded = unicodedata.normalize("NFKC", name)
    if folded != name:
        raise fields.error(path, f"`{name}` is not in Unicode normal form NFKC (it reads as "
                           f"`{folded}` in an expression); write `{folded}`")
    if name in RESERVED or name == "t" or name in SKETCH_KEYS:
        raise fields.error(path, f"`{name}` is reserved (a function, a constant, `t` or "
                           "`perturb`)")
    return name


def _state(fields: _Fields) -> tuple[sp.Symbol, ...]:
    import sympy as sp
    raw = fields.data.get("state")
    if raw is None:
        raise fields.error("state", "missing key `state`: list the state variables, "
                           "e.g. `state: [x, y, th1, th2]`")
    if not isinstance(raw, list) or not raw:
        raise fields.error("state", f"expected a non-empty list of names, got `{shorten(raw)}`")
    if len(raw) > limits.MAX_STATES:
        raise fields.error("state", f"{len(raw)} states; at most {limits.MAX_STATES} are "
                           "accepted")
    names: list[str] = []
    for i, name in enumerate(raw):
        path = f"state[{i}]"
        _check_name(fields, name, path, "variable")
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
        _check_name(fields, name, path, "parameter")
        if name in state_names:
            raise fields.error(path, f"`{name}` is a state; a parameter needs a name of its own")
        expr = parse_expression(value, values, fields, path)
        _constant(expr, fields, path, "a parameter must be a constant")
        values[name] = expr
    return values


def _vector(
    raw: Any, n: int, names: Mapping[str, Any], fields: _Fields, path: str, what: str
) -> tuple[sp.Expr, ...]:
    if not isinstance(raw, list):
        raise fields.error(path, f"expected a list of {n} expressions ({what}), got "
                           f"`{shorten(raw)}`")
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
            raise fields.error(f"{key}.{extra[0]}", f"`{shorten(extra[0])}` is not a state; "
                               f"state is {names}")
        missing = [nm for nm in names if nm not in raw]
        if missing:
            raise fields.error(key, f"expected {n} values (state is {names}), "
                               f"missing `{missing[0]}`")
        items = [(nm, raw[nm]) for nm in names]
        paths = [f"{key}.{nm}" for nm in names]
    else:
        raise fields.error(key, f"expected a mapping from state names to values, got "
                           f"`{shorten(raw)}`")
    out = np.empty(n)
    for i, ((_, value), path) in enumerate(zip(items, paths, strict=True)):
        out[i] = _constant(parse_expression(value, params, fields, path), fields, path)
        if abs(out[i]) > limits.MAX_STATE_VALUE:
            raise fields.error(path, f"{out[i]:g} is beyond the states' range "
                               f"|x| <= {limits.MAX_STATE_VALUE:g}; rescale the problem")
    return out


def _sketch(
    fields: _Fields, state: tuple[sp.Symbol, ...], params: Mapping[str, sp.Expr],
    start: np.ndarray, goal: np.ndarray, horizon: float = 1.0,
    default: tuple[sp.Expr, ...] | None = None,
) -> tuple[sp.Expr, ...]:
    """The sketch in t in [0, 1] (the horizon's fraction) from the file's, in t in [0, T];
    coordinates it leaves out follow ``default`` (in [0, 1]), else the straight line."""
    import sympy as sp
    names = [s.name for s in state]
    raw = fields.mapping(fields.data.get("sketch"), "sketch", tuple(names) + SKETCH_KEYS)
    t = sp.Symbol("t", real=True)
    eps = fields.number(raw["perturb"], "sketch.perturb") if "perturb" in raw else 0.0
    if abs(eps) > limits.MAX_STATE_VALUE:
        raise fields.error("sketch.perturb", f"{eps:g} is beyond the states' range "
                           f"|x| <= {limits.MAX_STATE_VALUE:g}")
    exprs = []
    T = sp.Float(horizon) if horizon != 1 else sp.Integer(1)
    for i, name in enumerate(names):
        if name not in raw:
            exprs.append(default[i] if default is not None else
                         sp.Float(start[i]) + sp.Float(goal[i] - start[i]) * t)
            continue
        path = f"sketch.{name}"
        expr = parse_expression(raw[name], {**params, "t": t}, fields, path)
        for end, target in ((0.0, start[i]), (float(horizon), goal[i])):
            value = _constant(expr.subs(t, end), fields, path)
            if abs(value - target) > CONSTRAINT_TOL * max(1.0, abs(target)):
                which = "start" if end == 0 else "goal"
                raise fields.error(
                    path, f"the sketch must pass through the {which}: at t={end:g} it is "
                    f"{value:.12g}, `{which}.{name}` is {target:.12g}"
                )
        exprs.append(expr if horizon == 1 else expr.xreplace({t: T * t}))
    if eps:
        # a smooth bend, zero at both ends, a different harmonic per coordinate so that no
        # symmetry of the straight line survives it
        exprs = [e + sp.Float(eps) * sp.sin((i + 1) * sp.pi * t) for i, e in enumerate(exprs)]
    return tuple(exprs)


def _numbers(fields: _Fields, raw: Any, path: str, size: int,
             params: Mapping[str, sp.Expr]) -> np.ndarray:
    if not isinstance(raw, list) or len(raw) != size:
        raise fields.error(path, f"expected a list of {size} numbers (one per coordinate), "
                           f"got `{shorten(raw)}`")
    out = np.empty(size)
    for i, value in enumerate(raw):
        out[i] = _constant(parse_expression(value, params, fields, f"{path}[{i}]"), fields,
                           f"{path}[{i}]")
        if abs(out[i]) > limits.MAX_STATE_VALUE:
            raise fields.error(f"{path}[{i}]", f"{out[i]:g} is beyond the states' range "
                               f"|x| <= {limits.MAX_STATE_VALUE:g}")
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
        kind = fields.choice(item.get("type"), f"{path}.type", tuple(OBSTACLE_KEYS))
        fields.mapping(item, path, OBSTACLE_KEYS[kind])
        coords = item.get("coords")
        if not isinstance(coords, list) or not coords:
            raise fields.error(f"{path}.coords", "expected a list of state names, e.g. [x, y]")
        for i, c in enumerate(coords):
            if not isinstance(c, str) or c not in names:
                raise fields.error(f"{path}.coords[{i}]", f"`{shorten(c)}` is not a state; "
                                   f"state is {names}")
            if c in coords[:i]:
                raise fields.error(f"{path}.coords[{i}]", f"`{c}` appears twice")
        d = len(coords)
        if kind == "circle" and d != 2:
            raise fields.error(f"{path}.coords", f"a circle lives in 2 coordinates, got {d}; "
                               "use `sphere` for other dimensions")
        margin = fields.number(item.get("margin", 0.0), f"{path}.margin")
        if not 0 <= margin <= limits.MAX_STATE_VALUE:
            raise fields.error(f"{path}.margin", f"expected a margin from 0 to "
                               f"{limits.MAX_STATE_VALUE:g}, got {margin:g}")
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
            if radius > limits.MAX_STATE_VALUE:
                raise fields.error(f"{path}.radius", f"{radius:g} is beyond the states' range "
                                   f"|x| <= {limits.MAX_STATE_VALUE:g}")
            out.append(Obstacle(center=center, radius=radius, **common))
    return tuple(out)


#: The steady solve's defaults for a system with drift (measured, issue 12): Newton from the
#: sketch lands on stationary curves (the dynamic unicycle's line) or fails (the swing-ups);
#: a flow of s = 10 at k = 1e3 in steps of at most 0.2 leaves them.
DRIFT_SOLVER = {"warm_s": 10.0, "warm_k": 1000.0, "warm_ds_max": 0.2, "newton_test": "natural",
                "landing": "energy", "discretisation": "differences"}
#: ... and for the projector form on holonomic constraints alone (arms, a robot's tasks): no
#: non-holonomic stationary curve (the unicycle's line) to leave, and the flow on G = I + (k-1) Q,
#: whose admissible block is the identity, needs four warm-up steps (s = 0.085), not five
#: (0.34): measured (issue 9) on the rail, the three Panda problems and the two-link arms in
#: this form, on nodes and on differences, the same Newton iterations; the seed form does not
#: share it (the circular arm fails Newton from s = 0.085), nor do covectors without fields
#: (2-6 more Newton iterations on differences).  Its first step is 4e-3, not 1e-3 (three
#: steps to s = 0.084; ``warm_ds0``): the 1e-3 step moved the Panda's curve by 1e-4 of its
#: size.  Measured on the rail, the Panda plane and line and the two-link arms in this form,
#: at k from 100 to 1e5, at N = 100 and 250, on nodes and on differences: the same plans (to
#: 1e-10) with one linearisation fewer (of 7-10), never more.  The URDF arm chains (their
#: sketches far from the line: first steps move them by 1e-2 of their size) are mixed: L = 2
#: 62 -> 21 linearisations, L = 4 22 -> 66, L = 8 and 16 within one.  Longer first steps are
#: not robust: one step of 0.064 saves two on those problems but fails the chains from L = 8
#: on.  Not near obstacles, whose barrier makes the 4e-3 step fail (panda_obstacle on 100
#: points), nor in the other problems (the unicycles and the seed-form circular arm take
#: 3-17 more linearisations).
HOLONOMIC_PROJECTOR_SOLVER = {"warm_s": 0.05, "warm_ds0": 4e-3}
HOLONOMIC_PROJECTOR_NEAR_OBSTACLES = {key: value for key, value
                                      in HOLONOMIC_PROJECTOR_SOLVER.items() if key != "warm_ds0"}
LANDINGS = ("change", "energy")
NEWTON_TESTS = ("residual", "natural")
#: Why a system with drift takes no other metric form.
DRIFT_FORM = ("a system with drift uses the energy form G = F^-T D F^-1 (its action is "
              "k |a_c|^2 + |u|^2): give `form: energy` or none")


def _solver(fields: _Fields, drifting: bool = False, holonomic_projector: bool = False,
            obstacles: bool = False) -> SolverSettings:
    allowed = tuple(SolverSettings.__dataclass_fields__)
    raw = fields.mapping(fields.data.get("solver"), "solver", allowed)
    if drifting:
        default = SolverSettings(**DRIFT_SOLVER)
    elif holonomic_projector:
        default = SolverSettings(**(HOLONOMIC_PROJECTOR_NEAR_OBSTACLES if obstacles
                                    else HOLONOMIC_PROJECTOR_SOLVER))
    else:
        default = SolverSettings()
    values: dict[str, Any] = {}
    for key, value in raw.items():
        path = f"solver.{key}"
        if key == "points":
            values[key] = fields.integer(value, path, minimum=5)
        elif key == "landing_points":
            values[key] = 0 if _is_zero(value) else fields.integer(value, path, minimum=5)
        elif key == "max_steps":
            values[key] = fields.integer(value, path, minimum=1)
        elif key == "snapshots":
            values[key] = fields.integer(value, path, minimum=2)
        elif key == "integrator":
            values[key] = fields.choice(value, path, INTEGRATORS)
        elif key == "correct":
            if not isinstance(value, bool):
                raise fields.error(path, f"expected true or false, got `{shorten(value)}`")
            values[key] = value
        elif key == "method":
            values[key] = fields.choice(value, path, METHODS)
        elif key == "landing":
            values[key] = fields.choice(value, path, LANDINGS)
        elif key == "newton_test":
            values[key] = fields.choice(value, path, NEWTON_TESTS)
        elif key == "discretisation":
            values[key] = fields.choice(value, path, DISCRETISATIONS)
        elif key == "warm_ds_max":
            values[key] = fields.number(value, path)
            if values[key] < 0:
                raise fields.error(path, f"expected 0 (uncapped) or a positive step, got "
                                   f"{value}")
        elif key == "nodes":
            if _is_zero(value):
                values[key] = 0
            else:
                values[key] = fields.integer(value, path, minimum=4)
        else:
            values[key] = fields.number(value, path, positive=True)
    return default.replace(**values)


def _is_zero(value: Any) -> bool:
    """The integer 0 (not ``false``, which equals 0 in Python)."""
    return isinstance(value, int) and not isinstance(value, bool) and value == 0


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
    if len(text.encode("utf-8", "surrogatepass")) > limits.MAX_FILE_BYTES:
        raise ProblemFileError(f"larger than {limits.MAX_FILE_BYTES // 1024} KiB; a problem file "
                               "is a few KiB of YAML", source=source)
    data, lines = _read_yaml(text, source)
    return problem_from_data(data, lines, text, source)


def problem_from_data(data: dict, lines: dict[str, int], text: str, source: str = "<string>"
                      ) -> Problem:
    """:func:`problem_from_text` from the text's YAML already read (``data`` and the line of
    each field, :func:`_read_yaml`): a sweep validates its runs from the file's data with
    their overrides applied, without writing and reading the YAML of each (``text`` is
    kept as the problem's text; it must be the YAML of ``data``)."""
    import sympy as sp

    fields = _Fields(data, lines, source)
    if isinstance(data, dict) and "robot" in data:  # a robot through Pinocchio (issue 11)
        from motionsketch_cli.backends.pinocchio.spec import robot_problem

        return robot_problem(fields, text, source, lines)
    fields.mapping(data, "", TOP_KEYS)

    state = _state(fields)
    params = _parameters(fields, state)
    names = {**params, **{s.name: s for s in state}}
    n = len(state)

    name, description = name_and_description(fields, source)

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
    for key in raw_f:
        if not key.isprintable() or not 0 < len(key) <= NAME_MAX:
            raise fields.error(f"vector_fields.{key}", f"`{shorten(key)}` cannot name a control:"
                               f" use up to {NAME_MAX} printable characters")
    vector_fields = tuple(
        (key, _vector(f, n, names, fields, f"vector_fields.{key}", "a vector field f(x)"))
        for key, f in raw_f.items()
    )

    horizon = fields.number(data.get("horizon", 1.0), "horizon", positive=True)
    mechanics = None
    if "mechanics" in data:
        from motionsketch_cli.backends.symbolic.mechanics import parse_mechanics

        if vector_fields or holonomic or nonholonomic or "drift" in data:
            raise fields.error("mechanics", "a mechanical system derives its drift and its "
                               "fields from `mechanics`: give no `drift`, `vector_fields` or "
                               "`constraints` beside it")
        mechanics = parse_mechanics(fields, state, names)
    drift = _drift(fields, state, names)
    if drift and not vector_fields:
        raise fields.error("drift", "a system with drift needs its actuated fields: give "
                           "`vector_fields` (xdot = f0(x) + F_d(x) u)")
    if drift and (holonomic or nonholonomic):
        raise fields.error("constraints", "a system with drift takes its inadmissible "
                           "directions from the complement of its `vector_fields`; "
                           "`constraints` beside `drift` are not supported")

    metric = fields.mapping(data.get("metric"), "metric", METRIC_KEYS)
    k = fields.number(metric.get("k", 300), "metric.k", positive=True)
    # without fields the metric needs no admissible basis: the projector form (issue 9);
    # a file that names its form, or gives fields, keeps today's seed form by default; the
    # affine GHF's action k |a_c|^2 + |u|^2 is the energy form's (issue 12)
    drifting = bool(drift) or mechanics is not None
    default_form = "energy" if drifting else "seed" if vector_fields else "projector"
    form = fields.choice(metric.get("form", default_form), "metric.form", METRIC_FORMS)
    if drifting and form != "energy":
        raise fields.error("metric.form", DRIFT_FORM)

    start = _point(fields, "start", state, params)
    goal = _point(fields, "goal", state, params)
    for key, point in (("start", start), ("goal", goal)):
        subs = dict(zip(state, map(sp.Float, point), strict=True))
        for i, q in enumerate(holonomic):
            value = _constant(q.xreplace(subs), fields, f"constraints.holonomic[{i}]")
            if not abs(value) <= CONSTRAINT_TOL:
                raise fields.error(
                    key, f"violates `constraints.holonomic[{i}]` ({shorten(q)} = 0): it is "
                    f"{value:.3g} "
                    f"there (tolerance {CONSTRAINT_TOL:g}); move `{key}` onto the constraint"
                )
    default_sketch = None
    if mechanics is not None:
        from motionsketch_cli.backends.symbolic.mechanics import consistent_sketch

        default_sketch = consistent_sketch(start, goal, mechanics.n_q, horizon)
    sketch = _sketch(fields, state, params, start, goal, horizon, default_sketch)
    barrier_c, barrier_p = _barrier(fields, metric)
    obstacles = _obstacles(fields, state, params)
    check_ends_clear(fields, obstacles, start, goal)
    # F_c the holonomic gradients alone: given, and no non-holonomic covector beside them
    solver = _solver(fields, drifting, holonomic_projector=form == "projector"
                     and bool(holonomic) and not nonholonomic, obstacles=bool(obstacles))
    problem = Problem(
        name=name, description=description, state_names=tuple(s.name for s in state),
        parameters=params,
        holonomic=holonomic, nonholonomic=nonholonomic, vector_fields=vector_fields,
        k=k, form=form, start=start, goal=goal, sketch=sketch, solver=solver,
        obstacles=obstacles, barrier=(barrier_c, barrier_p),
        source=source, text=text, lines=lines, drift=drift, horizon=horizon,
        mechanics=mechanics, drifting=drifting,
    )
    _check_sketch(fields, problem)
    check_sketch_clear(fields, problem)
    return problem


def _drift(fields: _Fields, state: tuple[sp.Symbol, ...], names: Mapping[str, Any]
           ) -> tuple[sp.Expr, ...]:
    """``drift:`` f0 as a map state -> expression (missing entries 0), or () without it."""
    import sympy as sp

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


def _barrier(fields: _Fields, metric: dict) -> tuple[float, float]:
    """``metric.barrier``: (c, p) of the obstacles' barrier b = c / g^p."""
    barrier = fields.mapping(metric.get("barrier"), "metric.barrier", BARRIER_KEYS)
    c = fields.number(barrier.get("c", BARRIER_C), "metric.barrier.c")
    p = fields.number(barrier.get("p", BARRIER_P), "metric.barrier.p", positive=True)
    if c < 0:
        raise fields.error("metric.barrier.c", f"expected c >= 0, got {c:g}")
    return c, p


def check_ends_clear(fields: _Fields, obstacles: tuple[Obstacle, ...], start: np.ndarray,
                     goal: np.ndarray) -> None:
    """The start and the goal outside every obstacle."""
    for j, obstacle in enumerate(obstacles):
        for key, point in (("start", start), ("goal", goal)):
            gap = float(obstacle.clearance(point))
            if gap <= 0:
                raise fields.error(f"obstacles[{j}]", f"`{key}` lies inside this "
                                   f"{obstacle.label} (clearance {gap:.3g}); move one")


def check_sketch_clear(fields: _Fields, problem: Problem) -> None:
    """The sketch outside every obstacle, on at least 1001 points."""
    if not problem.obstacles:
        return
    t = np.linspace(0.0, 1.0, max(problem.solver.points, 1001))
    hit = first_entry(problem.obstacles, problem.sketch_at(t), t)
    if hit:
        j, where = hit
        raise fields.error("sketch", f"the sketch enters `obstacles[{j}]` "
                           f"({problem.obstacles[j].label}) at t = {where:.4g}; a sketch must "
                           "avoid the obstacles: bend it around them")


def _check_sketch(fields: _Fields, problem: Problem) -> None:
    """The sketch defined, finite and smooth at 8x the grid's points (no 1/(t - 1/2))."""
    import sympy as sp

    from motionsketch_cli.spec.expressions import guards

    t = sp.Symbol("t", real=True)
    dense = np.linspace(0.0, 1.0, GUARD_REFINE * (max(problem.solver.points, 1001) - 1) + 1)
    for name, expr in zip(problem.state_names, problem.sketch, strict=True):
        path = f"sketch.{name}"
        if path not in fields.lines:
            continue  # a straight line
        with np.errstate(all="ignore"):
            values = np.broadcast_to(sp.lambdify(t, expr, "numpy")(dense), dense.shape)
            bad = ~np.isfinite(values)
            for kind, g, _ in guards(expr):
                bad |= guard_violated(kind, np.broadcast_to(sp.lambdify(t, g, "numpy")(dense),
                                                            dense.shape))
        if bad.any():
            i = int(np.argmax(bad))
            raise fields.error(path, f"the sketch is undefined, infinite or not smooth at "
                               f"t = {dense[i]:.4g}; a sketch must be a smooth curve")
        if np.abs(values).max() > limits.MAX_STATE_VALUE:
            raise fields.error(path, f"the sketch leaves the states' range |x| <= "
                               f"{limits.MAX_STATE_VALUE:g}; rescale the problem")


def check_option(key: str, value: Any, *, integer: bool = False) -> None:
    """Check a command-line or keyword override of the field ``key`` (``solver.points``)
    against the file's own rules; the error names the option (``--points``)."""
    if value is None:
        return
    option = "--" + key.split(".")[-1].replace("_", "-")
    why = limits.out_of_range(key, value)
    if why is None and integer and not (isinstance(value, int) and not isinstance(value, bool)):
        why = f"expected a whole number, got {value}"
    if why:
        raise ProblemValueError(why, field=option)


def guard_violated(kind: str, g: np.ndarray) -> np.ndarray:
    """Where a domain guard (:func:`expressions.guards`) sampled along a curve fails:
    ``positive`` needs g > 0, ``nonzero`` needs g away from 0 and no change of sign."""
    bad = ~(g > GUARD_TOL) if kind == "positive" else ~(np.abs(g) > GUARD_TOL)
    if kind == "nonzero":
        bad[1:] |= np.sign(g[1:]) != np.sign(g[:-1])
    return bad


def name_and_description(fields: _Fields, source: str) -> tuple[str, str]:
    """``name:`` (default: the file's stem, :func:`default_name`) and ``description:``."""
    name = _result_name(fields) if "name" in fields.data else default_name(source)
    description = fields.data.get("description", "")
    if not isinstance(description, str):
        raise fields.error("description", "expected a string")
    return name, description


def _result_name(fields: _Fields) -> str:
    """``name:``: a plain file stem (results go to results/NAME.h5)."""
    name = fields.data["name"]
    if not isinstance(name, str) or not _NAME.match(name) or len(name) > NAME_MAX:
        raise fields.error("name", f"`{shorten(name)}` is not a plain file name: use up to "
                           f"{NAME_MAX} letters, digits, `_`, `-` and `.`, not starting with `.`"
                           " (no folders, no `..`)")
    return name


def default_name(source: str | Path) -> str:
    """The result name of a problem file without ``name:``: its stem, made a plain file stem
    (characters other than letters, digits, ``_ - .`` become ``_``)."""
    stem = Path(str(source)).stem
    safe = "".join(c if (c.isalnum() and c.isprintable()) or c in "_-." else "_" for c in stem)
    safe = safe.lstrip(".")[:NAME_MAX]
    return safe or "problem"


def load_problem(path: str | Path) -> Problem:
    """Read and validate the problem file at ``path``.

    Raises
    ------
    ProblemFileError
        The file cannot be read or is not YAML.
    ProblemValueError
        See :func:`problem_from_text`.
    """
    return problem_from_text(read_problem_text(path), display_path(path))


def read_problem_text(path: str | Path) -> str:
    """The text of the problem file at ``path`` (a regular file of at most
    :data:`limits.MAX_FILE_BYTES`, UTF-8); raises :class:`ProblemFileError`."""
    where = display_path(path)
    try:
        # O_NONBLOCK: opening a named pipe must not wait for a writer (it is refused below)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with open(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise ProblemFileError("not a regular file; give a YAML problem file",
                                       source=where)
            data = f.read(limits.MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ProblemFileError("no such file", source=where) from None
    except IsADirectoryError:
        raise ProblemFileError("is a folder; give a YAML problem file", source=where) from None
    except OSError as exc:
        raise ProblemFileError(f"cannot read: {exc.strerror or exc}", source=where) from None
    if len(data) > limits.MAX_FILE_BYTES:
        raise ProblemFileError(f"larger than {limits.MAX_FILE_BYTES // 1024} KiB; a problem file "
                               "is a few KiB of YAML", source=where)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ProblemFileError(f"not UTF-8 text (byte {exc.start})", source=where,
                               line=line) from None
