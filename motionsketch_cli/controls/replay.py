"""The followed path of controls given on knots: RK4 aligned with the knots, refined and
extrapolated (numpy only).

Controls on a grid reach the robot as their cubic spline, whose third derivative jumps at
every knot.  An adaptive integrator stepping across the knots meets that jump inside its
steps, its error estimate is wrong there, and on an unstable system the error it leaves
is amplified by the system itself: the double pendulum's landed controls (3200 knots)
replayed by DOP853 miss the goal by 1.3e-5 at rtol 1e-13 and by 2.2e-5 at 2.2e-14, while
their exact end is 8.2e-6 from it.  Here every step stays inside one knot interval, where
the spline is a cubic and x is smooth, so that RK4 keeps its order:

    x_{j+1} = RK4 in l substeps of h_j / l over [t_j, t_{j+1}],  l = 1, 2, 4, ...,

the levels run side by side (one evaluation of f for all of them at once), and at every
knot the two finest are extrapolated (Richardson: the error of RK4 is c h^4 + O(h^5)),

    R_l = x_l + (x_l - x_{l/2}) / 15,

with |R_finest - R_next| as the estimate of the error left.  The landing of such a system
takes extrapolated steps as well (:func:`landing.correct_controls` with ``extrapolate``):
the exact end of its controls, which this measures, is then the goal to O(h^5).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from motionsketch_cli.systems import ControlSystem

#: Substeps per knot interval of the replay's levels (the check of a landed plan).
LEVELS = (1, 2, 4)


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
    x = np.empty((L, J + 1, n))
    x[:, 0] = start
    X = np.tile(start, (L, 1))
    stride = np.array([S // level for level in levels])  # fine substeps per level's step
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
