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

import functools
from dataclasses import dataclass

import numpy as np

#: The cyclic shifts of (x, y, z): (a x b)_c = a_{c+1} b_{c+2} - a_{c+2} b_{c+1}.
_NEXT, _AFTER = np.array([1, 2, 0]), np.array([2, 0, 1])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis, broadcast (four gathers and three products: on these small
    stacks a quarter faster than the components taken apart and stacked again)."""
    return a[..., _NEXT] * b[..., _AFTER] - a[..., _AFTER] * b[..., _NEXT]


#: Where a's components go in its cross-product matrix, and their signs: skew(a) @ b = a x b.
_SKEW, _SIGN = np.array([[0, 2, 1], [2, 0, 0], [1, 0, 0]]), np.array([[0.0, -1, 1], [1, 0, -1],
                                                                       [-1, 1, 0]])


def skew(a: np.ndarray) -> np.ndarray:
    """The cross-product matrices of the vectors a (..., 3), shape (..., 3, 3)."""
    return a[..., _SKEW] * _SIGN


def crosses(S: np.ndarray, X: np.ndarray) -> np.ndarray:
    """a_i x X_k for the cross-product matrices S = skew(a) (B, n, 3, 3) and vectors X
    (B, K, 3) or (K, 3): shape (B, n, K, 3), as one matmul per configuration (on the
    Panda's shapes three times faster than the broadcast :func:`cross`)."""
    B, n = S.shape[:2]
    K = X.shape[-2]
    return (S.reshape(B, n * 3, 3) @ np.swapaxes(X, -1, -2)).reshape(B, n, 3, K
                                                                     ).transpose(0, 1, 3, 2)


def twists(p: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v, w), shapes (B, n, 3): the joints' spatial twists from a frame's position p (B, 3)
    and its LOCAL_WORLD_ALIGNED Jacobian J (B, 6, n) (zero for joints that do not move it)."""
    w = np.swapaxes(J[:, 3:], 1, 2)
    return np.swapaxes(J[:, :3], 1, 2) - crosses(skew(w), p[:, None, :])[:, :, 0], w


def projected_jet(x: np.ndarray, moves: np.ndarray, e: np.ndarray, v: np.ndarray,
                  w: np.ndarray, order: int, along: bool = False) -> list:
    """[e.x, e.dx[, e.ddx[, e.dddx]]]: the jet of K scalars e_K . x_K, one order more than
    ``order``, for vectors ``x`` (B, K, 3) attached to a frame moved by the twists (v, w)
    (B, n, 3) -- points where ``moves`` (K,) is 1, directions where it is 0 -- along fixed
    world vectors ``e`` (K, 3).  Shapes (B, K), (B, i, K), (B, j, i, K), (B, k, j, i, K);
    derivative axes outermost first (all symmetric).  With ``along`` (and order 2) the
    third derivatives come as a :class:`ThirdAlong`, contracted with directions on demand.

    The second and third derivatives are formed along e from the start (scalar triple
    products, e . (a x b) = a . (b x e)), so that no vector with two or three derivative
    indices is built: with t = moves, y = x x e, u_i = e x w_i, d_j xi_i = [xi_j, xi_i]
    (j < i) and d1 = d x,

        e . d_j d_i x     = dw_ji . y + t dv_ji . e + d1_j . u_i,
        e . d_k d_j d_i x = [F_kji - F_kij] (j < i) + G_kji + G_jki + H_kji,
        F_kji = dw_kj . (w_i x y + t v_i x e) - t dv_kj . u_i,   G_kji = dw_ji . (d1_k x e),
        H_kji = u_i . d_k d_j x = dw_kj . (x x u_i) + t dv_kj . u_i + w_j . (d1_k x u_i).
    """
    t = moves[:, None]
    Sw = skew(w)  # w_i x . = Sw_i .
    d1 = crosses(Sw, x) + t * v[:, :, None]  # (B, i, K, 3)
    out = [np.einsum("bKc,Kc->bK", x, e), np.einsum("biKc,Kc->biK", d1, e)]
    if order == 0:
        return out
    n = v.shape[1]
    later = _later(n)[..., None]  # later[j, i] = 1 for j < i: j moves axis i
    wv = crosses(Sw, v)  # w_j x v_i, (B, j, i, 3)
    dv = later * (wv - wv.transpose(0, 2, 1, 3))  # d_j v_i = [xi_j, xi_i]_v
    dw = later * crosses(Sw, w)
    dxi = np.concatenate([dw, dv], -1)  # (B, j, i, 6)
    y = cross(x, e[None])  # (B, K, 3)
    u = -crosses(Sw, e)  # e x w_i, (B, i, K, 3)
    # e . d2 = dw . y + t dv . e (one matmul) + d1_j . u_i (K a batch axis)
    ye = np.concatenate([y, np.broadcast_to(t * e, y.shape)], -1)  # (B, K, 6)
    d1u = np.moveaxis(d1, 2, 1) @ np.moveaxis(u, 2, 1).transpose(0, 1, 3, 2)  # (B, K, j, i)
    out.append(_dot(dxi, ye) + np.moveaxis(d1u, 1, -1))
    if order == 1:
        return out
    E = e[None, None]  # (1, 1, K, 3)
    Z = crosses(Sw, y) + t * crosses(skew(v), e)  # (B, i, K, 3)
    Zu = np.concatenate([Z, -t * u], -1)  # F_kji = dxi_kj . Zu_i
    Xu = np.concatenate([cross(x[:, None], u), t * u], -1)  # H_kji = dxi_kj . Xu_i + ...
    if along:
        out.append(ThirdAlong(later[..., 0], dxi, dw, d1, u, w, Zu, Xu, E))
        return out
    F = _dot(dxi, Zu)  # (B, k, j, i, K)
    G = _dot(cross(d1, E), dw).transpose(0, 1, 3, 4, 2)  # dw_ji . (d1_k x e), (B, k, j, i, K)
    H = _dot(dxi, Xu) + _dot(w, cross(d1[:, :, None], u[:, None])).transpose(0, 2, 1, 3, 4)
    out.append(later[..., 0, None] * (F - F.transpose(0, 1, 3, 2, 4)) + G
               + G.transpose(0, 2, 1, 3, 4) + H)
    return out


@dataclass(frozen=True)
class ThirdAlong:
    """The third derivatives of :func:`projected_jet` contracted over their first index with
    directions, without the n^3 tensor: ``along(V)[b, l, j, i, K] = sum_k V[b, l, k]
    e . d_k d_j d_i x`` (shapes V (B, L, n) -> (B, L, n, n, K)).

    Each term of the third derivative is linear in the factor carrying k (dxi_kj, d1_k or,
    in G_jki, dw_ki), so the contraction goes into that factor first: with
    dxi_Vj = sum_k V_k dxi_kj, d1_V = sum_k V_k d1_k and dw_Vi = sum_k V_k dw_ki,

        sum_k V_k e . d_k d_j d_i x = [dxi_Vj . Zu_i - dxi_Vi . Zu_j] (j < i)
            + dw_ji . (d1_V x e) + dw_Vi . (d1_j x e) + dxi_Vj . Xu_i + w_j . (d1_V x u_i),

    O(L n^2 K) products instead of O(n^3 K): the Newton matrix of the projector form needs
    its covectors' second derivatives only along p and P p (:func:`model.projector.geodesic_terms`).
    """

    later: np.ndarray  # (n, n): 1 where j < i
    dxi: np.ndarray  # (B, k, j, 6): d_k xi_j = [dw, dv]
    dw: np.ndarray  # (B, k, j, 3)
    d1: np.ndarray  # (B, k, K, 3): d_k x
    u: np.ndarray  # (B, i, K, 3): e x w_i
    w: np.ndarray  # (B, j, 3)
    Zu: np.ndarray  # (B, i, K, 6)
    Xu: np.ndarray  # (B, i, K, 6)
    E: np.ndarray  # (1, 1, K, 3)

    def __call__(self, V: np.ndarray) -> np.ndarray:
        B, n = self.w.shape[:2]
        L, K = V.shape[1], self.u.shape[2]

        def contract(a: np.ndarray) -> np.ndarray:  # sum_k V_k a_k, a (B, k, ...)
            return (V @ a.reshape(B, n, -1)).reshape((B, L) + a.shape[2:])

        dxiV, d1V, dwV = contract(self.dxi), contract(self.d1), contract(self.dw)
        F = _dot(dxiV, self.Zu)  # (B, L, j, i, K)
        T = self.later[..., None] * (F - F.transpose(0, 1, 3, 2, 4))
        T += _dot(cross(d1V, self.E), self.dw).transpose(0, 1, 3, 4, 2)
        T += _dot(cross(self.d1, self.E), dwV).transpose(0, 3, 1, 4, 2)
        T += _dot(dxiV, self.Xu)
        T += _dot(self.w, cross(d1V[:, :, None], self.u[:, None])).transpose(0, 2, 1, 3, 4)
        return T.reshape(B, L, n, n, K)


@functools.lru_cache(maxsize=16)
def _later(n: int) -> np.ndarray:
    """The (n, n) mask of joint pairs j < i (joint j moves joint i's axis), read-only."""
    later = np.triu(np.ones((n, n)), 1)
    later.flags.writeable = False
    return later


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """c[b, I..., J...] = sum_c a[b, I..., c] b[b, J..., c]: one matmul per configuration
    (several times faster than the equivalent einsum on these shapes)."""
    B, c = a.shape[0], a.shape[-1]
    out = a.reshape(B, -1, c) @ b.reshape(B, -1, c).transpose(0, 2, 1)
    return out.reshape(a.shape[:-1] + b.shape[1:-1])
