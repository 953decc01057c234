"""The discrete action of a mechanical system on the curve's Hermite path: the affine GHF's
action at k = infinity, where the velocities are the coordinates' derivative.

A mechanical system's state is x = (q, w), its coordinates and their velocities (n = 2 n_q),
and its Lagrangian L = k |q_t - T w|^2 + T^2 tau^T W tau (:mod:`solvers.residual_action`) asks
q_t = T w at k -> infinity.  Here the curve's points (q_i, w_i) on the evenly spaced t_i = i h
are taken as the nodes of the cubic Hermite path through them,

    q(t_i + s h) = h00(s) q_i + h10(s) h T w_i + h01(s) q_(i+1) + h11(s) h T w_(i+1),

(h00 = 2s^3 - 3s^2 + 1, h10 = s^3 - 2s^2 + s, h01 = 3s^2 - 2s^3, h11 = s^3 - s^2), whose
derivative at each node is the node's velocity; along it the state is x = (q, q_t / T) and
its rate p = (q_t, q_tt / T), so that the first rows of r vanish identically and the action
is the effort alone,

    E_h = h sum_i sum_g w_g |r(x_ig, p_ig)|^2 = T^2 int_0^1 tau^T W tau dt,

by Gauss-Legendre's rule on :data:`POINTS` points a segment (exact for a quintic).  Unlike
the straight segments' rules no velocity is free of the coordinates: a node's velocity bends
the path on both its segments, and the torque is the one that path needs (rnea along it), so
that a "whip" of one interval costs its acceleration (the midpoint rule's artefact,
:mod:`solvers.residual_action`).  x and p are linear in the segment's nodes c = (v_i, v_(i+1))
(2 n), x_g = X_g c and p_g = P_g c with X_g, P_g constant for a segment length, so that with
J_g = r_x X_g + r_p P_g

    de/dc = 2 h sum_g w_g J_g^T r,
    d2e/dc2 = 2 h sum_g w_g (J_g^T J_g + X_g^T C_xx X_g + X_g^T C_xp P_g + P_g^T C_xp^T X_g),

and the flow's mass G = sum_g w_g r_p^T r_p on each segment, as the other rules'.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from motionsketch_cli.model.base import Model

#: Gauss-Legendre points a segment.
POINTS = 5


def _basis(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The four Hermite functions, their first and second derivatives in s, each (4, len(s))."""
    value = np.array([2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, 3 * s**2 - 2 * s**3,
                      s**3 - s**2])
    first = np.array([6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, 6 * s - 6 * s**2, 3 * s**2 - 2 * s])
    second = np.array([12 * s - 6, 6 * s - 4, 6 - 12 * s, 6 * s - 2])
    return value, first, second


@lru_cache(maxsize=16)
def maps(nq: int, h: float, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, P, w): the maps of a segment's nodes (v_i, v_(i+1)) (2 n) to the state and its
    rate at the Gauss points, each (POINTS, n, 2 n), and the points' weights (sum 1)."""
    s, w = np.polynomial.legendre.leggauss(POINTS)
    s, w = 0.5 * (s + 1.0), 0.5 * w
    value, first, second = _basis(s)
    # a node's coordinates enter with the Hermite function itself, its velocity with h T times
    # it; q_t = (d/ds) / h, q_tt = (d2/ds2) / h^2
    scale = np.array([1.0, h * T, 1.0, h * T])[:, None]
    q, q_t, q_tt = value * scale, first * scale / h, second * scale / h**2
    eye = np.eye(nq)
    X, P = np.zeros((POINTS, 2 * nq, 4 * nq)), np.zeros((POINTS, 2 * nq, 4 * nq))
    for b in range(4):  # the blocks q_i, w_i, q_(i+1), w_(i+1) of the segment's nodes
        columns = slice(b * nq, (b + 1) * nq)
        X[:, :nq, columns] = q[b][:, None, None] * eye
        X[:, nq:, columns] = (q_t[b] / T)[:, None, None] * eye
        P[:, :nq, columns] = q_t[b][:, None, None] * eye
        P[:, nq:, columns] = (q_tt[b] / T)[:, None, None] * eye
    for a in (X, P):
        a.setflags(write=False)
    return X, P, w


