"""The sections every backend shares: name, state, parameters, start and goal, the sketch,
the metric's barrier and the obstacles in the state's coordinates, with their checks of
meaning (the ends off the constraints' tolerance, the sketch smooth and clear).

Each backend's own section parser (``backends/*/spec.py``) calls these on the
:class:`yaml.Fields` of the file; every error names the field and its line.  Expressions
go through the expression language (:mod:`spec.expressions`): no user text is evaluated.
"""

from __future__ import annotations

import keyword
import re
import unicodedata
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.errors import GeometryError, ProblemError, shorten
from motionsketch_cli.lazy import library
from motionsketch_cli.spec import limits, remembered
from motionsketch_cli.spec.expressions import ExpressionError, guards, literal, parse, plain_number
from motionsketch_cli.spec.obstacles import SHAPES, FrameObstacle, Obstacle, first_entry
from motionsketch_cli.spec.scene import read_scene
from motionsketch_cli.spec.sketch import Sketch
from motionsketch_cli.spec.yaml import Fields

if TYPE_CHECKING:
    import sympy as sp
else:
    sp = library("sympy")

#: Names an expression may use besides the states, the parameters and ``t``: the functions
#: and constants of :mod:`expressions`.
RESERVED = frozenset({
    "sin", "cos", "tan", "cot", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
    "exp", "log", "sqrt", "abs", "Abs", "sign", "pi", "E",
})  # fmt: skip
#: A result name (``name:``) is a plain file stem: letters, digits, ``_ - .``, not starting
#: with a dot, at most this long.
NAME_MAX = 100
_NAME = re.compile(r"[^\W][\w.-]*\Z")
METRIC_KEYS = ("k", "form", "barrier")
BARRIER_KEYS = ("c", "p")
#: Default strength c and power p of the obstacle barrier b = c / g^p.
BARRIER_C, BARRIER_P = 1.0, 2.0
#: The keys every state-space obstacle has beside its shape's own.
OBSTACLE_COMMON = ("type", "coords", "margin")
#: Reserved keys of the `sketch` block (not state names).
SKETCH_KEYS = ("perturb",)
#: Largest |q(x)| accepted at the start and the goal.
CONSTRAINT_TOL = 1e-9
#: The sketch is checked on this many times the grid's points (at least 1001) ...
GUARD_REFINE = 8
#: ... and a guard within this of zero counts as zero (cos(pi/2) is 6e-17 in floating point).
GUARD_TOL = 1e-9
#: Suffix that names a coordinate's velocity in ``state`` (the mechanical form).
VELOCITY_SUFFIX = "_dot"


def parse_expression(
    text: Any, names: Mapping[str, Any], fields: Fields, path: str
) -> sp.Expr:
    """Parse one expression of the language of :mod:`expressions` (no Python evaluated).

    Numbers from YAML are taken as they are.  Anything outside the language (an
    unknown symbol or function, an attribute, a string, a list), too large or
    undefined (a division by zero) is an error naming ``path`` and the piece.
    """
    try:
        return parse(text, names)
    except ExpressionError as exc:
        raise fields.error(path, exc.message) from None


