"""Controls from the planned curve (eq. 13), the path they really produce, and its errors.

* u(t) = F_f^+(v) v_t with F_f^+ = (F_f^T F_f)^-1 F_f^T (eq. 13), or the admissible
  velocity P(v) v_t of the projected system (:mod:`systems`), v_t by
  second-order finite differences on the grid.
* The followed path: the control system (xdot = F_f(x) u, eq. 1, or P(x) u)
  integrated from the start with u interpolated by a cubic spline, at tight
  tolerances (DOP853, rtol 1e-10).
* The error table (the seed's Table II): per coordinate, the mean over t of
  |followed - planned|; plus the final-state error, admissibility and
  constraint residuals, the length (eq. 5) and the control energy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy.integrate import simpson, solve_ivp, trapezoid
from scipy.interpolate import CubicSpline

from motionsketch_cli.controls.replay import replay, steps_through
from motionsketch_cli.discretise import chebyshev
from motionsketch_cli.model.base import Model
from motionsketch_cli.spec.obstacles import Obstacle, min_clearance
from motionsketch_cli.systems import ControlSystem


@dataclass(frozen=True)
class ErrorTable:
    """How far the plan is from what the robot does (seed Table II and more).

    Attributes
    ----------
    mean_abs : ndarray, shape (n,)
        Mean over t of |followed - planned| per coordinate (Table II).
    final_state_error : float
        |x_followed(1) - goal| (Euclidean).
    max_admissibility : float
        max_t |F_c^T v_t| / |v_t| with the covectors normalised: the sine of the
        largest angle between the planned velocity and the admissible subspace
        (for one covector); 0 for an admissible curve.
    max_constraint : float
        max_t |q(v)| over the holonomic constraints on the planned curve.
    max_constraint_followed : float
        The same on the followed path.
    length : float
        L(v) = int sqrt(v_t^T G v_t) dt (eq. 5), with the solve's k.
    energy : float
        int |u|^2 dt of the extracted controls.
    min_clearance : float
        Smallest signed distance of the followed path to any obstacle
        (negative inside one); +inf without obstacles.
    min_clearance_planned : float
        The same for the planned path.
    max_limit_excess, max_limit_excess_planned : float or None
        How far the followed / planned path leaves the states' limits (a robot's joint
        limits: the metric does not model them, so they are checked), 0 within them;
        None for a model without limits.
    integration_error : float or None
        The estimated error of the followed path where it was integrated on the controls'
        knots (:mod:`replay`: a system with drift), None where an adaptive integrator's
        tolerance stands for it.
    """

    mean_abs: np.ndarray
    final_state_error: float
    max_admissibility: float
    max_constraint: float
    max_constraint_followed: float
    length: float
    energy: float
    min_clearance: float
    min_clearance_planned: float
    max_limit_excess: float | None = None
    max_limit_excess_planned: float | None = None
    integration_error: float | None = None


def limit_excess(model: Model, x: np.ndarray) -> float | None:
    """max over the path ``x`` of how far a state is beyond its limits (0 within them), or
    None where the model has none (``state_limits``, a robot's joint limits)."""
    limits = getattr(model, "state_limits", None)
    if limits is None:
        return None
    lower, upper = limits
    with np.errstate(invalid="ignore"):
        excess = np.maximum(np.maximum(lower - x, x - upper), 0.0)
    return float(np.nanmax(excess)) if np.isfinite(x).any() else float("nan")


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
    """

    t: np.ndarray
    u: np.ndarray
    names: tuple[str, ...]
    followed: np.ndarray
    planned: np.ndarray
    errors: ErrorTable
    integration_message: str


def velocity(v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """v_t by second-order differences (one-sided at the ends), shape (N, n)."""
    return np.gradient(v, t, axis=0, edge_order=2)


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
    (the polynomial of a Chebyshev plan, evaluated exactly)."""
    control = u if callable(u) else CubicSpline(t, u, axis=0)
    evaluations = 0
    n = len(start)

    def xdot(s: float, x: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        evaluations += 1
        if evaluations > MAX_EVALUATIONS:
            raise _TooRough
        return system.velocity(x, control(s))

    try:
        sol = solve_ivp(xdot, (t[0], t[-1]), np.asarray(start, float), method="DOP853",
                        t_eval=t, rtol=rtol, atol=atol)
    except _TooRough:
        size = np.abs(u).max() if not callable(u) else np.abs(control(t)).max()
        return (np.full((len(t), n), np.nan),
                f"integration of the controls stopped after {MAX_EVALUATIONS} evaluations: "
                f"the controls are too rough (max |u| = {size:.3g})")
    y = np.asarray(sol.y, dtype=float).reshape(n, -1)
    if not sol.success or y.shape[1] != len(t) or not np.isfinite(y).all():
        x = np.full((len(t), n), np.nan)
        x[: y.shape[1]] = y.T
        return x, f"integration of the controls failed: {sol.message}"
    return y.T, "ok"


#: The followed path's tolerances for a system with drift whose controls are a smooth function
#: (a Chebyshev plan's polynomial; a spline is integrated on its knots, :mod:`replay`): open-loop
#: controls of an unstable system amplify the integrator's own error, so the independent check
#: integrates tighter there.
DRIFT_RTOL, DRIFT_ATOL = 1e-13, 1e-15


def follow_tolerances(model: Model) -> dict[str, float]:
    """The tolerances :func:`follow` checks a plan with: its defaults, or DRIFT_RTOL and
    DRIFT_ATOL for a system with drift."""
    if getattr(model, "has_drift", False):
        return {"rtol": DRIFT_RTOL, "atol": DRIFT_ATOL}
    return {}


def follow_controls(system: ControlSystem, model: Model, t: np.ndarray,
                    control: np.ndarray | Callable[[np.ndarray], np.ndarray],
                    start: np.ndarray) -> tuple[np.ndarray, str, float | None]:
    """The followed path of ``control`` (values on ``t``, a cubic spline, or a smooth
    function of t) from ``start``: (x on t, message, estimated error or None).

    A system with drift whose controls are a spline is integrated on the spline's knots
    (:func:`replay.replay`: RK4 in 1, 2 and 4 substeps per knot interval, extrapolated,
    with an error estimate), because an unstable system amplifies what an adaptive
    integrator stepping across the knots gets wrong (:mod:`replay`); everything else by
    :func:`follow` (DOP853) at :func:`follow_tolerances`.
    """
    smooth = callable(control) and not isinstance(control, CubicSpline)
    if smooth or not getattr(model, "has_drift", False):
        return (*follow(system, t, control, start, **follow_tolerances(model)), None)
    spline = control if isinstance(control, CubicSpline) else CubicSpline(t, control, axis=0)
    steps, at = steps_through(spline.x, t)
    run = replay(system, steps, spline, start)
    if not run.finite:
        return (np.full((len(t), system.n), np.nan),
                "integration of the controls failed: the state left the finite numbers", None)
    levels = "/".join(map(str, run.levels))
    return (run.extrapolated[at], f"ok: RK4 on the controls' {len(spline.x)} knots, "
            f"extrapolated from {levels} substeps, estimated error {run.error:.1e}", run.error)


def admissibility(model: Model, v: np.ndarray, t: np.ndarray) -> float:
    """max_t |F_c^T v_t| / |v_t| with unit covectors; 0 for an admissible curve (eq. 12).

    With drift: max_t |F_c a_c| / |w| for w = xdot - f0 = F_c a_c + F_d u, the share of
    the velocity beside the drift that the inputs cannot produce."""
    if not model.m:
        return 0.0
    v_t = velocity(v, t)
    if getattr(model, "has_drift", False):
        w = v_t / model.horizon - model.drift(v)[0][0]
        F = model.frame(v)[0]
        a = np.linalg.solve(F, w[..., None])[..., : model.m, :]
        residual = np.linalg.norm((F[..., : model.m] @ a)[..., 0], axis=-1)
        size = np.linalg.norm(w, axis=-1)
        moving = size > 1e-9 * max(1.0, size.max())
        return float((residual[moving] / size[moving]).max()) if moving.any() else 0.0
    Fc = model.frame(v)[0][..., : model.m]
    Fc = Fc / np.maximum(np.linalg.norm(Fc, axis=-2, keepdims=True), 1e-300)
    residual = np.linalg.norm(np.einsum("...ij,...i->...j", Fc, v_t), axis=-1)
    speed = np.linalg.norm(v_t, axis=-1)
    moving = speed > 1e-12 * max(1.0, speed.max())
    return float((residual[moving] / speed[moving]).max()) if moving.any() else 0.0


def energy(u: np.ndarray, t: np.ndarray, horizon: float = 1.0, *,
           simpson_rule: bool = False) -> float:
    """int_0^T |u|^2 dt for controls on the fractions ``t`` of the horizon: the trapezoid
    rule (every driftless problem's recorded number), or Simpson's where it is compared
    with optimal-control solvers to 1e-4 (systems with drift: the trapezoid's O(h^2)
    error is 5e-5 of the double integrator's 12 on 200 points, Simpson's 1e-10)."""
    rule = simpson if simpson_rule else trapezoid
    return float(horizon * rule(np.sum(u**2, axis=-1), x=t))


def error_table(
    model: Model, t: np.ndarray, planned: np.ndarray, followed: np.ndarray, u: np.ndarray,
    *, k: float, goal: np.ndarray, obstacles: tuple[Obstacle, ...] = (),
) -> ErrorTable:
    """The errors of a plan (see :class:`ErrorTable`); ``k`` for its length in G.

    ``t`` is the fraction of the model's horizon T: the energy is T int_0^1 |u|^2, the
    length int sqrt(w^T G w) with w = v_t - T f0 (v_t itself without drift)."""
    v_t = velocity(planned, t)
    horizon = getattr(model, "horizon", 1.0)
    if getattr(model, "has_drift", False):
        v_t = v_t - horizon * model.drift(planned)[0][0]

    def worst_constraint(x: np.ndarray) -> float:
        return float(np.abs(model.q(x)).max()) if model.n_holonomic else 0.0

    G = model.metric(planned, k)[0][0]
    speed_G = np.sqrt(np.maximum(np.einsum("...i,...ij,...j->...", v_t, G, v_t), 0.0))
    return ErrorTable(
        mean_abs=np.mean(np.abs(followed - planned), axis=0),
        final_state_error=float(np.linalg.norm(followed[-1] - goal)),
        max_admissibility=admissibility(model, planned, t),
        max_constraint=worst_constraint(planned),
        max_constraint_followed=worst_constraint(followed),
        length=float(trapezoid(speed_G, t)),
        energy=energy(u, t, horizon, simpson_rule=getattr(model, "has_drift", False)),
        min_clearance=float(min_clearance(obstacles, followed).min()),
        min_clearance_planned=float(min_clearance(obstacles, planned).min()),
        max_limit_excess=limit_excess(model, followed),
        max_limit_excess_planned=limit_excess(model, planned),
    )


def controls_of(
    system: ControlSystem, model: Model, v: np.ndarray, t: np.ndarray, u: np.ndarray,
    followed: np.ndarray, message: str = "ok", *, k: float,
    obstacles: tuple[Obstacle, ...] = (), integration_error: float | None = None,
) -> Controls:
    """Bundle controls ``u`` of the plan ``v`` with their followed path and error table."""
    errors = error_table(model, t, v, followed, u, k=k, goal=v[-1], obstacles=obstacles)
    return Controls(t=t, u=u, names=system.names, followed=followed, planned=v,
                    errors=replace(errors, integration_error=integration_error),
                    integration_message=message)


def controls_for(system: ControlSystem, model: Model, v: np.ndarray, t: np.ndarray, *,
                 k: float, obstacles: tuple[Obstacle, ...] = (),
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
        followed, message, error = follow_controls(
            system, model, t, chebyshev.resolved_polynomial(control) or control, v[0])
    return controls_of(system, model, v, t, u, followed, message, k=k, obstacles=obstacles,
                       integration_error=error)
