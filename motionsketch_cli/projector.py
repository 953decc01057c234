"""The basis-free metric G = k Q + P and its jets, from the covectors alone (numpy only).

With A = F_c (shape (n, m), the inadmissible covectors as columns, of full
rank m), W = A^T A and A^+ = W^-1 A^T:

    Q = A A^+        the orthogonal projector on span(F_c),
    P = I - Q        the projector on the admissible directions,
    G = k Q + P = I + (k - 1) Q.

G needs no admissible basis, is smooth wherever F_c has full rank, and depends
only on the constraint set: any A T with T invertible (equations rescaled,
combined) gives the same Q.  Its eigenvalues are k (on span F_c) and 1, so
cond G = k exactly.  The jets follow from those of A alone; along a state
direction i, with X_i = P (d_i A) A^+,

    d_i Q = X_i + X_i^T,
    d_j d_i Q = Y_ij + Y_ij^T,
    Y_ij = -(d_j Q)(d_i A) A^+ + P (d_i d_j A) A^+ + P (d_i A)(d_j A^+),
    d_j A^+ = W^-1 (d_j A)^T P - A^+ (d_j A) A^+

(differentiate Q = A W^-1 A^T and use A^+ A = I, Q A = A).  Checked against
finite differences in ``tests/test_projector.py``.
"""

from __future__ import annotations

import numpy as np


