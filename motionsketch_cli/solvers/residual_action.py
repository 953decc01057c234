"""The discrete action of a Lagrangian that is a sum of squares, L(x, p) = |r(x, p)|^2: the
affine GHF's on a robot with its dynamics (:meth:`model.base.Model.action_residuals`).

On the descent's evenly spaced points (:mod:`solvers.descent`) the action is taken by the
midpoint rule, e_i = h |r(m_i, Delta_i / h)|^2, whose derivatives in (m, Delta) are

    e_m = 2 h r_x^T r,   e_d = 2 r_p^T r,
    e_mm = 2 h (r_x^T r_x + C_xx),   e_md = 2 (r_x^T r_p + C_xp),   e_dd = 2 r_p^T r_p / h,

with C = sum_a r_a d2 r_a the residuals' curvature (r affine in p: no C_pp), and the metric
of the flow's mass G = r_p^T r_p (= (d2 L / dp2) / 2).  Without C these are Gauss-Newton's:
positive semi-definite everywhere.  Its Euler-Lagrange equations are central differences of
those of the affine GHF's action (:class:`lagrangian.Drifted`), whose limit s -> infinity
the descent reaches.

That is the rule ``midpoint``.  It can be fooled by a robot's dynamics: the torque
rnea(q, v, a) holds the velocity's square (C v v) beside the acceleration (M a), and at the
midpoint a velocity of order 1/h on one point -- a one-interval "whip" -- can make the two
nearly cancel, a minimum of the discrete action that no motion follows (PHLAME's three-link
swing-up: one point 80 rad/s from its neighbour, its landing missed by 29).  The rule
``hermite`` takes a mechanical system's action on the curve's Hermite path instead, where
no velocity is free of the coordinates (:mod:`solvers.hermite_action`).
"""

from __future__ import annotations

import math

import numpy as np

from motionsketch_cli.model.base import Model
from motionsketch_cli.solvers.hermite_action import hermite_action, hermite_action_jet
from motionsketch_cli.solvers.segments import assembled


def _residuals(model: Model, v: np.ndarray, k: float, horizon: float, order: int
               ) -> tuple[float, tuple[np.ndarray, ...]]:
    """(h, the residuals' jet at the segments' midpoints and differences over h)."""
    h = 1.0 / (len(v) - 1)
    out = model.action_residuals(0.5 * (v[1:] + v[:-1]), np.diff(v, axis=0) / h, k,
                                 horizon, order)
    if out is None:  # every energy-form model with drift has one (model.residuals)
        raise ValueError(f"{type(model).__name__} gives no residuals of its Lagrangian")
    return h, out


def residual_action(model: Model, v: np.ndarray, k: float, horizon: float,
                    rule: str = "midpoint") -> float:
    """E_h(v) of the curve v (N, n) by the ``rule`` (+inf where it is not finite)."""
    if rule == "hermite":
        return hermite_action(model, v, k, horizon)
    h, (r,) = _residuals(model, v, k, horizon, 0)
    value = h * float(np.einsum("ja,ja->", r, r))
    return value if math.isfinite(value) else math.inf


def residual_action_jet(model: Model, v: np.ndarray, k: float, horizon: float,
                        rule: str = "midpoint"
                        ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(E_h, grad E_h (N, n), the segments' Hessians (N - 1, 2n, 2n), the mass (N, n, n)) at
    the curve v (N, n) by the ``rule``, as :func:`solvers.descent.action_jet`."""
    if rule == "hermite":
        return hermite_action_jet(model, v, k, horizon)
    h, (r, r_x, r_p, C_xx, C_xp) = _residuals(model, v, k, horizon, 2)
    value = h * float(np.einsum("ja,ja->", r, r))
    G = np.einsum("jra,jrb->jab", r_p, r_p)
    e_m = 2.0 * h * np.einsum("jra,jr->ja", r_x, r)
    e_d = 2.0 * np.einsum("jra,jr->ja", r_p, r)
    e_mm = 2.0 * h * (np.einsum("jra,jrb->jab", r_x, r_x) + C_xx)
    e_md = 2.0 * (np.einsum("jra,jrb->jab", r_x, r_p) + C_xp)
    return (value, *assembled(e_m, e_d, e_mm, e_md, 2.0 * G / h, G, h))