def constant(expr: sp.Expr, fields: Fields, path: str, what: str = "expected a constant"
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


def state_entries(fields: Fields, key: str, raw: Any, names: Sequence[str],
                  what: str = "values") -> list[tuple[str, Any]] | None:
    """(path, entry) of each state in field ``key``'s ``raw``: a list in the states' order, or
    a mapping from their names (located errors: a length, a name that is no state, a state
    left out); None where ``raw`` is neither."""
    n, names = len(names), list(names)
    if isinstance(raw, list):
        if len(raw) != n:
            raise fields.error(key, f"expected {n} {what} (state is {names}), got {len(raw)}")
        return [(f"{key}[{i}]", value) for i, value in enumerate(raw)]
    if not isinstance(raw, dict):
        return None
    extra = [k for k in raw if k not in names]
    if extra:
        raise fields.error(f"{key}.{extra[0]}", f"`{shorten(extra[0])}` is not a state; "
                           f"state is {names}")
    missing = [nm for nm in names if nm not in raw]
    if missing:
        raise fields.error(key, f"expected {n} {what} (state is {names}), "
                           f"missing `{missing[0]}`")
    return [(f"{key}.{nm}", raw[nm]) for nm in names]


def value_of(fields: Fields, value: Any, path: str, params: Mapping[str, Any]) -> float:
    """The finite real value of the constant expression (or number) ``value`` at ``path``: a
    number as YAML gives it without sympy (:func:`expressions.literal`, the same float),
    text through :func:`parse_expression` and :func:`constant` (or, without ``params``, as
    kept by :mod:`spec.remembered` from an earlier run)."""
    if plain_number(value):
        try:
            return literal(value, str(value))
        except ExpressionError as exc:
            raise fields.error(path, exc.message) from None
    text = value if isinstance(value, str) and not params else None  # (as remembered)
    kept = None if text is None else remembered.lookup(text)
    if kept is not None:  # (inside remembering(): the value sympy gave this text before)
        return kept
    result = constant(parse_expression(value, params, fields, path), fields, path)
    if text is not None:
        remembered.remember(text, result)
    return result


def check_name(fields: Fields, name: Any, path: str, what: str) -> str:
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


def state_symbols(fields: Fields) -> tuple[sp.Symbol, ...]:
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
        check_name(fields, name, path, "variable")
        if name in names:
            raise fields.error(path, f"`{name}` appears twice in `state`")
        names.append(name)
    return tuple(sp.Symbol(n, real=True) for n in names)


def parameter_values(fields: Fields, state: tuple[sp.Symbol, ...]) -> dict[str, sp.Expr]:
    raw = fields.mapping(fields.data.get("parameters"), "parameters", None)
    state_names = {s.name for s in state}
    values: dict[str, sp.Expr] = {}
    for name, value in raw.items():
        path = f"parameters.{name}"
        check_name(fields, name, path, "parameter")
        if name in state_names:
            raise fields.error(path, f"`{name}` is a state; a parameter needs a name of its own")
        expr = parse_expression(value, values, fields, path)
        constant(expr, fields, path, "a parameter must be a constant")
        values[name] = expr
    return values


def point(
    fields: Fields, key: str, state: Sequence[str | sp.Symbol], params: Mapping[str, sp.Expr],
    raw: Any = None,
) -> np.ndarray:
    """The state values of field ``key`` (a list in the order of ``state``, or a mapping from
    its names), from ``raw`` where given (a nested field: a pose's ``seed``), else from the
    file's top-level ``key``; ``state`` the states' names, or their sympy symbols (sympy is
    needed only for a value given as text)."""
    raw = fields.data.get(key) if raw is None else raw
    if raw is None:
        raise fields.error(key, f"missing key `{key}`: give a value for every state")
    names = [str(s) for s in state]  # (a symbol's text is its name)
    entries = state_entries(fields, key, raw, names)
    if entries is None:
        raise fields.error(key, f"expected a mapping from state names to values, got "
                           f"`{shorten(raw)}`")
    out = np.empty(len(names))
    for i, (path, value) in enumerate(entries):
        out[i] = value_of(fields, value, path, params)
        if abs(out[i]) > limits.MAX_STATE_VALUE:
            raise fields.error(path, f"{out[i]:g} is beyond the states' range "
                               f"|x| <= {limits.MAX_STATE_VALUE:g}; rescale the problem")
    return out


def sketch_expressions(
    fields: Fields, state: tuple[sp.Symbol, ...], params: Mapping[str, sp.Expr],
    start: np.ndarray, goal: np.ndarray, horizon: float = 1.0,
    default: tuple[sp.Expr, ...] | None = None, extra_keys: tuple[str, ...] = (),
) -> tuple[sp.Expr, ...]:
    """The sketch in t in [0, 1] (the horizon's fraction) from the file's, in t in [0, T];
    coordinates it leaves out follow ``default`` (in [0, 1]), else the straight line
    (``extra_keys``: a backend's own keys of the section, read by it)."""
    names = [s.name for s in state]
    raw = fields.mapping(fields.data.get("sketch"), "sketch",
                         tuple(names) + SKETCH_KEYS + extra_keys)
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
            value = constant(expr.subs(t, end), fields, path)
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


def numbers(fields: Fields, raw: Any, path: str, size: int,
             params: Mapping[str, sp.Expr]) -> np.ndarray:
    if not isinstance(raw, list) or len(raw) != size:
        raise fields.error(path, f"expected a list of {size} numbers (one per coordinate), "
                           f"got `{shorten(raw)}`")
    out = np.empty(size)
    for i, value in enumerate(raw):
        out[i] = value_of(fields, value, f"{path}[{i}]", params)
        if abs(out[i]) > limits.MAX_STATE_VALUE:
            raise fields.error(f"{path}[{i}]", f"{out[i]:g} is beyond the states' range "
                               f"|x| <= {limits.MAX_STATE_VALUE:g}")
    return out


def barrier_parameters(fields: Fields, metric: dict, extra_keys: tuple[str, ...] = ()
                       ) -> tuple[float, float]:
    """``metric.barrier``: (c, p) of the obstacles' barrier b = c / g^p (``extra_keys``: a
    backend's own keys of the section, read by it)."""
    barrier = fields.mapping(metric.get("barrier"), "metric.barrier", BARRIER_KEYS + extra_keys)
    c = fields.number(barrier.get("c", BARRIER_C), "metric.barrier.c")
    p = fields.number(barrier.get("p", BARRIER_P), "metric.barrier.p", positive=True)
    if c < 0:
        raise fields.error("metric.barrier.c", f"expected c >= 0, got {c:g}")
    return c, p


#: Where each obstacle was given: the Fields of its file and its path there (a scene's
#: obstacles are located in the scene file).
Places = Sequence[tuple[Fields, str]]


def place_name(fields: Fields, where: tuple[Fields, str]) -> str:
    """An obstacle's name in a message: its path, and its file where that is a scene."""
    own, path = where
    return f"`{path}`" if own is fields else f"`{path}` of the scene {own.source}"


def check_ends_clear(fields: Fields, obstacles: tuple[Obstacle, ...], start: np.ndarray,
                     goal: np.ndarray, places: Places | None = None) -> None:
    """The start and the goal outside every obstacle (located where each was given)."""
    for j, obstacle in enumerate(obstacles):
        own, path = places[j] if places else (fields, f"obstacles[{j}]")
        for key, point in (("start", start), ("goal", goal)):
            gap = float(obstacle.clearance(point))
            if gap <= 0:
                raise own.error(path, f"`{key}` lies inside this "
                                f"{obstacle.label} (clearance {gap:.3g}); move one")


def guard_violated(kind: str, g: np.ndarray) -> np.ndarray:
    """Where a domain guard (:func:`expressions.guards`) sampled along a curve fails:
    ``positive`` needs g > 0, ``nonzero`` needs g away from 0 and no change of sign."""
    bad = ~(g > GUARD_TOL) if kind == "positive" else ~(np.abs(g) > GUARD_TOL)
    if kind == "nonzero":
        bad[1:] |= np.sign(g[1:]) != np.sign(g[:-1])
    return bad


def guard_failure(guards: Sequence[tuple[str, str, str]], values: np.ndarray,
                  sketch: Sketch, dense: np.ndarray, source: str,
                  lines: Mapping[str, int]) -> ProblemError | None:
    """The error of the first domain guard (path, kind, what) whose ``values`` (len(dense),
    len(guards)) on the ``sketch`` at the times ``dense`` fail (:func:`guard_violated`),
    naming its field and the t; None where all hold."""
    for j, (path, kind, what) in enumerate(guards):
        bad = guard_violated(kind, values[:, j])
        if bad.any():
            i = int(np.argmax(bad))
            x = np.round(sketch(dense[i:i + 1])[0], 6).tolist()
            return GeometryError(f"{what} on the sketch at t={dense[i]:.4g} (x = {x}); change "
                                 "the sketch or the expression", source=source, field=path,
                                 line=lines.get(path))
    return None


def name_and_description(fields: Fields, source: str) -> tuple[str, str]:
    """``name:`` (default: the file's stem, :func:`default_name`) and ``description:``."""
    name = result_name(fields) if "name" in fields.data else default_name(source)
    description = fields.data.get("description", "")
    if not isinstance(description, str):
        raise fields.error("description", "expected a string")
    return name, description


def result_name(fields: Fields) -> str:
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


def metric_k(fields: Fields, metric: dict) -> float:
    """``metric.k`` (default 300)."""
    return fields.number(metric.get("k", 300), "metric.k", positive=True)


def obstacles(fields: Fields, names: Sequence[str], params: Mapping[str, Any]
              ) -> tuple[Obstacle, ...]:
    """``obstacles`` and those of ``scene``: shapes in the state's coordinates
    (:data:`obstacles.SHAPES`)."""
    return located_obstacles(fields, names, params)[0]


def listed_obstacles(fields: Fields) -> tuple[list[tuple[Fields, str, Any]], Any]:
    """The items of ``obstacles`` and of the ``scene`` file (:mod:`spec.scene`), each with
    the file's fields and its path there, at most :data:`limits.MAX_OBSTACLES` of them; and
    the scene (None without one).  Every backend reads its obstacles from these."""
    raw = fields.data.get("obstacles") or []
    if not isinstance(raw, list):
        raise fields.error("obstacles", "expected a list of obstacles")
    listed = [(fields, f"obstacles[{j}]", item) for j, item in enumerate(raw)]
    scene = read_scene(fields)
    if scene is not None:
        listed += [(scene.fields, path, item) for path, item in scene.items]
    too_many(fields, listed)
    return listed, scene


def located_obstacles(fields: Fields, names: Sequence[str], params: Mapping[str, Any]
                      ) -> tuple[tuple[Obstacle, ...], Places]:
    """:func:`obstacles` and where each was given (:data:`Places`)."""
    listed, scene = listed_obstacles(fields)
    if scene is not None:
        if scene.moveit:
            raise fields.error("scene", "a MoveIt scene is in the world's x, y, z: only a "
                               "robot problem reads one; give `obstacles:` with `coords`")
        if scene.frames is not None:
            raise scene.frames_at[0].error(scene.frames_at[1], "`frames` are a robot "
                                           "problem's; this one's obstacles have `coords`")
    out = tuple(_obstacle(own, item, path, list(names), params) for own, path, item in listed)
    return out, [(own, path) for own, path, _ in listed]


def _obstacle(fields: Fields, item: Any, path: str, names: list[str],
              params: Mapping[str, Any]) -> Obstacle:
    """One obstacle in the state's coordinates from its item at ``path``."""
    item = fields.mapping(item, path, None)
    kind = fields.choice(item.get("type"), f"{path}.type", tuple(SHAPES))
    shape = SHAPES[kind]
    fields.mapping(item, path, OBSTACLE_COMMON[:2] + shape.file_keys() + OBSTACLE_COMMON[2:])
    coords = item.get("coords")
    if not isinstance(coords, list) or not coords:
        raise fields.error(f"{path}.coords", "expected a list of state names, e.g. [x, y]")
    for i, c in enumerate(coords):
        if not isinstance(c, str) or c not in names:
            raise fields.error(f"{path}.coords[{i}]", f"`{shorten(c)}` is not a state; "
                               f"state is {names}")
        if c in coords[:i]:
            raise fields.error(f"{path}.coords[{i}]", f"`{c}` appears twice")
    numbers_of = shape.parse(item, path, len(coords), *shape_readers(fields, params))
    margin = fields.number(item.get("margin", 0.0), f"{path}.margin")
    if not 0 <= margin <= limits.MAX_STATE_VALUE:
        raise fields.error(f"{path}.margin", f"expected a margin from 0 to "
                           f"{limits.MAX_STATE_VALUE:g}, got {margin:g}")
    return shape(coords=tuple(names.index(c) for c in coords), coord_names=tuple(coords),
                 margin=margin, **numbers_of)


def too_many(fields: Fields, raw: list) -> None:
    """Refuse more than :data:`limits.MAX_OBSTACLES` obstacles."""
    if len(raw) > limits.MAX_OBSTACLES:
        raise fields.error("obstacles", f"{len(raw)} obstacles; at most "
                           f"{limits.MAX_OBSTACLES} are accepted (merge some into boxes)")


def shape_readers(fields: Fields, params: Mapping[str, Any]) -> tuple:
    """The (vector, scalar, error) readers an obstacle shape parses its numbers with
    (:meth:`obstacles.Obstacle.parse`): constants within the states' range."""
    def scalar(raw: Any, path: str) -> float:
        value = fields.number(raw, path, positive=True)
        if value > limits.MAX_STATE_VALUE:
            raise fields.error(path, f"{value:g} is beyond the states' range "
                               f"|x| <= {limits.MAX_STATE_VALUE:g}")
        return value

    return (lambda raw, path, size: numbers(fields, raw, path, size, params), scalar,
            fields.error)


def check_sketch_clear(fields: Fields, obstacles: Sequence[Obstacle | FrameObstacle],
                       sketch: Sketch, points: int, places: Places | None = None) -> None:
    """The sketch outside every obstacle, on at least 1001 points."""
    if not obstacles:
        return
    t = np.linspace(0.0, 1.0, max(points, 1001))
    hit = first_entry(obstacles, sketch(t), t)
    if hit:
        j, where = hit
        name = place_name(fields, places[j]) if places else f"`obstacles[{j}]`"
        raise fields.error("sketch", f"the sketch enters {name} "
                           f"({obstacles[j].label}) at t = {where:.4g}; a sketch must "
                           "avoid the obstacles: bend it around them")


def check_sketch(fields: Fields, names: Sequence[str], expressions: Sequence[Any],
                 points: int) -> None:
    """The sketch defined, finite and smooth at 8x the grid's points (no 1/(t - 1/2))."""
    t = sp.Symbol("t", real=True)
    dense = np.linspace(0.0, 1.0, GUARD_REFINE * (max(points, 1001) - 1) + 1)
    for name, expr in zip(names, expressions, strict=True):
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


def sketch(fields: Fields, names: Sequence[str], expressions: Sequence[Any], points: int
           ) -> Sketch:
    """The :class:`sketch.Sketch` of the checked ``expressions`` (:func:`check_sketch`)."""
    check_sketch(fields, names, expressions, points)
    return Sketch.from_expressions(expressions)


def velocity_names(coordinates: Sequence[str]) -> list[str]:
    """The names of the coordinates' velocities in the state (``q`` -> ``q_dot``)."""
    return [f"{name}{VELOCITY_SUFFIX}" for name in coordinates]


def consistent_sketch(start: np.ndarray, goal: np.ndarray, n_q: int, horizon: float
                      ) -> tuple[sp.Expr, ...]:
    """The default sketch of a mechanical problem, in t in [0, 1] (the horizon's fraction):
    the coordinates on the cosine blend q0 + (q1 - q0)(1 - cos pi t)/2 (plus Hermite terms
    for non-zero end velocities) and the velocities its time derivative.  A straight line
    in the whole state has qd != v everywhere (measured: Newton then finds poor stationary
    curves)."""
    t = sp.Symbol("t", real=True)
    T = sp.Float(horizon)
    blend = (1 - sp.cos(sp.pi * t)) / 2
    h10, h11 = t**3 - 2 * t**2 + t, t**3 - t**2  # slope 1 at t = 0, resp. t = 1
    q = [sp.Float(a) + sp.Float(b - a) * blend + T * (sp.Float(c) * h10 + sp.Float(d) * h11)
         for a, b, c, d in zip(start[:n_q], goal[:n_q], start[n_q:], goal[n_q:], strict=True)]
    return tuple(q + [sp.diff(e, t) / T for e in q])