def hermite_path(v: np.ndarray, t: np.ndarray, horizon: float, rate: bool = False
                 ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The Hermite path of the curve v (..., N, n) (its nodes on N evenly spaced points of
    [0, 1]) at the times t (M,) in [0, 1]: the states (the coordinates and their velocities,
    (..., M, n)), and with ``rate`` also their rate x_t = (q_t, q_tt / T) (at a node, its
    segment's on the right: q_tt jumps there)."""
    N, n = v.shape[-2:]
    nq, h, T = n // 2, 1.0 / (N - 1), float(horizon)
    i = np.minimum((np.asarray(t) / h).astype(int), N - 2)
    value, first, second = _basis(np.asarray(t) / h - i)
    ends = (v[..., i, :nq], h * T * v[..., i, nq:], v[..., i + 1, :nq], h * T * v[..., i + 1, nq:])

    def combined(basis: np.ndarray) -> np.ndarray:
        return sum(basis[b][:, None] * ends[b] for b in range(4))

    q, q_t = combined(value), combined(first) / h
    x = np.concatenate([q, q_t / T], axis=-1)
    if not rate:
        return x
    return x, np.concatenate([q_t, combined(second) / (h**2 * T)], axis=-1)


def _points(model: Model, v: np.ndarray, k: float, horizon: float, order: int
            ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    """(h, X, P, w, the residuals' jet at the Gauss points, each (S, POINTS, ...))."""
    N, n = v.shape
    h = 1.0 / (N - 1)
    X, P, w = maps(n // 2, h, float(horizon))
    c = np.concatenate([v[:-1], v[1:]], axis=1)  # (S, 2 n): each segment's nodes
    x, p = np.einsum("gab,jb->jga", X, c), np.einsum("gab,jb->jga", P, c)
    out = model.action_residuals(x, p, k, horizon, order)
    if out is None:
        raise ValueError(f"{type(model).__name__} gives no residuals of its Lagrangian")
    return h, X, P, w, out


def hermite_action(model: Model, v: np.ndarray, k: float, horizon: float) -> float:
    """E_h(v) of the curve v (N, n) on its Hermite path (+inf where it is not finite)."""
    h, _, _, w, (r,) = _points(model, v, k, horizon, 0)
    value = h * float(np.einsum("g,jga,jga->", w, r, r))
    return value if math.isfinite(value) else math.inf


def hermite_action_jet(model: Model, v: np.ndarray, k: float, horizon: float
                       ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(E_h, grad E_h (N, n), the segments' Hessians (N - 1, 2n, 2n), the mass (N, n, n)) at
    the curve v (N, n), as :func:`solvers.descent.action_jet`."""
    N, n = v.shape
    h, X, P, w, (r, r_x, r_p, C_xx, C_xp) = _points(model, v, k, horizon, 2)
    value = h * float(np.einsum("g,jga,jga->", w, r, r))
    J = r_x @ X + r_p @ P  # (S, POINTS, R, 2 n)
    Xt = np.swapaxes(X, -1, -2)
    cross = Xt @ C_xp @ P
    H = (np.swapaxes(J, -1, -2) @ J + Xt @ C_xx @ X + cross + np.swapaxes(cross, -1, -2))
    segments = 2.0 * h * np.einsum("g,jgbd->jbd", w, H)
    seg_grad = 2.0 * h * np.einsum("g,jgrb,jgr->jb", w, J, r)
    grad = np.zeros((N, n))
    grad[:-1] += seg_grad[:, :n]
    grad[1:] += seg_grad[:, n:]
    G = np.einsum("g,jgab->jab", w, np.swapaxes(r_p, -1, -2) @ r_p)
    mass = np.zeros((N, n, n))
    mass[:-1] += 0.5 * h * G
    mass[1:] += 0.5 * h * G
    return value, grad, segments, mass
