"""The controls as they were integrated, and the followed path between its grid points.

A result file's controls must replay to what it claims.  The control a robot is given is
not its values on the report grid t but a function of time: the cubic spline (not-a-knot)
through its values on the knots it was computed on -- the grid, or the finer landing grid
of ``solver.landing_points`` -- or, for a Chebyshev plan, the polynomial through its values
at the Chebyshev–Gauss–Lobatto nodes.  :class:`Knots` is that function's data, stored as
``{controls,corrected}/knots_t`` and ``knots_u`` with the interpolation named
(:data:`SPLINE`, :data:`CHEBYSHEV`); :meth:`Knots.control` rebuilds it.

Clearance is a property of the whole path, not of its grid points: :func:`dense_path`
gives the followed path between them as the cubic Hermite interpolant of its states and
their velocities f(x, u) (the system's own, exact at the points), on at least
:data:`DENSE_PER_INTERVAL` points per interval.  Its error is O(h^4) (h^4 / 384 max|x''''|),
far below any obstacle's size at the grids solved on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from motionsketch_cli.discretise import chebyshev
from motionsketch_cli.splines import CubicSpline, hermite
from motionsketch_cli.systems import ControlSystem

#: The interpolations between knots, by the names a result file stores.
SPLINE, CHEBYSHEV = "cubic_spline", "chebyshev"
#: How a reader rebuilds the control of each interpolation (a result file's attribute).
REPLAY = {
    SPLINE: "scipy.interpolate.CubicSpline(knots_t, knots_u, axis=0) (not-a-knot)",
    CHEBYSHEV: "the polynomial through knots_u at knots_t, the Chebyshev-Gauss-Lobatto "
               "nodes (barycentric interpolation)",
}
#: The followed path is checked against the obstacles on at least this many points per
#: grid interval, and on at least DENSE_POINTS points in all.
DENSE_PER_INTERVAL, DENSE_POINTS = 16, 4096


@dataclass(frozen=True)
class Knots:
    """A control as a function of t in [0, 1]: its values ``u`` (K, p) at the knots ``t``
    (K,) and how they are joined (:data:`SPLINE` or :data:`CHEBYSHEV`)."""

    t: np.ndarray
    u: np.ndarray
    interpolation: str

    def control(self) -> Callable[[Any], np.ndarray]:
        """The control u(t), t in [0, 1] (a float or an array)."""
        if self.interpolation == CHEBYSHEV:
            return chebyshev.Polynomial(self.u)
        return CubicSpline(self.t, self.u, axis=0)


def knots_of(control: Any, t: np.ndarray) -> Knots | None:
    """The knots of a control as :func:`follow.follow_controls` takes it: values on ``t``, a
    cubic spline, or a Chebyshev polynomial; None for any other function of t (it is then
    not reproducible from values)."""
    if isinstance(control, CubicSpline):
        return Knots(np.asarray(control.x), np.asarray(control(control.x)), SPLINE)
    if isinstance(control, chebyshev.Polynomial):
        return Knots(chebyshev.nodes(control.M), control.values, CHEBYSHEV)
    if callable(control):
        return None
    return Knots(np.asarray(t, dtype=float), np.asarray(control, dtype=float), SPLINE)


def dense_times(t: np.ndarray) -> np.ndarray:
    """The grid ``t`` with :func:`dense_path`'s points between its points (ascending, every
    point of ``t`` among them)."""
    N = len(t)
    per = max(DENSE_PER_INTERVAL, -(-DENSE_POINTS // max(N - 1, 1)))
    fractions = np.arange(per) / per
    inner = (t[:-1, None] + np.diff(t)[:, None] * fractions[None, :]).ravel()
    return np.append(inner, t[-1])


def dense_path(system: ControlSystem, t: np.ndarray, x: np.ndarray, u: np.ndarray
               ) -> np.ndarray:
    """The followed path ``x`` (on ``t``, driven by the controls ``u`` there) at
    :func:`dense_times`: the cubic Hermite interpolant of x and xdot = f(x, u).  A path that
    is not finite is returned as it is (its clearance is not finite either)."""
    if len(t) < 2 or not (np.isfinite(x).all() and np.isfinite(u).all()):
        return x
    xdot = system.velocity(x, u)
    if not np.isfinite(xdot).all():
        return x
    return hermite(t, x, xdot, dense_times(t))
