"""Derivatives of a robot frame's position and of directions fixed in it, to third order,
from the twists of the joints that move it (numpy only).

In a chain of one-coordinate joints, column i of a frame's world Jacobian
(LOCAL_WORLD_ALIGNED) holds joint i's world axis w_i and the velocity of the frame's
origin, J_v,i = w_i x p + v_i, where xi_i = (v_i, w_i) is the joint's spatial twist (at the
world origin; a prismatic joint has w_i = 0).  A joint moves only the axes after it:

    d xi_i / d q_j = [xi_j, xi_i]  for j < i,  0 otherwise,
    [xi_j, xi_i]   = (w_j x v_i - w_i x v_j,  w_j x w_i)

(the product of exponentials; Murray, Li & Sastry, A Mathematical Introduction to Robotic
Manipulation, ch. 3).  A point p fixed in the frame moves as d_i p = w_i x p + v_i, a
direction u as d_i u = w_i x u, and the product rule gives the rest:

    d_j d_i p     = (d_j w_i) x p + w_i x d_j p + d_j v_i,
    d_k d_j d_i p = (d_k d_j w_i) x p + (d_j w_i) x d_k p + (d_k w_i) x d_j p
                    + w_i x d_k d_j p + d_k d_j v_i,

the same for u without the v terms.  Exact to rounding, from one Jacobian per configuration:
neither Pinocchio's kinematic Hessians nor differences of them are needed for the Newton
matrix's third derivatives (checked against finite differences in ``tests/test_robots.py``).
Joint order is Pinocchio's: a joint's parent comes before it.
"""

from __future__ import annotations

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis, broadcast."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def twists(p: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v, w), shapes (B, n, 3): the joints' spatial twists from a frame's position p (B, 3)
    and its LOCAL_WORLD_ALIGNED Jacobian J (B, 6, n) (zero for joints that do not move it)."""
    w = np.swapaxes(J[:, 3:], 1, 2)
    return np.swapaxes(J[:, :3], 1, 2) - cross(w, p[:, None, :]), w


def projected_jet(x: np.ndarray, moves: np.ndarray, e: np.ndarray, v: np.ndarray,
                  w: np.ndarray, order: int) -> list[np.ndarray]:
    """[e.x, e.dx[, e.ddx[, e.dddx]]]: the jet of K scalars e_K . x_K, one order more than
    ``order``, for vectors ``x`` (B, K, 3) attached to a frame moved by the twists (v, w)
    (B, n, 3) -- points where ``moves`` (K,) is 1, directions where it is 0 -- along fixed
    world vectors ``e`` (K, 3).  Shapes (B, K), (B, i, K), (B, j, i, K), (B, k, j, i, K);
    derivative axes outermost first (all symmetric).

    The third derivative is formed along e from the start (scalar triple products,
    e . (a x b) = a . (b x e)), so no (n^3, K, 3) vector and no second derivative of the
    twists is built: with dxi_kj = d_k xi_j and Z_i = w_i x (x x e) + t v_i x e,
    Y_i = t w_i x e, and F[k, j, i] = dw_kj . Z_i + dv_kj . Y_i,

        e . (d_k d_j xi_i terms) = [F[k, j, i] - F[k, i, j]]   (j < i),
        e . d_k d_j d_i x = that + dw_ji . (d_k x x e) + dw_ki . (d_j x x e)
                            + w_i . (d_k d_j x x e).
    """
    t = moves[:, None]
    d1 = cross(w[:, :, None], x[:, None]) + t * v[:, :, None]  # (B, i, K, 3)
    out = [np.einsum("bKc,Kc->bK", x, e), np.einsum("biKc,Kc->biK", d1, e)]
    if order == 0:
        return out
    n = v.shape[1]
    later = np.triu(np.ones((n, n)), 1)  # later[j, i] = 1 for j < i: joint j moves axis i
    vj, wj, vi, wi = v[:, :, None], w[:, :, None], v[:, None], w[:, None]
    dv = later[..., None] * (cross(wj, vi) - cross(wi, vj))  # d_j v_i = [xi_j, xi_i]_v
    dw = later[..., None] * cross(wj, wi)
    d2 = (cross(dw[:, :, :, None], x[:, None, None]) + cross(w[:, None, :, None], d1[:, :, None])
          + t * dv[:, :, :, None])  # (B, j, i, K, 3)
    out.append(np.einsum("bjiKc,Kc->bjiK", d2, e))
    if order == 1:
        return out
    E = e[None, None]  # (1, 1, K, 3)
    y = cross(x, e[None])  # (B, K, 3)
    Z = cross(w[:, :, None], y[:, None]) + t * cross(v[:, :, None], E)  # (B, i, K, 3)
    Y = t * cross(w[:, :, None], E)
    F = _dot(np.concatenate([dw, dv], -1), np.concatenate([Z, Y], -1))  # (B, k, j, i, K)
    G = _dot(cross(d1, E), dw).transpose(0, 1, 3, 4, 2)  # dw_ji . (d_k x x e), (B, k, j, i, K)
    H = _dot(cross(d2, e[None, None, None]), w).transpose(0, 1, 2, 4, 3)  # w_i . (d_k d_j x x e)
    out.append(later[:, :, None] * (F - F.transpose(0, 1, 3, 2, 4)) + G
               + G.transpose(0, 2, 1, 3, 4) + H)
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """c[b, I..., J...] = sum_c a[b, I..., c] b[b, J..., c]: one matmul per configuration
    (several times faster than the equivalent einsum on these shapes)."""
    B, c = a.shape[0], a.shape[-1]
    out = a.reshape(B, -1, c) @ b.reshape(B, -1, c).transpose(0, 2, 1)
    return out.reshape(a.shape[:-1] + b.shape[1:-1])
