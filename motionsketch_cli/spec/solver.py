"""The ``solver:`` block as a declarative schema: one row per key, its kind, its range and
its meaning; the defaults are :class:`SolverSettings`' (one place), and a problem's kind
chooses other defaults for a few keys (:func:`defaults`).

:data:`SCHEMA` is what :func:`parse_solver` reads a file's block by, and what the docs'
table of the keys is generated from (``docs/hooks.py``), so that neither can drift from the
code.  Numbers are also held to :data:`limits.RANGES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from motionsketch_cli.errors import shorten
from motionsketch_cli.spec.yaml import Fields

METHODS = ("flow", "steady", "auto")
DISCRETISATIONS = ("chebyshev", "differences")
INTEGRATORS = ("BDF", "Radau")
LANDINGS = ("change", "energy")
NEWTON_TESTS = ("residual", "natural")


@dataclass(frozen=True)
class SolverSettings:
    """How to discretise and integrate the flow (the ``solver:`` block; each key's meaning
    is its row of :data:`SCHEMA`).  These are the defaults of a driftless problem; a system
    with drift and the projector form on holonomic constraints change a few
    (:func:`defaults`)."""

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
    tolerance: float = 1e-6
    descent: bool = False
    fallback: bool = False

    def replace(self, **changes: Any) -> SolverSettings:
        """Return a copy with ``changes`` applied (``None`` values are ignored)."""
        values = {**self.__dict__, **{k: v for k, v in changes.items() if v is not None}}
        return SolverSettings(**values)


@dataclass(frozen=True)
class Option:
    """One key of the ``solver:`` block.

    ``kind``: ``integer`` (a whole number >= ``minimum``; with ``zero`` also 0, which then
    means what ``doc`` says), ``positive`` (a number > 0), ``cap`` (0 or a number > 0),
    ``choice`` (one of ``choices``) or ``flag`` (true or false).
    """

    key: str
    kind: str
    doc: str
    minimum: int = 0
    zero: bool = False
    choices: tuple[str, ...] = ()


#: Every key of the ``solver:`` block, in :class:`SolverSettings`' order.
SCHEMA: tuple[Option, ...] = (
    Option("points", "integer", "grid points in t in [0, 1], ends included: the flow's "
           "method of lines, the differences of a steady solve, and where the results are "
           "reported", minimum=5),
    Option("s_max", "positive", "the flow time the GHF (eq. 9) is integrated to"),
    Option("snapshots", "integer", "curves of the flow stored at evenly spaced s", minimum=2),
    Option("rtol", "positive", "relative tolerance of the implicit integrator in s"),
    Option("atol", "positive", "absolute tolerance of the implicit integrator in s"),
    Option("integrator", "choice", "the implicit integrator in s (scipy's)",
           choices=INTEGRATORS),
    Option("method", "choice", "`flow`: the GHF to s_max; `steady`: its limit s -> oo by "
           "Newton, warm-started by backward-Euler steps of the flow and continued in k; "
           "`auto`: the flow, then a Newton polish at k", choices=METHODS),
    Option("warm_s", "positive", "the steady solve's warm-up: backward-Euler steps of the "
           "flow up to this flow time"),
    Option("warm_k", "positive", "the warm-up runs at k = min(k, warm_k); continuation in k "
           "goes on from there"),
    Option("warm_ds_max", "cap", "the longest warm-up step (0: uncapped; the steps grow 4x)"),
    Option("warm_ds0", "positive", "the warm-up's first step in flow time"),
    Option("newton_test", "choice", "how Newton accepts a step: `residual` (|R|_2 decreases) "
           "or `natural` (Deuflhard's natural monotonicity test)", choices=NEWTON_TESTS),
    Option("landing", "choice", "each landing step takes the least `change` of the controls, "
           "or the controls of least `energy`", choices=LANDINGS),
    Option("landing_points", "integer", "land on this many points from the plan's spline (0: "
           "on the grid's points)", minimum=5, zero=True),
    Option("correct", "flag", "land the extracted controls exactly on the goal (kept beside "
           "the pure GHF controls)"),
    Option("max_steps", "integer", "the flow's step budget", minimum=1),
    Option("discretisation", "choice", "the steady solve's: `chebyshev` (collocation on "
           "Chebyshev nodes) or `differences` (second-order differences on the points)",
           choices=DISCRETISATIONS),
    Option("nodes", "integer", "Chebyshev nodes of the steady solve (0: chosen adaptively "
           "until the plan is resolved)", minimum=4, zero=True),
    Option("tolerance", "positive", "the largest final-state error |x(T) - goal| of the "
           "delivered path (the landed controls' followed path, else the GHF controls') "
           "that counts as reaching the goal; above it the solve ends `missed` (exit 1)"),
    Option("descent", "flag", "begin the steady solve on differences by descending the "
           "discrete action with the flow's implicit steps, each kept where the action falls, "
           "instead of the warm-up (the default from a planner's sketch)"),
    Option("fallback", "flag", "where the steady solve's route does not finish, solve again "
           "by the others in turn -- after the descent the descent on the curve's Hermite path "
           "(a mechanical system's) and the warm-up route, after the warm-up route the "
           "descent -- and deliver the first that does (the default of a system with drift)"),
)
OPTIONS = {option.key: option for option in SCHEMA}
#: The steady solve's defaults for a system with drift (measured, issue 12): Newton from the
#: sketch lands on stationary curves (the dynamic unicycle's line) or fails (the swing-ups);
#: a flow of s = 10 at k = 1e3 in steps of at most 0.2 leaves them.  Where that route's
#: Newton fails, the descent (``fallback``): the planar quadrotor sent 4 m sideways in 2 s
#: lands at 156.8 by the warm-up route (newton_failed), at 119.95 by the descent.
DRIFT_SOLVER = {"warm_s": 10.0, "warm_k": 1000.0, "warm_ds_max": 0.2, "newton_test": "natural",
                "landing": "energy", "discretisation": "differences", "fallback": True}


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




def defaults(*, drifting: bool = False, holonomic_projector: bool = False,
             obstacles: bool = False) -> SolverSettings:
    """The defaults of a problem's kind: a system with drift (:data:`DRIFT_SOLVER`), the
    projector form on holonomic constraints alone (:data:`HOLONOMIC_PROJECTOR_SOLVER`, or
    near obstacles :data:`HOLONOMIC_PROJECTOR_NEAR_OBSTACLES`), else :class:`SolverSettings`'."""
    if drifting:
        return SolverSettings(**DRIFT_SOLVER)
    if holonomic_projector:
        return SolverSettings(**(HOLONOMIC_PROJECTOR_NEAR_OBSTACLES if obstacles
                                 else HOLONOMIC_PROJECTOR_SOLVER))
    return SolverSettings()


