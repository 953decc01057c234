"""Controls from the planned curve (eq. 13) and the path they really produce.

* u(t) = F_f^+(v) v_t with F_f^+ = (F_f^T F_f)^-1 F_f^T (eq. 13), or the admissible
  velocity P(v) v_t of the projected system (:mod:`systems`), v_t by second-order
  differences on the grid (or exactly, from a Chebyshev plan's polynomial).
* The followed path: the control system (xdot = F_f(x) u, eq. 1, or P(x) u) integrated
  from the start with u interpolated by a cubic spline, at tight tolerances (DOP853,
  :mod:`integrators.dop853`, rtol 1e-10) -- or, for a system with drift, on the controls'
  knots (below).
* The error table of the result (:mod:`table`).

The followed path of controls given on knots (a system with drift): RK4 aligned with the
knots, refined and extrapolated (numpy only).  Controls on a grid reach the robot as their
cubic spline, whose third derivative jumps at every knot.  An adaptive integrator stepping
across the knots meets that jump inside its steps, its error estimate is wrong there, and
on an unstable system the error it leaves is amplified by the system itself: the double
pendulum's landed controls (3200 knots) replayed by DOP853 miss the goal by 1.3e-5 at rtol
1e-13 and by 2.2e-5 at 2.2e-14, while their exact end is 8.2e-6 from it.  Here every step
stays inside one knot interval, where the spline is a cubic and x is smooth, so that RK4
keeps its order:

    x_{j+1} = RK4 in l substeps of h_j / l over [t_j, t_{j+1}],  l = 1, 2, 4, ...,

the levels run side by side (one evaluation of f for all of them at once), and at every
knot the two finest are extrapolated (Richardson: the error of RK4 is c h^4 + O(h^5)),

    R_l = x_l + (x_l - x_{l/2}) / 15,

with |R_finest - R_next| as the estimate of the error left.  The landing of such a system
takes extrapolated steps as well (:func:`landing.correct_controls` with ``extrapolate``):
the exact end of its controls, which this measures, is then the goal to O(h^5).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from motionsketch_cli.controls.knots import Knots, dense_path, dense_times, knots_of
from motionsketch_cli.controls.table import ErrorTable, error_table, velocity
from motionsketch_cli.discretise import chebyshev
from motionsketch_cli.integrators.dop853 import dop853
from motionsketch_cli.model.base import Model
from motionsketch_cli.spec.obstacles import FrameObstacle, Obstacle
from motionsketch_cli.splines import CubicSpline
from motionsketch_cli.systems import ControlSystem


@dataclass(frozen=True)
class Controls:
    """The extracted controls, the followed path and its error table.

    Attributes
    ----------
    t : ndarray, shape (N,)
    u : ndarray, shape (N, p)
    names : tuple of str, length p
    followed : ndarray, shape (N, n)
        The state obtained by integrating the controls from the start.
    planned : ndarray, shape (N, n)
    errors : ErrorTable
    integration_message : str
    knots : Knots or None
        The control as it was integrated (a function of t: :mod:`knots`), None where it
        is not reproducible from values.
    """

    t: np.ndarray
    u: np.ndarray
    names: tuple[str, ...]
    followed: np.ndarray
    planned: np.ndarray
    errors: ErrorTable
    integration_message: str
    knots: Knots | None = None


def extract_controls(system: ControlSystem, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The controls of the curve ``v``, shape (N, p): u = F_f^+(v) v_t (eq. 13) or P(v) v_t."""
    return system.controls(v, velocity(v, t))


#: The followed-path integration gives up after this many evaluations of xdot (controls of a
#: failed plan can be wild enough to make DOP853 crawl for minutes).
MAX_EVALUATIONS = 200_000


class _TooRough(Exception):
    pass


