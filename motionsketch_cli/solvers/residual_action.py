"""The discrete action of a Lagrangian that is a sum of squares, L(x, p) = |r(x, p)|^2: the
affine GHF's on a robot with its dynamics (:meth:`model.base.Model.action_residuals`).

On the descent's evenly spaced points (:mod:`solvers.descent`) the curve between two points
is their straight segment, x(xi) = m + xi Delta (xi in [-1/2, 1/2], m the midpoint, Delta the
difference), with x_t = Delta / h along it, and the action over a segment is a quadrature
rule (:data:`RULES`) on points xi_g with weights w_g,

    e_i = h sum_g w_g |r(m_i + xi_g Delta_i, Delta_i / h)|^2:

``midpoint`` (one point, xi = 0), or ``gauss`` (Gauss's two points, xi = -+1 / (2 sqrt 3),
exact for a Lagrangian cubic along the segment).  The midpoint alone can be fooled by the
dynamics: the torque rnea(q, v, a) holds the velocity's square (C v v) beside the
acceleration (M a), and there a velocity of order 1/h on one point -- a one-interval "whip"
-- can make the two nearly cancel, a minimum of the discrete action that no motion follows
(PHLAME's three-link swing-up: 91 rad/s at one point, action 70.7, whose landing missed by
29).  At two points the velocities differ by Delta / sqrt 3, and no whip cancels at both.
With g's residuals r, r_x, r_p and curvature C = sum_a r_a d2 r_a, by the chain rule
(x_g = m + xi_g Delta, p = Delta / h):

    e_m = 2 h sum_g w_g r_x^T r,   e_d = 2 sum_g w_g (h xi_g r_x^T r + r_p^T r),
    e_mm = 2 h sum_g w_g A,   e_md = 2 sum_g w_g (h xi_g A + B),
    e_dd = 2 sum_g w_g (h xi_g^2 A + xi_g (B + B^T) + r_p^T r_p / h),

with A = r_x^T r_x + C_xx and B = r_x^T r_p + C_xp (r affine in p: no C_pp), and the metric
of the flow's mass G = sum_g w_g r_p^T r_p (= (d2 L / dp2) / 2, averaged).  Without C these
are Gauss-Newton's: positive semi-definite everywhere.  Its Euler-Lagrange equations are
consistent (to O(h^2)) with those of the affine GHF's action (:class:`lagrangian.Drifted`),
whose limit s -> infinity the descent reaches.
"""

from __future__ import annotations

import math

import numpy as np

from motionsketch_cli.model.base import Model
from motionsketch_cli.solvers.hermite_action import hermite_action, hermite_action_jet
from motionsketch_cli.solvers.segments import assembled

#: The quadrature rules of a segment: its points xi in [-1/2, 1/2] from the midpoint, and
#: their weights.
RULES = {"midpoint": ((0.0,), (1.0,)),
         "gauss": ((-1.0 / (2.0 * math.sqrt(3.0)), 1.0 / (2.0 * math.sqrt(3.0))), (0.5, 0.5))}


def _residuals(model: Model, v: np.ndarray, k: float, horizon: float, order: int, rule: str
               ) -> tuple[float, tuple[np.ndarray, ...]]:
    """(h, the residuals' jet at the segments' points of the ``rule``: every segment's first
    point, then every segment's second, ...)."""
    h = 1.0 / (len(v) - 1)
    m, d = 0.5 * (v[1:] + v[:-1]), np.diff(v, axis=0)
    points, _ = RULES[rule]
    x = m if points == (0.0,) else np.concatenate([m + xi * d for xi in points])
    p = d / h
    out = model.action_residuals(x, np.concatenate([p] * len(points)), k, horizon, order)
    if out is None:  # every energy-form model with drift has one (model.residuals)
        raise ValueError(f"{type(model).__name__} gives no residuals of its Lagrangian")
    return h, out


def _summed(a: np.ndarray, rule: str) -> np.ndarray:
    """sum_g w_g a_g of a (G S, ...), the rule's G points of S segments stacked."""
    weights = RULES[rule][1]
    if weights == (1.0,):
        return a
    S = len(a) // len(weights)
    return sum(w * a[g * S:(g + 1) * S] for g, w in enumerate(weights))


def _value(r: np.ndarray, h: float, rule: str) -> float:
    """h sum_g w_g |r_g|^2 over the segments, from the residuals r (G S, rows)."""
    weights = RULES[rule][1]
    S = len(r) // len(weights)
    return h * sum(w * float(np.einsum("ja,ja->", r[g * S:(g + 1) * S], r[g * S:(g + 1) * S]))
                   for g, w in enumerate(weights))


def residual_action(model: Model, v: np.ndarray, k: float, horizon: float,
                    rule: str = "midpoint") -> float:
    """E_h(v) of the curve v (N, n) (+inf where it is not finite); the rule ``hermite``: on
    the curve's Hermite path (:mod:`solvers.hermite_action`)."""
    if rule == "hermite":
        return hermite_action(model, v, k, horizon)
    h, (r,) = _residuals(model, v, k, horizon, 0, rule)
    value = _value(r, h, rule)
    return value if math.isfinite(value) else math.inf


def residual_action_jet(model: Model, v: np.ndarray, k: float, horizon: float,
                        rule: str = "midpoint"
                        ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(E_h, grad E_h (N, n), the segments' Hessians (N - 1, 2n, 2n), the mass (N, n, n)) at
    the curve v (N, n), as :func:`solvers.descent.action_jet`."""
    if rule == "hermite":
        return hermite_action_jet(model, v, k, horizon)
    h, (r, r_x, r_p, C_xx, C_xp) = _residuals(model, v, k, horizon, 2, rule)
    value = _value(r, h, rule)
    A = np.einsum("jra,jrb->jab", r_x, r_x) + C_xx
    B = np.einsum("jra,jrb->jab", r_x, r_p) + C_xp
    G = np.einsum("jra,jrb->jab", r_p, r_p)
    r_xr, r_pr = np.einsum("jra,jr->ja", r_x, r), np.einsum("jra,jr->ja", r_p, r)
    e_m, e_d, e_mm, e_md = 2.0 * h * r_xr, 2.0 * r_pr, 2.0 * h * A, 2.0 * B
    e_dd = 2.0 * G / h
    points = RULES[rule][0]
    if points != (0.0,):  # the points off the midpoint: Delta moves them (xi_g)
        xi = np.repeat(points, len(v) - 1)[:, None]
        Xi = xi[:, :, None]
        e_d = e_d + 2.0 * h * xi * r_xr
        e_md = e_md + 2.0 * h * Xi * A
        e_dd = e_dd + 2.0 * (h * Xi**2 * A + Xi * (B + np.swapaxes(B, 1, 2)))
    return (value, *assembled(*(_summed(a, rule) for a in (e_m, e_d, e_mm, e_md, e_dd, G)), h))
