"""The joints' position limits enforced on the plan (issue 31, deliverable 4): a barrier in
the conformal factor, zero away from the limits.

A joint i with limits [l_i, u_i] adds to the conformal factor beta (the obstacles' factor,
:func:`kinematic.barrier`; seed eq. 8's metric G becomes beta G) the term

    c f(d / delta),   f(s) = (1 / s - 1)^3 for 0 < s < 1,  f(s) = 0 for s >= 1,

for each of its distances to a limit, d = q_i - l_i and d = u_i - q_i, with the barrier's c
(``metric.barrier.c``).  f is twice continuously differentiable (f, f' and f'' vanish at
s = 1) and grows without bound as d -> 0, so that a curve of finite energy stays inside the
limits, while a curve that keeps farther than delta from every limit has exactly the metric
it had without them: beta's terms are 0.0 there, the same numbers to the bit.  The zone
delta_i is :data:`ZONE` (radians, or metres for a prismatic joint), at most
:data:`ZONE_FRACTION` of the joint's range and at most half the start's and the goal's
distance to that limit (so that the ends, where the curve is held, carry no barrier; an end
on a limit leaves that side without one).  Unlimited (continuous) joints have none.

Its derivatives, with s = d / delta and sigma = +1 (lower) or -1 (upper), ds/dq_i = sigma / delta:

    df/dq_i = -3 (1/s - 1)^2 / s^2 * sigma / delta,
    d2f/dq_i^2 = (6 (1/s - 1) / s^4 + 6 (1/s - 1)^2 / s^3) / delta^2.

The numpy terms are diagonal: a few array operations over all points and joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The widest zone next to a limit where the barrier acts (radians or metres) ...
ZONE = 0.1
#: ... and at most this fraction of the joint's range.
ZONE_FRACTION = 0.1


@dataclass(frozen=True, eq=False)
class LimitBarrier:
    """The limits (lower, upper) (n,) and each side's zone (n,) (0: no barrier on that
    side), and the barrier's c."""

    lower: np.ndarray
    upper: np.ndarray
    lower_zone: np.ndarray
    upper_zone: np.ndarray
    c: float

    def __bool__(self) -> bool:
        return bool(self.c > 0 and ((self.lower_zone > 0).any() or (self.upper_zone > 0).any()))

    def terms(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f, df, ddf) summed over the limits at joint values x (..., n): shapes (...),
        (..., n), (..., n, n) (the last diagonal); NaN at or beyond a limit with a zone."""
        x = np.asarray(x, dtype=float)
        value = np.zeros(x.shape[:-1])
        d1 = np.zeros(x.shape)
        d2 = np.zeros(x.shape)
        for sign, limit, zone in ((1.0, self.lower, self.lower_zone),
                                  (-1.0, self.upper, self.upper_zone)):
            used = zone > 0
            if not used.any():
                continue
            safe = np.where(used, zone, 1.0)
            s = sign * (x - limit) / safe  # > 1 far from the limit
            with np.errstate(divide="ignore", invalid="ignore"):
                inside = used & (s < 1.0)
                r = np.where(inside, 1.0 / s - 1.0, 0.0)
                r = np.where(inside & (s <= 0), np.nan, r)  # on or past the limit
                value += self.c * (r**3).sum(axis=-1)
                d1 += np.where(inside, -3.0 * self.c * r**2 / s**2 * sign / safe, 0.0)
                d2 += np.where(inside, 6.0 * self.c * (r / s**4 + r**2 / s**3) / safe**2, 0.0)
        hess = np.zeros(x.shape + (x.shape[-1],))
        idx = np.arange(x.shape[-1])
        hess[..., idx, idx] = d2
        return value, d1, hess

    def add(self, beta: tuple[np.ndarray, np.ndarray, np.ndarray], x: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The factor's jet ``beta`` with the limits' terms added (beta unchanged, to the
        bit, at points that keep out of every zone)."""
        x = np.asarray(x, dtype=float)
        near = ((x - self.lower < self.lower_zone) & (self.lower_zone > 0)) | (
            (self.upper - x < self.upper_zone) & (self.upper_zone > 0))
        if not near.any() and np.isfinite(x).all():
            return beta  # every term 0.0: the factor as it was
        f, df, ddf = self.terms(x)
        return beta[0] + f, beta[1] + df, beta[2] + ddf


def limit_barrier(lower: np.ndarray, upper: np.ndarray, start: np.ndarray, goal: np.ndarray,
                  c: float) -> LimitBarrier:
    """The :class:`LimitBarrier` of the limits [lower, upper] for a curve from ``start`` to
    ``goal``: each side's zone the least of :data:`ZONE`, :data:`ZONE_FRACTION` of the range
    and half the ends' distance to that limit (the module docstring)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    finite = np.isfinite(lower) & np.isfinite(upper)
    span = np.where(finite, upper - lower, 0.0)
    widest = np.minimum(ZONE, ZONE_FRACTION * span)
    ends = np.stack([start, goal])
    with np.errstate(invalid="ignore"):
        below = np.where(finite, 0.5 * (ends - lower).min(axis=0), 0.0)
        above = np.where(finite, 0.5 * (upper - ends).min(axis=0), 0.0)
    zone_lo = np.where(finite, np.clip(np.minimum(widest, below), 0.0, None), 0.0)
    zone_hi = np.where(finite, np.clip(np.minimum(widest, above), 0.0, None), 0.0)
    return LimitBarrier(np.where(finite, lower, 0.0), np.where(finite, upper, 0.0), zone_lo,
                        zone_hi, float(c))
