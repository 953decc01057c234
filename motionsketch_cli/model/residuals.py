"""The affine GHF's Lagrangian of an energy-form model as a sum of squares.

For xdot = f0 + F_d u with the energy metric G = F^-T D F^-1, F = [F_c F_d] and
D = diag(k, ..., k, 1, ..., 1) (``m`` entries k), the Lagrangian on t in [0, 1] over the
horizon T (:class:`lagrangian.Drifted`) is

    L = (p - T f0)^T G (p - T f0) = |r|^2,   r = D^(1/2) y,   y = F^-1 (p - T f0):

y holds the velocity's coordinates in the frame (the inadmissible part's and the controls).
With g_c = (d_c F) y + T d_c f0 and z = r_p^T r = F^-T D y its jets are

    r_p = D^(1/2) F^-1,   r_x[:, c] = -r_p g_c,
    C_xp[c, b] = -(z^T (d_c F) F^-1)_b,
    C_xx[c, d] = z^T ((d_d F) F^-1 g_c + (d_c F) F^-1 g_d - (d_cd F) y - T d_cd f0),

C = sum_a r_a d2 r_a the residuals' curvature (r is affine in p: no C_pp), from the frame's
and the drift's jets to second order.  :meth:`model.base.Model.action_residuals` takes it for
every energy-form model with drift; a robot's dynamics has its own, by the inverse dynamics.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from motionsketch_cli.model.base import Model


def energy_residuals(model: Model, x: np.ndarray, p: np.ndarray, k: float, horizon: float,
                     order: int = 0) -> tuple[np.ndarray, ...]:
    """(r,), (r, r_x, r_p) or (r, r_x, r_p, C_xx, C_xp) at states x (..., n) and velocities
    p (..., n) (the module docstring)."""
    x, p = np.asarray(x, dtype=float), np.asarray(p, dtype=float)
    n, m, T = model.n, model.m, float(horizon)
    frame = model.frame(x, order)
    drift, active = model.drift(x, order)
    Finv = np.linalg.inv(frame[0])
    d = np.sqrt(np.concatenate([np.full(m, float(k)), np.ones(n - m)]))
    y = np.einsum("...ij,...j->...i", Finv, p - T * drift[0])
    r = d * y
    if not order:
        return (r,)
    r_p = d[:, None] * Finv
    g = np.einsum("...cij,...j->...ci", frame[1], y)
    g[..., active, :] += T * drift[1]
    r_x = -np.einsum("...ai,...ci->...ac", r_p, g)
    if order == 1:
        return r, r_x, r_p
    z = np.einsum("...ai,...a->...i", r_p, r)
    zA = np.einsum("...i,...cij->...cj", z, frame[1] @ Finv[..., None, :, :])
    half = np.einsum("...dj,...cj->...cd", zA, g)
    C_xx = half + np.swapaxes(half, -1, -2) - np.einsum("...i,...cdij,...j->...cd", z,
                                                        frame[2], y)
    C_xx[..., active[:, None], active] -= T * np.einsum("...i,...abi->...ab", z, drift[2])
    return r, r_x, r_p, C_xx, -zA
