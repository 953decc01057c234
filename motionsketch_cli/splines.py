"""Cubic splines in numpy: the not-a-knot interpolant of values on knots -- the default of
``scipy.interpolate.CubicSpline``, which the result file names as its controls' replay
(:data:`controls.knots.REPLAY`) -- and the cubic Hermite interpolant of values and slopes,
evaluated and integrated exactly, without importing scipy.interpolate (0.25-0.38 s of a
command here: it imports scipy.optimize and scipy.special).

On [x_i, x_(i+1)], h_i = x_(i+1) - x_i, with the values y_i and the slopes s_i at the knots,
the cubic is y_i + s_i tau + c1 tau^2 + c0 tau^3 (tau = t - x_i), with

    c0 = (s_i + s_(i+1) - 2 m_i) / h_i^2,   c1 = (3 m_i - 2 s_i - s_(i+1)) / h_i,

m_i = (y_(i+1) - y_i) / h_i.  The not-a-knot slopes solve the tridiagonal system of the
second derivative's continuity at the interior knots,

    h_i s_(i-1) + 2 (h_(i-1) + h_i) s_i + h_(i-1) s_(i+1) = 3 (h_i m_(i-1) + h_(i-1) m_i),

closed by the third derivative's continuity at x_1 and x_(N-2) (the first and last two
intervals one cubic); three knots give the parabola through them, two the line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from motionsketch_cli.lazy import library

if TYPE_CHECKING:
    import scipy.linalg as linalg
else:  # the banded solve (scipy.linalg is imported by every solve's factors anyway)
    linalg = library("scipy.linalg")


class Cubics:
    """Cubics joined at the increasing knots ``x`` (N,), their coefficients ``c`` (4, N - 1,
    ...) those of (t - x_i)^3, ^2, ^1, ^0 on each interval (scipy's ``PPoly.c``), the knots
    along ``axis`` of the values; beyond the ends the end cubics go on."""

    def __init__(self, x: np.ndarray, c: np.ndarray, axis: int = 0) -> None:
        self.x, self.c, self.axis = x, c, axis

    def __call__(self, t: Any, nu: int = 0) -> np.ndarray:
        """The cubics (``nu`` = 0) or their first derivative (``nu`` = 1) at t (any shape)."""
        t = np.asarray(t, dtype=float)
        c, tau, _ = self._pieces(t)
        if nu == 0:
            out = ((c[0] * tau + c[1]) * tau + c[2]) * tau + c[3]
        elif nu == 1:
            out = (3 * c[0] * tau + 2 * c[1]) * tau + c[2]
        else:
            raise ValueError(f"`nu` must be 0 or 1, got {nu}")
        return self._placed(out, t.ndim)

    def antiderivative(self) -> _Antiderivative:
        """t -> int_(x_0)^t of the cubics (a quartic on each interval)."""
        return _Antiderivative(self)

    def _pieces(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(the coefficients of each t's interval, t less its left knot shaped to broadcast
        against them, the interval); the end intervals beyond the ends."""
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, len(self.x) - 2)
        c = self.c[:, i]
        tau = t - self.x[i]
        return c, tau.reshape(tau.shape + (1,) * (c.ndim - 1 - tau.ndim)), i

    def _placed(self, out: np.ndarray, ndim: int) -> np.ndarray:
        """``out`` (t's axes first) with t's axes where the knots' axis was."""
        return np.moveaxis(out, tuple(range(ndim)), tuple(range(self.axis, self.axis + ndim)))


class CubicSpline(Cubics):
    """The not-a-knot cubic spline through the values ``y`` at the increasing knots ``x``
    (N,), along ``axis`` of y, as ``scipy.interpolate.CubicSpline(x, y, axis=axis)`` makes it
    (:class:`Cubics`, with its ``x`` and ``c``)."""

    def __init__(self, x: Any, y: Any, axis: int = 0) -> None:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        axis = axis % y.ndim
        y = np.moveaxis(y, axis, 0)
        if x.ndim != 1 or len(x) < 2 or len(y) != len(x):
            raise ValueError(f"`x` must be 1-D with at least 2 knots and as many as `y` has "
                             f"along its axis {axis}, got {x.shape} and {y.shape}")
        if not (np.diff(x) > 0).all():
            raise ValueError("`x` must be strictly increasing")
        super().__init__(x, _hermite(x, y, _slopes(x, y)), axis)


