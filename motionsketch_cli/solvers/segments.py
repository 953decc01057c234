"""The discrete action's segments: from each segment's derivatives in its midpoint and its
difference to the gradient, the Hessians over its two points, and the flow's mass.

On N evenly spaced points t_i = i h the action is E_h(v) = sum_i e_i(m_i, Delta_i), with
m_i = (v_i + v_(i+1)) / 2 and Delta_i = v_(i+1) - v_i (:mod:`solvers.descent`).  By the chain
rule, v_i enters m_i with the factor 1/2 and Delta_(i-1), Delta_i with +1, -1:

    dE/dv_i = (e_m / 2 - e_d)_i + (e_m / 2 + e_d)_(i-1),

and segment i's Hessian over (v_i, v_(i+1)) is, block (a, b) with the factors
sigma_a, sigma_b in {-1, +1} of v_i, v_(i+1) on Delta,

    e_mm / 4 + sigma_b e_md / 2 + sigma_a e_dm / 2 + sigma_a sigma_b e_dd.

The flow's mass on the points is M_i = h (G(m_(i-1)) + G(m_i)) / 2, G = (d2 L / dp2) / 2.
"""

from __future__ import annotations

import numpy as np


def assembled(e_m: np.ndarray, e_d: np.ndarray, e_mm: np.ndarray, e_md: np.ndarray,
              e_dd: np.ndarray, G: np.ndarray, h: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(grad E_h (N, n), the segments' Hessians (N - 1, 2n, 2n), the mass (N, n, n)) from
    the segments' derivatives e_m, e_d (N - 1, n) and e_mm, e_md = d2 e / dm dDelta, e_dd
    (N - 1, n, n), and the metric G (N - 1, n, n) at the midpoints (the module docstring)."""
    S, n = e_m.shape
    grad = np.zeros((S + 1, n))
    grad[:-1] += 0.5 * e_m - e_d
    grad[1:] += 0.5 * e_m + e_d
    e_dm = np.swapaxes(e_md, 1, 2)
    segments = np.empty((S, 2 * n, 2 * n))
    for rows, first in ((slice(None, n), -1.0), (slice(n, None), 1.0)):  # v_i's factor on Delta
        for columns, second in ((slice(None, n), -1.0), (slice(n, None), 1.0)):
            segments[:, rows, columns] = (0.25 * e_mm + 0.5 * second * e_md
                                          + 0.5 * first * e_dm + first * second * e_dd)
    mass = np.zeros((S + 1, n, n))
    mass[:-1] += 0.5 * h * G
    mass[1:] += 0.5 * h * G
    return grad, segments, mass