def projector_jet(A: np.ndarray, dA: np.ndarray | None = None,
                  ddA: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """(Q,), (Q, dQ) or (Q, dQ, ddQ), the projector on span(A) and its derivatives.

    Parameters
    ----------
    A : ndarray, shape (..., n, m)
        Columns of full rank m.
    dA : ndarray, shape (..., r, n, m), optional
        dA[..., a] = dA/dx_a along r state directions.
    ddA : ndarray, shape (..., r, r, n, m), optional

    Returns
    -------
    Q (..., n, n), dQ (..., r, n, n), ddQ (..., r, r, n, n).
    """
    n = A.shape[-2]
    if A.shape[-1] == 0:  # no covectors: Q = 0 and so are its derivatives
        zeros = [np.zeros(A.shape[:-2] + (n, n))]
        zeros += [np.zeros(d.shape[:-2] + (n, n)) for d in (dA, ddA) if d is not None]
        return tuple(zeros)
    AT = np.swapaxes(A, -1, -2)
    Winv = np.linalg.inv(AT @ A)
    Ap = Winv @ AT
    Q = A @ Ap
    if dA is None:
        return (Q,)
    P = np.eye(n) - Q
    Pb = P[..., None, :, :]
    PdA = Pb @ dA
    X = PdA @ Ap[..., None, :, :]
    dQ = X + np.swapaxes(X, -1, -2)
    if ddA is None:
        return Q, dQ
    dAAp = dA @ Ap[..., None, :, :]
    dAp = Winv[..., None, :, :] @ np.swapaxes(dA, -1, -2) @ Pb - Ap[..., None, :, :] @ dAAp
    Y = (-(dQ[..., None, :, :, :] @ dAAp[..., :, None, :, :])
         + P[..., None, None, :, :] @ ddA @ Ap[..., None, None, :, :]
         + PdA[..., :, None, :, :] @ dAp[..., None, :, :, :])
    return Q, dQ, Y + np.swapaxes(Y, -1, -2)


def projector_metric(jet: tuple[np.ndarray, ...], k: float) -> tuple[np.ndarray, ...]:
    """The jet of G = I + (k - 1) Q from the jet of Q (:func:`projector_jet`)."""
    n = jet[0].shape[-1]
    return (np.eye(n) + (k - 1) * jet[0], *((k - 1) * d for d in jet[1:]))


def admissible_projector(A: np.ndarray, dA: np.ndarray | None = None
                         ) -> tuple[np.ndarray, ...]:
    """(P,) or (P, dP): P = I - Q, the projector on the admissible directions, and its
    derivatives (the generators of the projected control system xdot = P(x) u)."""
    jet = projector_jet(A, dA)
    n = A.shape[-2]
    return (np.eye(n) - jet[0], *(-d for d in jet[1:]))


def geodesic_terms(A: np.ndarray, dA: np.ndarray, ddA: np.ndarray | None, active: np.ndarray,
                   p: np.ndarray, a: np.ndarray | None, k: float) -> tuple[np.ndarray, ...]:
    """The covariant geodesic terms of G = I + (k - 1) Q straight from the covectors' jet,
    without forming the r^2 n^2 numbers of G's second derivatives.

    With c = k - 1, w = A^+ p, z = P p, D = sum_k p_k d_k A, U_r = (d_r Q) p and
    d_r Q y = P (d_r A)(A^+ y) + A^+T (d_r A)^T (P y) (from :func:`projector_jet`),
    the force of eq. (10) and the Jacobian blocks of R = G a + b (:mod:`lagrangian`) are

        b        = c [P D w + A^+T D^T z] - c/2 grad(p^T Q p),  d_l (p^T Q p) = 2 z^T d_l A w,
        R_p      = c [P D A^+ + (P D A^+)^T] + c U_m on column m - c U_l on row l,
        R_x[:,m] = c [e_m + (d_m Q) a] - c/2 H[m, :] on the active rows,
        e_m      = sum_k p_k (d_m d_k Q) p = Z_m p + Z_m^T p,
        Z_m      = -(d_m Q) D A^+ + P (sum_k p_k d_k d_m A) A^+ + P D (d_m A^+),
        H[m, l]  = d_m d_l (p^T Q p) = 2 [-U_m^T d_l A w + z^T d_l d_m A w + z^T d_l A q_m],
        q_m      = (d_m A^+) p = W^-1 (d_m A)^T z - A^+ (d_m A) w,

    all of them products of vectors with d_i A and d_i d_j A: a cost of about r^2 n m per
    point instead of the r^2 n^3 of the full jet (tested against it).

    Parameters
    ----------
    A, dA, ddA : ndarray, shapes (M, n, m), (M, r, n, m), (M, r, r, n, m)
        The jet of F_c with derivative axes over the ``active`` states.
    active : ndarray of int, shape (r,)
    p, a : ndarray, shape (M, n)
        v_t and v_tt (``a`` is not used without ``ddA``).
    k : float

    Returns
    -------
    (G, b) without ``ddA``; (G, R, R_x, R_p) with it.
    """
    E = np.einsum
    n = A.shape[-2]
    c = k - 1.0
    if A.shape[-1] == 0:  # no covectors: G = I, no force
        G = np.broadcast_to(np.eye(n), p.shape + (n,)).copy()
        if ddA is None:
            return G, np.zeros_like(p)
        return G, a.copy(), np.zeros(p.shape + (n,)), np.zeros(p.shape + (n,))
    AT = np.swapaxes(A, -1, -2)
    Winv = np.linalg.inv(AT @ A)
    Ap = Winv @ AT  # A^+, (M, m, n)
    P = np.eye(n) - A @ Ap
    G = np.eye(n) + c * (A @ Ap)
    pa = p[:, active]

    def dQ(dA_y: np.ndarray, dAT_Py: np.ndarray) -> np.ndarray:
        """d_r Q y for every r, from d_r A (A^+ y) (M, r, n) and (d_r A)^T P y (M, r, m)."""
        return E("bij,brj->bri", P, dA_y) + E("bai,bra->bri", Ap, dAT_Py)

    w = E("bai,bi->ba", Ap, p)
    z = E("bij,bj->bi", P, p)
    D = E("bria,br->bia", dA, pa)
    Dw, DTz = E("bia,ba->bi", D, w), E("bia,bi->ba", D, z)
    dAw, dATz = E("bria,ba->bri", dA, w), E("bria,bi->bra", dA, z)
    U = dQ(dAw, dATz)
    b = c * (E("bij,bj->bi", P, Dw) + E("bai,ba->bi", Ap, DTz))
    b[:, active] -= c * E("bi,bri->br", z, dAw)
    if ddA is None:
        return G, b
    R = E("bij,bj->bi", G, a) + b
    PDAp = E("bij,bja,bak->bik", P, D, Ap)
    Rp = c * (PDAp + np.swapaxes(PDAp, -1, -2))
    Rp[:, :, active] += c * np.swapaxes(U, -1, -2)
    Rp[:, active, :] -= c * U
    q = E("bac,brc->bra", Winv, dATz) - E("bai,bri->bra", Ap, dAw)
    DD = E("bsria,bs->bria", ddA, pa)  # sum_k p_k d_k d_r A
    ApDw, PDw = E("bai,bi->ba", Ap, Dw), E("bij,bj->bi", P, Dw)
    Zp = (-dQ(E("bria,ba->bri", dA, ApDw), E("bria,bi->bra", dA, PDw))
          + E("bij,brj->bri", P, E("bria,ba->bri", DD, w))
          + E("bij,brj->bri", P, E("bja,bra->brj", D, q)))
    WDTz, ApTDTz = E("bac,bc->ba", Winv, DTz), E("bai,ba->bi", Ap, DTz)
    ZTp = (-E("bai,bra->bri", Ap, E("bja,brj->bra", D, U))
           + E("bai,bra->bri", Ap, E("bria,bi->bra", DD, z))
           + E("bij,brj->bri", P, E("bria,ba->bri", dA, WDTz))
           - E("bai,bra->bri", Ap, E("bria,bi->bra", dA, ApTDTz)))
    Ua = dQ(E("bria,ba->bri", dA, E("bai,bi->ba", Ap, a)),
            E("bria,bi->bra", dA, E("bij,bj->bi", P, a)))
    H = 2 * (-E("bri,bsi->brs", U, dAw) + E("bi,bsria,ba->brs", z, ddA, w)
             + E("bsa,bra->brs", dATz, q))
    Rx = np.zeros(p.shape + (n,))
    Rx[:, :, active] = c * np.swapaxes(Zp + ZTp + Ua, -1, -2)
    Rx[:, active[:, None], active] -= 0.5 * c * np.swapaxes(H, -1, -2)
    return G, R, Rx, Rp
