"""The error table of a plan (the seed's Table II and more): how far what the robot does is
from the plan, how admissible the plan is, its length and its controls' energy.

* Per coordinate, the mean over t of |followed - planned| (Table II);
* the final-state error |x_followed(1) - goal|;
* admissibility and constraint residuals, the length (eq. 5), the control energy;
* clearance to the obstacles and the excess over the states' limits, where there are any.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from motionsketch_cli.model.base import Model
from motionsketch_cli.model.limits import excess
from motionsketch_cli.spec.obstacles import FrameObstacle, Obstacle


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
    weighted_energy : float or None
        int sum_i w_i u_i^2 dt with the model's ``effort_weights`` w; None without them.
    max_control_excess : float or None
        How far the controls leave their limits (a robot's torque limits, ``control_limits``),
        on their knots and between them, 0 within them; None for a model without them.
    integration_error : float or None
        The estimated error of the followed path where it was integrated on the controls'
        knots (:mod:`controls.follow`: a system with drift), None where an adaptive integrator's
        tolerance stands for it.
    worst_pair : str
        Where the followed path comes nearest to a collision: ``FRAME – obstacles/J``, or
        for a robot's self-collision ``LINK/sphereI – LINK/sphereJ``; empty without any.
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
    max_control_excess: float | None = None
    weighted_energy: float | None = None
    worst_pair: str = ""


def clearance(model: Model, obstacles: Sequence[Obstacle | FrameObstacle], x: np.ndarray
              ) -> tuple[float, str]:
    """(the least clearance along ``x`` to the obstacles and, where the model has it, of
    its self-collision (``self_clearance``), where it is: ``FRAME – obstacles/J`` or the
    model's pair); +inf and "" without either; NaN (and "") where x is not finite.  Where the
    model has a native ``body_worst``, it finds the worst point of x and its nearest pair,
    measured there by that obstacle's own distance (or the self pairs') alone.  The spheres
    of a cover (a robot's world mesh) are left to the model's ``exact_clearance``, which
    measures the shape they cover."""
    x = np.asarray(x, dtype=float)
    found = _shapes(model, obstacles, x)
    if model.exact_clearance is None:
        return found
    exact = model.exact_clearance(x)
    if math.isnan(found[0]) or math.isnan(exact[0]):
        return float("nan"), ""
    return min(found, exact)


def _shapes(model: Model, obstacles: Sequence[Obstacle | FrameObstacle], x: np.ndarray
            ) -> tuple[float, str]:
    """:func:`clearance` but the covers' exact measure."""
    if model.body_worst is not None and x.ndim == 2 and np.isfinite(x).all() \
            and all(isinstance(o, FrameObstacle) for o in obstacles):
        values, owners = model.body_worst(x)
        i = int(np.argmin(values))
        owner, at = owners[i], x[i:i + 1]
        if isinstance(owner, tuple):  # measured by that obstacle's own distance there
            j, frame = owner
            o = obstacles[j]
            d = o.shape.distance(o.positions(at))[o.frames.index(frame)]
            return float(np.min(d)), f"{frame} – obstacles/{j}"
        if owner is not None and model.self_clearance is not None:  # a self pair
            gap, worst = model.self_clearance(at)
            return float(np.min(gap)), str(np.ravel(worst)[0])
    found: list[tuple[float, str]] = []
    for j, o in enumerate(obstacles):
        if isinstance(o, FrameObstacle) and o.covers is not None:  # exact_clearance's
            continue
        if isinstance(o, FrameObstacle):  # per frame, to name the nearest
            d = o.shape.distance(o.positions(np.asarray(x, dtype=float)))  # (frames, ...)
            names = tuple(f"{frame} – " for frame in o.frames)
        else:
            d, names = np.asarray(o.clearance(x))[None], ("",)
        if d.size:
            f = int(np.unravel_index(np.argmin(d), d.shape)[0])
            found.append((float(d.min()), f"{names[f]}obstacles/{j}"))
    if model.self_clearance is not None:
        gap, worst = model.self_clearance(x)
        if np.size(gap):
            found.append((float(np.min(gap)), str(np.ravel(worst)[np.argmin(gap)])))
    if not found:
        return np.inf, ""
    values = np.array([v for v, _ in found])
    if np.isnan(values).any():
        return float("nan"), ""
    i = int(np.argmin(values))
    return float(values[i]), found[i][1]


def limit_excess(model: Model, x: np.ndarray) -> float | None:
    """max over the path ``x`` of how far a state is beyond its limits (0 within them), or
    None where the model has none (``state_limits``, a robot's joint limits)."""
    limits = model.state_limits
    if limits is None:
        return None
    with np.errstate(invalid="ignore"):
        beyond = excess(x, limits)
    return float(np.nanmax(beyond)) if np.isfinite(x).any() else float("nan")


def control_excess(model: Model, u: np.ndarray) -> float | None:
    """max over the controls ``u`` (..., p) of how far one is beyond its limits (0 within
    them), or None where the model has none (``control_limits``, a robot's torque limits)."""
    limits = model.control_limits
    if limits is None:
        return None
    u = np.asarray(u, dtype=float)
    if not np.isfinite(u).all():
        return float("nan")
    return float(excess(u, limits).max(initial=0.0))


def velocity(v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """v_t by second-order differences (one-sided at the ends), shape (N, n)."""
    return np.gradient(v, t, axis=0, edge_order=2)


def admissibility(model: Model, v: np.ndarray, t: np.ndarray, horizon: float = 1.0
                  ) -> float:
    """max_t |F_c^T v_t| / |v_t| with unit covectors; 0 for an admissible curve (eq. 12).

    With drift: max_t |F_c a_c| / |w| for w = xdot - f0 = F_c a_c + F_d u, the share of
    the velocity beside the drift that the inputs cannot produce."""
    if not model.m:
        return 0.0
    v_t = velocity(v, t)
    if model.has_drift:
        w = v_t / horizon - model.drift(v)[0][0]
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
    y = np.sum(u**2, axis=-1)
    return float(horizon * (simpson(y, t) if simpson_rule else trapezoid(y, t)))


def simpson(y: np.ndarray, t: np.ndarray) -> float:
    """int y dt by the composite Simpson rule on the points t (N >= 2), as
    ``scipy.integrate.simpson(y, x=t)`` computes it -- its sums in its order, and on an
    even number of points its Cartwright correction of the last interval -- without
    importing scipy.integrate (0.38 s of a robot's solve, where nothing else needs it;
    tested equal to the bit)."""
    y, t = np.asarray(y, dtype=float), np.asarray(t, dtype=float)
    N = len(y)
    if N == 2:
        return float(0.5 * (t[-1] - t[-2]) * (y[-1] + y[-2]))
    last = N - 3 if N % 2 == 0 else N - 2  # the pairs of intervals: points 0 .. last + 2
    h = np.diff(t)
    h0, h1 = h[0:last:2], h[1:last + 1:2]
    hsum, hprod = h0 + h1, h0 * h1
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(h1 != 0, h0 / h1, 0.0)
        inverse = np.where(ratio != 0, 1.0 / ratio, 0.0)
        scale = np.where(hprod != 0, hsum / hprod, 0.0)
    result = np.sum(hsum / 6.0 * (y[0:last:2] * (2.0 - inverse)
                                  + y[1:last + 1:2] * (hsum * scale)
                                  + y[2:last + 2:2] * (2.0 - ratio)))
    if N % 2 == 0:  # Cartwright's last interval
        a, b = h[-2], h[-1]
        alpha = (2 * b**2 + 3 * a * b) / (6 * (b + a)) if b + a != 0 else 0.0
        beta = (b**2 + 3.0 * a * b) / (6 * a) if a != 0 else 0.0
        eta = (1 * b**3) / (6 * a * (a + b)) if a * (a + b) != 0 else 0.0
        result += alpha * y[-1] + beta * y[-2] - eta * y[-3]
    return float(result)


def trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    """int y dt by the trapezoid rule on the points t (scipy.integrate.trapezoid's sums, in
    its order, without importing scipy.integrate: 0.2 s with the scipy.optimize it imports,
    where nothing else of a robot's solve needs it)."""
    return float(np.sum((t[1:] - t[:-1]) * (y[1:] + y[:-1]) / 2.0))


#: The numbers of an :class:`ErrorTable` that are its plan's alone: the same for any controls
#: of the same plan (the GHF's and the landed ones).
PLAN_FIELDS = ("max_admissibility", "max_constraint", "length", "min_clearance_planned",
               "max_limit_excess_planned")


def error_table(
    model: Model, t: np.ndarray, planned: np.ndarray, followed: np.ndarray, u: np.ndarray,
    *, k: float, goal: np.ndarray, obstacles: Sequence[Obstacle | FrameObstacle] = (),
    horizon: float = 1.0, followed_dense: np.ndarray | None = None,
    plan: ErrorTable | None = None, controls_dense: np.ndarray | None = None,
) -> ErrorTable:
    """The errors of a plan (see :class:`ErrorTable`); ``k`` for its length in G.

    ``followed_dense``: the followed path between its grid points as well
    (:func:`knots.dense_path`), which its clearance is measured on; ``controls_dense``: the
    controls between their knots as well, which their limits are checked on.  ``plan``: a table of
    other controls of the same plan (with the same model, ``k``, obstacles and horizon),
    whose plan's numbers (:data:`PLAN_FIELDS`) are taken instead of measured again.

    ``t`` is the fraction of the ``horizon`` T: the energy is T int_0^1 |u|^2, the
    length int sqrt(w^T G w) with w = v_t - T f0 (v_t itself without drift)."""
    gap, worst = clearance(model, obstacles, followed if followed_dense is None else
                           followed_dense)
    of_followed = dict(
        mean_abs=np.mean(np.abs(followed - planned), axis=0),
        final_state_error=float(np.linalg.norm(followed[-1] - goal)),
        max_constraint_followed=_worst_constraint(model, followed),
        energy=energy(u, t, horizon, simpson_rule=model.has_drift),
        min_clearance=gap,
        max_limit_excess=limit_excess(model, followed),
        integration_error=None,
        max_control_excess=control_excess(model, u if controls_dense is None
                                          else controls_dense),
        weighted_energy=(None if model.effort_weights is None else energy(
            u * np.sqrt(model.effort_weights), t, horizon, simpson_rule=model.has_drift)),
        worst_pair=worst,
    )
    if plan is not None:  # every number but the plan's (PLAN_FIELDS) its own
        return replace(plan, **of_followed)
    return ErrorTable(**of_followed, **_plan_numbers(model, t, planned, k=k,
                                                     obstacles=obstacles, horizon=horizon))


def _worst_constraint(model: Model, x: np.ndarray) -> float:
    """max |q(x)| along the path x (0 without holonomic constraints)."""
    return float(np.abs(model.q(x)).max()) if model.n_holonomic else 0.0


def _plan_numbers(model: Model, t: np.ndarray, planned: np.ndarray, *, k: float,
                  obstacles: Sequence[Obstacle | FrameObstacle], horizon: float
                  ) -> dict[str, float | None]:
    """The plan's numbers of its error table (:data:`PLAN_FIELDS`)."""
    v_t = velocity(planned, t)
    if model.has_drift:
        v_t = v_t - horizon * model.drift(planned)[0][0]
    G = model.metric(planned, k)[0][0]
    speed_G = np.sqrt(np.maximum(np.einsum("...i,...ij,...j->...", v_t, G, v_t), 0.0))
    return dict(zip(PLAN_FIELDS, (admissibility(model, planned, t, horizon),
                                  _worst_constraint(model, planned),
                                  trapezoid(speed_G, t),
                                  clearance(model, obstacles, planned)[0],
                                  limit_excess(model, planned)), strict=True))
