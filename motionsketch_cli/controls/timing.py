"""The delivered path timed under joint velocity and acceleration limits (issue 32,
deliverable 1; the limits of :mod:`spec.timing`).

The path is the delivered one (the landed controls' followed path, else the GHF controls'),
known on the grid s_i = t_i / T in [0, 1]: P(s) is its cubic spline through those points
(not-a-knot; toppra's ``SplineInterpolator``, which evaluates P, P' and P'').  Along it,
q(t) = P(s(t)) has

    qdot = P'(s) sdot,        qddot = P''(s) sdot^2 + P'(s) sddot,

and toppra (Pham and Pham's reachability analysis, time-optimal) finds the path velocities
sdot_i at the grid points, from rest to rest, under |qdot_j| <= v_j and |qddot_j| <= a_j
(the acceleration constraint in toppra's interpolation scheme: kept across each segment to
first order).  Between grid points the path acceleration is constant (toppra's
``ParametrizeConstAccel``): sddot_i = (sdot_i+1^2 - sdot_i^2) / (2 Delta s_i), the segment
lasting Delta t_i = 2 Delta s_i / (sdot_i + sdot_i+1).  The trajectory is sampled
``samples`` times a segment, evenly from its start (a grid point), each time rounded to the
nanosecond (a ROS message's resolution: an export carries the very times) and s, q and their
derivatives evaluated at it: q = P(s) at every sample, and at the grid points' samples P's
points to within their velocity times half a nanosecond.  Each derivative is checked
against its limit at :data:`CHECK` points a segment (each grid point on both sides), and
where one exceeds it (between toppra's points) the limits are scaled down by the excess and
the path timed again (at most :data:`ROUNDS` times).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from motionsketch_cli.lazy import importing
from motionsketch_cli.spec.timing import Timing

#: Points a segment at which the limits are checked, and the timings tried.
CHECK, ROUNDS = 16, 6
#: The largest excess over a limit left after the checks (relative).
SLACK = 1e-4
#: Times u a grid interval at which a jerk-limited blend's limits are measured.
JERK_CHECK = 32


class TimingError(RuntimeError):
    """The path cannot be timed (toppra found no parametrization)."""


@dataclass(frozen=True)
class Trajectory:
    """A timed path: at times ``t`` (Q,), from 0 to :attr:`duration`, the path parameter
    ``s`` (Q,) in [0, 1] (the plan's t / T), positions ``q``, velocities ``qd`` and
    accelerations ``qdd`` (Q, n); the ``velocity`` and ``acceleration`` limits (n,) it
    keeps, and ``source``: the path timed (``corrected`` or ``followed``)."""

    t: np.ndarray
    s: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    source: str
    rounds: int = 1
    #: With jerk limits: the jerks (Q, n) and their limits (n,); and how it was timed.
    qddd: np.ndarray | None = None
    jerk: np.ndarray | None = None
    method: str = "toppra"

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def velocity_ratio(self) -> float:
        """max over t and the joints of |qdot_j| / v_j."""
        return float(np.max(np.abs(self.qd) / self.velocity))

    @property
    def acceleration_ratio(self) -> float:
        """max over t and the joints of |qddot_j| / a_j."""
        return float(np.max(np.abs(self.qdd) / self.acceleration))


def time_scaled(x: np.ndarray, timing: Timing, source: str = "followed",
                s: np.ndarray | None = None) -> Trajectory:
    """The path ``x`` (N, n) at the grid ``s`` timed under ``timing``'s velocity,
    acceleration and jerk limits (its ``jerk`` given): s(t) = sigma(t / T), sigma the
    minimum-jerk blend 10 u^3 - 15 u^4 + 6 u^5 (at rest at both ends, its path velocity and
    acceleration zero there), T the least that keeps the three limits.  Along the path's
    cubic spline P(s) (not-a-knot, toppra's),

        q' = P'(s) s',   q'' = P''(s) s'^2 + P'(s) s'',
        q''' = P'''(s) s'^3 + 3 P''(s) s' s'' + P'(s) s''',

    and with s' = sigma'(u) / T, s'' = sigma''(u) / T^2, s''' = sigma'''(u) / T^3 they
    scale as 1 / T, 1 / T^2, 1 / T^3: measured at T = 1 at :data:`JERK_CHECK` times u a
    grid interval (P''' is constant on each interval), T = max(max |q'| / v, sqrt(max |q''|
    / a), cbrt(max |q'''| / j)), grown by :data:`SLACK`.  The jerk is bounded (it jumps where
    P''' does), but the timing is not time-optimal: one blend over the whole path."""
    from scipy.interpolate import CubicSpline

    x, s = _path_grid(x, s)
    spline = CubicSpline(s, x, axis=0)
    u = np.linspace(0.0, 1.0, JERK_CHECK * (len(x) - 1) + 1)
    qd, qdd, qddd = _blended(spline, u, 1.0)
    T = max(np.max(np.abs(qd) / timing.velocity),
            math.sqrt(np.max(np.abs(qdd) / timing.acceleration)),
            math.pow(np.max(np.abs(qddd) / timing.jerk), 1 / 3)) * (1 + SLACK)
    if not (math.isfinite(T) and T > 0):
        raise TimingError("the path has no length to time")
    count = (len(x) - 1) * timing.samples + 1
    t = _nanoseconds(np.linspace(0.0, T, count))
    u = np.clip(t / T, 0.0, 1.0)
    sigma = u**3 * (10 - 15 * u + 6 * u**2)
    qd, qdd, qddd = _blended(spline, u, T)
    return Trajectory(t=t, s=sigma, q=spline(sigma), qd=qd, qdd=qdd,
                      velocity=np.array(timing.velocity),
                      acceleration=np.array(timing.acceleration), source=source,
                      qddd=qddd, jerk=np.array(timing.jerk), method="minimum-jerk blend")


def _blended(spline: object, u: np.ndarray, T: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q', q'', q''') at the blend's times u of a scaling of duration T."""
    sigma = u**3 * (10 - 15 * u + 6 * u**2)
    d1 = 30 * u**2 * (1 - u) ** 2 / T
    d2 = 60 * u * (1 - u) * (1 - 2 * u) / T**2
    d3 = (60 - 360 * u + 360 * u**2) / T**3
    p1, p2, p3 = spline(sigma, 1), spline(sigma, 2), spline(sigma, 3)
    return (p1 * d1[:, None], p2 * (d1**2)[:, None] + p1 * d2[:, None],
            p3 * (d1**3)[:, None] + 3 * p2 * (d1 * d2)[:, None] + p1 * d3[:, None])


def timed(x: np.ndarray, timing: Timing, source: str = "followed",
          s: np.ndarray | None = None) -> Trajectory:
    """The path ``x`` timed under ``timing``: toppra's time-optimal timing
    (:func:`time_path`), or with jerk limits the jerk-limited blend (:func:`time_scaled`)."""
    return (time_path if timing.jerk is None else time_scaled)(x, timing, source, s)


def time_path(x: np.ndarray, timing: Timing, source: str = "followed",
              s: np.ndarray | None = None) -> Trajectory:
    """The path ``x`` (N, n) at the grid ``s`` (N,), increasing (mapped onto [0, 1];
    default: even), timed under ``timing``'s limits (the module docstring); TimingError
    where it cannot be."""
    # (toppra imports matplotlib.pyplot at its top for its plots: 0.4 s, issue 34)
    toppra = importing("toppra", deferring=("matplotlib", "matplotlib.pyplot"))
    import toppra.algorithm as algorithm
    import toppra.constraint as constraint

    x, s = _path_grid(x, s)
    path = toppra.SplineInterpolator(s, x)
    velocity, acceleration = np.array(timing.velocity), np.array(timing.acceleration)
    for rounds in range(1, ROUNDS + 1):
        cuts = [constraint.JointVelocityConstraint(np.c_[-velocity, velocity]),
                constraint.JointAccelerationConstraint(
                    np.c_[-acceleration, acceleration],
                    discretization_scheme=constraint.DiscretizationType.Interpolation)]
        solver = algorithm.TOPPRA(cuts, path, gridpoints=s, parametrizer="ParametrizeConstAccel")
        _, sd, _ = solver.compute_parameterization(0, 0)
        if sd is None or not np.isfinite(sd).all():
            raise TimingError("toppra found no time parametrization of the path under these "
                              "limits")
        sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
        excess_v, excess_a = _excess(path, s, sd, timing, CHECK)
        if max(excess_v, excess_a) <= 1 + SLACK:
            return _sampled(path, s, sd, timing, source, rounds)
        velocity = velocity / max(excess_v, 1.0) * (1 - SLACK)
        acceleration = acceleration / max(excess_a, 1.0) * (1 - SLACK)
    raise TimingError(f"the timed path still exceeds its limits after {ROUNDS} timings")


def _path_grid(x: np.ndarray, s: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(the path ``x`` (N, n), checked, and its grid ``s`` (increasing: a result's t over
    [0, T]) mapped onto [0, 1]; even where not given)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or len(x) < 2 or not np.isfinite(x).all():
        raise TimingError("the path to time is not finite")
    if s is None:
        return x, np.linspace(0.0, 1.0, len(x))
    s = np.asarray(s, dtype=float)
    return x, (s - s[0]) / (s[-1] - s[0])


def _nanoseconds(times: np.ndarray) -> np.ndarray:
    """Sample ``times`` (s, increasing) rounded to the nanosecond, the last one up (the end at
    or after its time: at rest there), each once."""
    ns = np.round(times * 1e9)
    ns[-1] = math.ceil(times[-1] * 1e9)
    return np.unique(ns) / 1e9


def _profile(s: np.ndarray, sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the grid points' times (N,), the segments' path accelerations (N - 1,)) of the
    constant-acceleration parametrization through (s_i, sdot_i)."""
    ds = np.diff(s)
    dt = 2 * ds / (sd[:-1] + sd[1:])
    if not np.isfinite(dt).all():
        raise TimingError("the path's velocity is zero inside it (toppra)")
    return np.concatenate([[0.0], np.cumsum(dt)]), (sd[1:] ** 2 - sd[:-1] ** 2) / (2 * ds)


def _at(s: np.ndarray, sd: np.ndarray, starts: np.ndarray, sdd: np.ndarray,
        times: np.ndarray, side: str = "right") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, sdot, sddot) at ``times`` (each in the segment that holds it; a grid point's in
    the one it starts, ``side`` "left": the one it ends)."""
    i = np.clip(np.searchsorted(starts, times, side=side) - 1, 0, len(sdd) - 1)
    tau = times - starts[i]
    s_at = s[i] + sd[i] * tau + 0.5 * sdd[i] * tau**2
    sd_at = np.maximum(sd[i] + sdd[i] * tau, 0.0)
    done = times >= starts[-1]  # at the end (and after it, at rest there)
    s_at[done], sd_at[done] = s[-1], sd[-1]
    return np.clip(s_at, 0.0, 1.0), sd_at, sdd[i]


def _even(starts: np.ndarray, m: int) -> np.ndarray:
    """m times a segment, evenly (its start among them), and the end."""
    dt = np.diff(starts)
    return np.concatenate([(starts[:-1, None] + dt[:, None] * (np.arange(m) / m)).ravel(),
                           starts[-1:]])


def _derivatives(path: object, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p0, p1, p2 = path(s, 0), path(s, 1), path(s, 2)
    return p0, p1 * sd[:, None], p2 * (sd**2)[:, None] + p1 * sdd[:, None]


def _excess(path: object, s: np.ndarray, sd: np.ndarray, timing: Timing, m: int
            ) -> tuple[float, float]:
    """The largest |qdot_j| / v_j and |qddot_j| / a_j at m points a segment, each grid
    point on both sides (sddot jumps there)."""
    starts, sdd = _profile(s, sd)
    times = _even(starts, m)
    _, qd, qdd = _derivatives(path, *_at(s, sd, starts, sdd, times))
    _, _, qdd_end = _derivatives(path, *_at(s, sd, starts, sdd, starts, side="left"))
    return (float(np.max(np.abs(qd) / timing.velocity)),
            float(max(np.max(np.abs(qdd) / timing.acceleration),
                      np.max(np.abs(qdd_end) / timing.acceleration))))


def _sampled(path: object, s: np.ndarray, sd: np.ndarray, timing: Timing, source: str,
             rounds: int) -> Trajectory:
    """The trajectory at ``samples`` times a segment, each rounded to the nanosecond (a
    ROS message's resolution: the exports carry the very times), evaluated there."""
    starts, sdd = _profile(s, sd)
    if not math.isfinite(float(starts[-1])):
        raise TimingError("the timed path's duration is not finite")
    t = _nanoseconds(_even(starts, timing.samples))
    s_at, sd_at, sdd_at = _at(s, sd, starts, sdd, t)
    q, qd, qdd = _derivatives(path, s_at, sd_at, sdd_at)
    return Trajectory(t=t, s=s_at, q=q, qd=qd, qdd=qdd, velocity=np.array(timing.velocity),
                      acceleration=np.array(timing.acceleration), source=source,
                      rounds=rounds)