class _Antiderivative:
    """int_(x_0)^t of :class:`Cubics`."""

    def __init__(self, cubics: Cubics) -> None:
        self.cubics = cubics
        c, h = cubics.c, np.diff(cubics.x)
        h = h.reshape(h.shape + (1,) * (c.ndim - 2))
        whole = (((c[0] / 4 * h + c[1] / 3) * h + c[2] / 2) * h + c[3]) * h  # each interval's
        self.before = np.concatenate([np.zeros((1, *whole.shape[1:])),
                                      np.cumsum(whole, axis=0)[:-1]])

    def __call__(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        c, tau, i = self.cubics._pieces(t)
        out = self.before[i] + (((c[0] / 4 * tau + c[1] / 3) * tau + c[2] / 2) * tau
                                + c[3]) * tau
        return self.cubics._placed(out, t.ndim)


def hermite(x: Any, y: Any, slopes: Any, t: Any) -> np.ndarray:
    """The cubic Hermite interpolant of the values ``y`` (N, ...) and ``slopes`` (N, ...) at
    the knots ``x`` (N,) at the times t (along y's first axis), as
    ``scipy.interpolate.CubicHermiteSpline(x, y, slopes, axis=0)(t)``."""
    x = np.asarray(x, dtype=float)
    return Cubics(x, _hermite(x, np.asarray(y, dtype=float),
                              np.asarray(slopes, dtype=float)))(t)


def _hermite(x: np.ndarray, y: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The coefficients (4, N - 1, ...) of the cubics through the values y and slopes s."""
    h = np.diff(x).reshape((-1,) + (1,) * (y.ndim - 1))
    m = np.diff(y, axis=0) / h
    c0 = (s[:-1] + s[1:] - 2 * m) / h**2
    c1 = (3 * m - 2 * s[:-1] - s[1:]) / h
    return np.stack([c0, c1, s[:-1], y[:-1]])


def _slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The not-a-knot spline's slopes at the knots (the module docstring), shape of y."""
    N = len(x)
    h = np.diff(x).reshape((-1,) + (1,) * (y.ndim - 1))
    m = np.diff(y, axis=0) / h
    if N == 2:  # the line
        return np.concatenate([m, m])
    if N == 3:  # the parabola through the three points
        curvature = (m[1] - m[0]) / (x[2] - x[0])
        return np.stack([m[0] - curvature * h[0], m[0] + curvature * h[0],
                         m[1] + curvature * h[1]])
    dx = np.diff(x)
    A = np.zeros((3, N))  # (1, 1) banded: the superdiagonal, the diagonal, the subdiagonal
    A[1, 1:-1] = 2 * (dx[:-1] + dx[1:])
    A[0, 2:] = dx[:-1]
    A[2, :-2] = dx[1:]
    b = np.empty_like(y)
    b[1:-1] = 3 * (h[1:] * m[:-1] + h[:-1] * m[1:])
    d = x[2] - x[0]  # the first two intervals one cubic
    A[1, 0], A[0, 1] = dx[1], d
    b[0] = ((h[0] + 2 * d) * h[1] * m[0] + h[0] ** 2 * m[1]) / d
    d = x[-1] - x[-3]  # the last two
    A[1, -1], A[2, -2] = dx[-2], d
    b[-1] = (h[-1] ** 2 * m[-2] + (2 * d + h[-1]) * h[-2] * m[-1]) / d
    flat = linalg.solve_banded((1, 1), A, b.reshape(N, -1), check_finite=False)
    return flat.reshape(y.shape)