def parse_solver(fields: Fields, default: SolverSettings) -> SolverSettings:
    """The file's ``solver:`` block over ``default`` (:func:`defaults`), every key read by its
    row of :data:`SCHEMA`."""
    raw = fields.mapping(fields.data.get("solver"), "solver", tuple(OPTIONS))
    values = {key: option_value(OPTIONS[key], value, fields, f"solver.{key}")
              for key, value in raw.items()}
    return default.replace(**values)


def option_value(option: Option, value: Any, fields: Fields, path: str) -> Any:
    """``value`` of the key ``option`` at ``path``, checked (a located error if not)."""
    if option.kind == "integer":
        if option.zero and _is_zero(value):
            return 0
        return fields.integer(value, path, minimum=option.minimum)
    if option.kind == "choice":
        return fields.choice(value, path, option.choices)
    if option.kind == "flag":
        if not isinstance(value, bool):
            raise fields.error(path, f"expected true or false, got `{shorten(value)}`")
        return value
    if option.kind == "cap":
        number = fields.number(value, path)
        if number < 0:
            raise fields.error(path, f"expected 0 (uncapped) or a positive step, got {value}")
        return number
    return fields.number(value, path, positive=True)


def _is_zero(value: Any) -> bool:
    """The integer 0 (not ``false``, which equals 0 in Python)."""
    return isinstance(value, int) and not isinstance(value, bool) and value == 0