def follow(
    system: ControlSystem, t: np.ndarray, u: np.ndarray | Callable[[float], np.ndarray],
    start: np.ndarray, *, rtol: float = 1e-10, atol: float = 1e-12,
) -> tuple[np.ndarray, str]:
    """Integrate xdot = f(x, u(t)) (eq. 1) from ``start``; returns (x on t, message).

    ``u`` is the controls on ``t`` (interpolated by a cubic spline) or a function of t
    (the polynomial of a Chebyshev plan, evaluated exactly).  Where xdot = u whatever x
    (``system.state_free``: a robot in joint space), x is the start plus the control's
    integral, exact for a spline or a Chebyshev polynomial (DOP853 at rtol 1e-10 left a few
    1e-8 on a planner's path through a scene, where the integral lands to 1e-15)."""
    control = u if callable(u) else CubicSpline(t, u, axis=0)
    if system.state_free:
        integral = _integral(control, np.asarray(t, dtype=float))
        if integral is not None:
            x = np.asarray(start, dtype=float) + integral
            if np.isfinite(x).all():
                return x, "ok: xdot = u, integrated exactly"
            return x, "integration of the controls failed: the state left the finite numbers"

    evaluations = 0
    n = len(start)

    def xdot(s: float, x: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        evaluations += 1
        if evaluations > MAX_EVALUATIONS:
            raise _TooRough
        return system.velocity(x, control(s))

    try:
        sol = dop853(xdot, np.asarray(t, dtype=float), np.asarray(start, float), rtol=rtol,
                     atol=atol)
    except _TooRough:
        size = np.abs(u).max() if not callable(u) else np.abs(control(t)).max()
        return (np.full((len(t), n), np.nan),
                f"integration of the controls stopped after {MAX_EVALUATIONS} evaluations: "
                f"the controls are too rough (max |u| = {size:.3g})")
    y = sol.y
    if not sol.success or len(y) != len(t) or not np.isfinite(y).all():
        x = np.full((len(t), n), np.nan)
        x[: len(y)] = y
        return x, f"integration of the controls failed: {sol.message}"
    return y, "ok"


def _integral(control: Any, t: np.ndarray) -> np.ndarray | None:
    """int_(t_0)^t u of a cubic spline or a Chebyshev plan's polynomial at the times t
    (len(t), p), exactly; None for another function of t."""
    if isinstance(control, CubicSpline):
        antiderivative = control.antiderivative()
        return antiderivative(t) - antiderivative(t[0])
    if isinstance(control, chebyshev.Polynomial):  # u = sum a_k T_k(x), x = 1 - 2t
        a = chebyshev.coefficients(control.values)
        x = 1.0 - 2.0 * t
        series = [np.polynomial.Chebyshev(a[:, j]).integ() for j in range(a.shape[1])]
        return np.stack([-(c(x) - c(x[0])) / 2 for c in series], axis=1)
    return None


#: The followed path's tolerances for a system with drift whose controls are a smooth function
#: (a Chebyshev plan's polynomial; a spline is integrated on its knots, :func:`replay`): open-loop
#: controls of an unstable system amplify the integrator's own error, so the independent check
#: integrates tighter there.
DRIFT_RTOL, DRIFT_ATOL = 1e-13, 1e-15


def follow_tolerances(model: Model) -> dict[str, float]:
    """The tolerances :func:`follow` checks a plan with: its defaults, or DRIFT_RTOL and
    DRIFT_ATOL for a system with drift."""
    if model.has_drift:
        return {"rtol": DRIFT_RTOL, "atol": DRIFT_ATOL}
    return {}


#: Substeps per knot interval of the replay's levels (the check of a landed plan).
LEVELS = (1, 2, 4)


def follow_controls(system: ControlSystem, model: Model, t: np.ndarray,
                    control: np.ndarray | Callable[[np.ndarray], np.ndarray],
                    start: np.ndarray, levels: tuple[int, ...] = LEVELS
                    ) -> tuple[np.ndarray, str, float | None]:
    """The followed path of ``control`` (values on ``t``, a cubic spline, or a smooth
    function of t) from ``start``: (x on t, message, estimated error or None).

    A system with drift whose controls are a spline is integrated on the spline's knots
    (:func:`replay`: RK4 in ``levels`` substeps per knot interval, 1, 2 and 4, extrapolated,
    with an error estimate), because an unstable system amplifies what an adaptive
    integrator stepping across the knots gets wrong (:func:`replay`); everything else by
    :func:`follow` (DOP853) at :func:`follow_tolerances`.
    """
    smooth = callable(control) and not isinstance(control, CubicSpline)
    if smooth or not model.has_drift:
        return (*follow(system, t, control, start, **follow_tolerances(model)), None)
    spline = knot_spline(control, t)
    steps, at = steps_through(spline.x, t)
    run = replay(system, steps, spline, start, levels)
    if not run.finite:
        return (np.full((len(t), system.n), np.nan),
                "integration of the controls failed: the state left the finite numbers", None)
    levels = "/".join(map(str, run.levels))
    return (run.extrapolated[at], f"ok: RK4 on the controls' {len(spline.x)} knots, "
            f"extrapolated from {levels} substeps, estimated error {run.error:.1e}", run.error)


def controls_of(
    system: ControlSystem, model: Model, v: np.ndarray, t: np.ndarray, u: np.ndarray,
    followed: np.ndarray, message: str = "ok", *, k: float,
    obstacles: Sequence[Obstacle | FrameObstacle] = (), integration_error: float | None = None,
    horizon: float = 1.0, control: Any = None, plan: ErrorTable | None = None,
) -> Controls:
    """Bundle controls ``u`` of the plan ``v`` with their followed path and error table.

    ``control`` is what was integrated (default: ``u`` on ``t``, as a spline), kept as its
    knots; the clearance is measured between the grid points too (:func:`knots.dense_path`).
    ``plan``: the error table of other controls of the same plan, whose plan's numbers are
    the same (:func:`table.error_table`)."""
    checked = obstacles or model.self_clearance is not None
    dense = dense_path(system, t, followed, u) if checked else None
    knots = knots_of(u if control is None else control, t)
    between = (knots.control()(dense_times(knots.t))
               if knots is not None and model.control_limits is not None else None)
    errors = error_table(model, t, v, followed, u, k=k, goal=v[-1], obstacles=obstacles,
                         horizon=horizon, followed_dense=dense, plan=plan,
                         controls_dense=between)
    return Controls(t=t, u=u, names=system.names, followed=followed, planned=v,
                    errors=replace(errors, integration_error=integration_error),
                    integration_message=message, knots=knots)


def controls_for(system: ControlSystem, model: Model, v: np.ndarray, t: np.ndarray, *,
                 k: float, obstacles: Sequence[Obstacle | FrameObstacle] = (),
                 horizon: float = 1.0,
                 exact: Callable[[np.ndarray | float], tuple[np.ndarray, np.ndarray]] | None = None
                 ) -> Controls:
    """Extract the controls of the planned curve ``v`` (whose ends are the start and the
    goal), follow them from the start, and measure the errors.

    ``exact(t)``, where the plan is a polynomial (a Chebyshev solve), gives the plan and its
    velocity at any t (an array, or a float): the controls are then u = F_f^+(v) v_t with
    the exact v_t, and the followed path integrates them as a function of t (their
    Chebyshev interpolant resolved to 1e-14, :func:`chebyshev.resolved_polynomial`)
    instead of a spline of their values."""
    if exact is None:
        u = extract_controls(system, v, t)
        followed, message, error = follow_controls(system, model, t, u, v[0])
    else:
        u = system.controls(*exact(t))

        def control(s: float | np.ndarray) -> np.ndarray:
            if np.ndim(s):
                return system.controls(*exact(s))
            x, x_t = exact(s)
            return system.controls(x[None], x_t[None])[0]

        # u(t) is smooth: its interpolant to 1e-14 costs one evaluation a call instead of a
        # solve (falls back to the exact controls where 257 nodes do not resolve it)
        applied = chebyshev.resolved_polynomial(control) or control
        followed, message, error = follow_controls(system, model, t, applied, v[0])
        return controls_of(system, model, v, t, u, followed, message, k=k,
                           obstacles=obstacles, horizon=horizon, integration_error=error,
                           control=applied)
    return controls_of(system, model, v, t, u, followed, message, k=k, obstacles=obstacles,
                       horizon=horizon,
                       integration_error=error)


# --------------------------------------------------------------------------- on the knots


@dataclass(frozen=True)
class Replay:
    """The states at the knots of controls integrated level by level.

    Attributes
    ----------
    x : ndarray, shape (L, J + 1, n)
        The path at the knots for each level (substeps ``levels``), from the start.
    levels : tuple of int
    finite : bool
        Whether the finest level stayed finite (a coarser one may not: RK4's stability
        bound is on h |lambda|, and a stiff direction breaks the largest steps first).
    """

    x: np.ndarray
    levels: tuple[int, ...]
    finite: bool

    def _usable(self) -> int:
        """How many of the finest levels are finite throughout (0 to L)."""
        count = 0
        for x in self.x[::-1]:
            if not np.isfinite(x).all():
                break
            count += 1
        return count

    @property
    def extrapolated(self) -> np.ndarray:
        """The two finest levels extrapolated at every knot (the finest alone where the one
        below it is not finite, or with one level)."""
        if self._usable() < 2:
            return self.x[-1]
        return self.x[-1] + (self.x[-1] - self.x[-2]) / 15

    @property
    def error(self) -> float:
        """Estimated error of :attr:`extrapolated` at the knots: its distance from the
        extrapolation one level coarser, or with two usable levels the finest level's own
        RK4 estimate |x_f - x_{f/2}| / 15; NaN with one."""
        usable = self._usable()
        if usable < 2:
            return float("nan")
        if usable < 3:
            return float(np.abs(self.x[-1] - self.x[-2]).max() / 15)
        coarser = self.x[-2] + (self.x[-2] - self.x[-3]) / 15
        return float(np.abs(self.extrapolated - coarser).max())


def rk4_step(system: ControlSystem, h: float | np.ndarray, x: np.ndarray, u0: np.ndarray,
             um: np.ndarray, u1: np.ndarray) -> np.ndarray:
    """One RK4 step of xdot = f(x, u) from every row of x (no Jacobian); ``h`` a number or
    a column of steps, one per row."""
    k1 = system.velocity(x, u0)
    k2 = system.velocity(x + 0.5 * h * k1, um)
    k3 = system.velocity(x + 0.5 * h * k2, um)
    k4 = system.velocity(x + h * k3, u1)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def replay(system: ControlSystem, knots: np.ndarray, control: Callable[[np.ndarray], np.ndarray],
           start: np.ndarray, levels: tuple[int, ...] = LEVELS) -> Replay:
    """Integrate xdot = f(x, u(t)) from ``start`` over ``knots`` at every level of
    ``levels`` (substeps per knot interval, each a multiple of the one before).

    ``knots`` are the spline's knots, or any refinement of them (:func:`steps_through`:
    with the times the path is wanted at, which it then holds exactly).

    ``control`` is evaluated once, vectorised, at every stage time of the finest level;
    the loop runs over the knot intervals and the finest substeps, each stage one batched
    evaluation of f for the levels that step there.
    """
    knots = np.asarray(knots, dtype=float)
    start = np.asarray(start, dtype=float)
    S = levels[-1]
    if any(S % level for level in levels):
        raise ValueError(f"the levels {levels} must divide the finest")
    J, n, L = len(knots) - 1, len(start), len(levels)
    h = np.diff(knots)
    # stage times: 2S points in every interval (fine unit h_j / 2S), then the last knot
    times = np.append((knots[:-1, None] + h[:, None] * np.arange(2 * S) / (2 * S)).ravel(),
                      knots[-1])
    U = np.asarray(control(times), dtype=float)
    U = U.reshape(len(times), -1)
    stride = np.array([S // level for level in levels])  # fine substeps per level's step
    native = system.native_replay
    if native is not None:  # the same loop in C (:mod:`native.replay`)
        x, finite = native.replay(h, U, S, stride, start)
        return Replay(x=x, levels=tuple(levels), finite=finite)
    x = np.empty((L, J + 1, n))
    x[:, 0] = start
    X = np.tile(start, (L, 1))
    # the levels stepping at each finest substep i, and their step in fine units
    stepping = [np.flatnonzero(i % stride == 0) for i in range(S)]
    finite = True
    with np.errstate(all="ignore"):
        for j in range(J):
            base = 2 * S * j
            for i in range(S):
                rows = stepping[i]
                w = stride[rows]
                H = (h[j] / S * w)[:, None]
                o = base + 2 * i
                X[rows] = rk4_step(system, H, X[rows], U[np.full(len(rows), o)], U[o + w],
                                   U[o + 2 * w])
            x[:, j + 1] = X
            if not np.isfinite(X[-1]).all():  # the finest level: nothing more to learn
                x[:, j + 2:] = np.nan
                finite = False
                break
    return Replay(x=x, levels=tuple(levels), finite=finite)


def knot_spline(control: np.ndarray | CubicSpline, t: np.ndarray) -> CubicSpline:
    """The spline a system with drift's controls are replayed on: ``control`` itself, or
    the cubic spline through its values on ``t``."""
    return control if isinstance(control, CubicSpline) else CubicSpline(t, control, axis=0)


#: The change of the start, in units of its size, by which :func:`rounding_floor` measures
#: what the path does to rounding: a few units in float64's last place, in each of NUDGES
#: directions of random signs (fixed: the same floor every run), the largest change kept --
#: one direction may lie near a stable one (an upright pendulum's (1, -1)).
ROUNDING, NUDGES = 4 * float(np.finfo(float).eps), 2


def rounding_floor(system: ControlSystem, spline: CubicSpline, t: np.ndarray,
                   start: np.ndarray, level: int = LEVELS[-1]) -> tuple[float, float]:
    """What rounding alone does to the end of the replay of ``spline`` from ``start`` in
    ``level`` substeps a knot interval (the replay's finest): (at the start, all steps').

    At the start: the end's change (replayed in one substep a knot interval) where the start
    moves by :data:`ROUNDING` (1 + |x_0|) in :data:`NUDGES` directions of random signs, the
    largest (one direction may lie near a stable one: an upright pendulum's (1, -1)), per
    unit in the last place -- at least a unit in the last place of the end: what one
    rounding at the start does, which no replay avoids.  All steps': each rounds by about
    as much, independently, their sum a random walk, sqrt(steps) times the first (the steps
    late in the path are amplified less than the start: an estimate from above).  An
    unstable open-loop path amplifies so (PHLAME's four-link swing-up over 2 s: about 1e8)
    that no replay in float64 vouches for its end below the first: replays of that
    swing-up's landed torques in 1 to 16 substeps on 51200 knots end 7e-8 to 4.7e-6 from
    the goal; here 5e-8 at the start, 2e-5 over all steps (30 times that scatter at 4
    substeps).  Infinite where a path leaves the finite numbers."""
    knots, _ = steps_through(spline.x, t)
    directions = np.random.default_rng(0).choice([-1.0, 1.0], size=(NUDGES, len(start)))
    nudges = ROUNDING * (1.0 + np.abs(start)) * directions
    ends = [replay(system, knots, spline, x0, (1,)) for x0 in (start, *(start + nudges))]
    if not all(run.finite for run in ends):
        return math.inf, math.inf
    eps, end = float(np.finfo(float).eps), ends[0].x[-1, -1]
    moved = max(float(np.abs(run.x[-1, -1] - end).max()) for run in ends[1:])
    first = max(moved * eps / ROUNDING, eps * float(np.abs(end).max()))
    return first, first * math.sqrt(level * (len(knots) - 1))


def steps_through(knots: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The knots refined by the times ``t`` (those within 1e-12 of a knot merged into it),
    and the index of each time in them: :func:`replay` on the refinement keeps the spline
    one cubic per step and gives the path at ``t`` itself, not interpolated."""
    merged = np.union1d(knots, t)
    keep = np.append(True, np.diff(merged) > 1e-12 * max(1.0, float(np.ptp(merged))))
    merged = merged[keep]
    index = np.clip(np.searchsorted(merged, t), 0, len(merged) - 1)
    below = np.clip(index - 1, 0, None)
    index = np.where(np.abs(merged[below] - t) < np.abs(merged[index] - t), below, index)
    return merged, index
