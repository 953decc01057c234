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

import functools

import numpy as np

from motionsketch_cli.model import connection
from motionsketch_cli.model.base import Model, active_index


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
    Winv = np.moveaxis(gram_inverse(np.moveaxis(AT @ A, (-2, -1), (0, 1))), (0, 1), (-2, -1))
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


def covector_metric(model: Model, x: np.ndarray, k: float, order: int = 0
                    ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """The projector form's metric jet (:meth:`model.base.Model.metric`) from the model's
    covectors' jet, over their active states, with the model's obstacle barrier applied as a
    conformal factor (:func:`connection.conformal`) where it has one."""
    A, active = model.covectors(x, order)
    jet = projector_metric(projector_jet(*A), k)
    if model.has_barrier and order == 0 and model.barrier_value is not None:
        jet = connection.conformal(jet, (model.barrier_value(x), None, None))  # the value only
    elif model.has_barrier:
        b, db, ddb = model.barrier(x)
        jet = connection.conformal(jet, (b, db[..., active], ddb[..., active[:, None], active]))
    return jet, active


def gram_inverse(W: np.ndarray) -> np.ndarray:
    """W^-1 for symmetric positive definite W of shape (m, m, ...), points last: the
    adjugate in closed form for m <= 3 (elementwise over the points, some ten times
    faster than ``np.linalg.inv`` on stacks of tiny matrices), ``np.linalg.inv`` beyond."""
    m = W.shape[0]
    if m == 1:
        return 1.0 / W
    out = np.empty_like(W)
    if m == 2:
        a, b, d = W[0, 0], W[0, 1], W[1, 1]
        inv = 1.0 / (a * d - b * b)
        out[0, 0], out[1, 1] = d * inv, a * inv
        out[0, 1] = out[1, 0] = -b * inv
        return out
    if m == 3:
        a, b, c = W[0, 0], W[0, 1], W[0, 2]
        d, e, f = W[1, 1], W[1, 2], W[2, 2]
        A00, A01, A02 = d * f - e * e, c * e - b * f, b * e - c * d
        A11, A12, A22 = a * f - c * c, b * c - a * e, a * d - b * b
        inv = 1.0 / (a * A00 + b * A01 + c * A02)
        out[0, 0], out[1, 1], out[2, 2] = A00 * inv, A11 * inv, A22 * inv
        out[0, 1] = out[1, 0] = A01 * inv
        out[0, 2] = out[2, 0] = A02 * inv
        out[1, 2] = out[2, 1] = A12 * inv
        return out
    return np.moveaxis(np.linalg.inv(np.moveaxis(W, (0, 1), (-2, -1))), (-2, -1), (0, 1))


def projected_velocity(A: np.ndarray, dA: np.ndarray | None, active: np.ndarray,
                       u: np.ndarray) -> tuple[np.ndarray, ...]:
    """P, f = P u and, with ``dA``, f_x = d(P u)/dx (= -(d_r Q) u on the active columns), for
    the projected control system xdot = P(x) u; points last as in :func:`_terms_points_last`.

    Shapes: A (n, m, M), dA (r, n, m, M), u (n, M) -> P (n, n, M), f (n, M), f_x (n, n, M).
    """
    E = np.einsum
    n, m = A.shape[:2]
    eye = np.eye(n)[:, :, None]
    if m == 0:
        P = np.broadcast_to(eye, (n, n) + u.shape[1:]).copy()
        return (P, u.copy()) if dA is None else (P, u.copy(), np.zeros_like(P))
    Winv = gram_inverse(E("iab,icb->acb", A, A))
    Ap = E("acb,icb->aib", Winv, A)
    w = E("aib,ib->ab", Ap, u)
    f = u - E("iab,ab->ib", A, w)  # P u
    P = eye - E("iab,ajb->ijb", A, Ap)
    if dA is None:
        return P, f
    dQu = (E("ijb,rjb->rib", P, E("riab,ab->rib", dA, w))
           + E("aib,rab->rib", Ap, E("riab,ib->rab", dA, f)))
    f_x = np.zeros((n, n) + u.shape[1:])
    f_x[:, active] = -dQu.transpose(1, 0, 2)
    return P, f, f_x


#: Up to this many points (and from this many states on, at any number) the terms are
#: computed by :func:`_terms_points_first`: matmul over stacks of tiny matrices costs little
#: per call, and a solve on a few dozen Chebyshev nodes is all per-call cost (vertical arm,
#: 14 nodes: 126 against 168-208 us; the Panda, n = 7: 184 against 350 us).  Beyond it the
#: einsums of :func:`_terms_points_last`, whose inner loops run over the points, are faster
#: (248 points, n = 4: 762 against 1019 us).
POINTS_FIRST_MAX, POINTS_FIRST_STATES = 64, 6


def geodesic_terms(A: np.ndarray, dA: np.ndarray, ddA: np.ndarray | None,
                   active: np.ndarray, p: np.ndarray, a: np.ndarray | None,
                   k: float, velocity_derivative: bool = False) -> tuple[np.ndarray, ...]:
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

    all of them products of vectors with d_i A and d_i d_j A (tested against the full jet).
    Two layouts compute them, chosen by size (:data:`POINTS_FIRST_MAX`); both agree with
    the full jet to rounding.

    Parameters
    ----------
    A, dA, ddA : ndarray, shapes (M, n, m), (M, r, n, m), (M, r, r, n, m)
        The jet of F_c with derivative axes over the ``active`` states.  Where F_c is a
        gradient (d_s d_r A_ij symmetric in s, r, i), ``ddA`` may instead be a callable
        ``along(V)`` -> sum_s V[:, l, s] ddA[:, s], shape (M, L, r, n, m): the terms need
        it only along p and z (``Model.covectors_along``; computed points first).
    active : ndarray of int, shape (r,)
    p, a : ndarray, shape (M, n)
        v_t and v_tt (``a`` unused without ``ddA``).
    velocity_derivative : bool
        With ``ddA``, also return (d_r G) p = c U_r, shape (M, r, n): what the obstacle
        barrier's factor on G needs besides (:class:`lagrangian.ProjectorRiemannian`).

    Returns
    -------
    (G, b) without ``ddA``, shapes (M, n, n), (M, n); (G, R, R_x, R_p) with it (and
    (d_r G) p with ``velocity_derivative``).
    """
    M, n = p.shape
    if M <= POINTS_FIRST_MAX or n >= POINTS_FIRST_STATES or callable(ddA):
        out = _terms_points_first(A, dA, ddA, active, p, a, k)
    else:
        soa = [np.ascontiguousarray(np.moveaxis(J, 0, -1)) for J in (A, dA)]
        soa.append(None if ddA is None else np.ascontiguousarray(np.moveaxis(ddA, 0, -1)))
        out = tuple(np.moveaxis(t, -1, 0) for t in _terms_points_last(
            *soa, active, p.T, None if a is None else a.T, k))
    return out if velocity_derivative or ddA is None else out[:4]


@functools.lru_cache(maxsize=32)
def _identity(n: int) -> np.ndarray:
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def _terms_points_first(A: np.ndarray, dA: np.ndarray, ddA: np.ndarray | None,
                        active: np.ndarray, p: np.ndarray, a: np.ndarray | None,
                        k: float) -> tuple[np.ndarray, ...]:
    """:func:`geodesic_terms` by matmul over stacks (points first), the vectors as rows."""
    M, n, m = A.shape
    c = k - 1.0
    eye = _identity(n)
    if m == 0:  # no covectors: G = I, no force
        G = np.broadcast_to(eye, (M, n, n)).copy()
        if ddA is None:
            return G, np.zeros_like(p)
        return G, a.copy(), np.zeros((M, n, n)), np.zeros((M, n, n)), np.zeros((M, dA.shape[1], n))
    col, row = active_index(active)
    r = dA.shape[1]
    AT = A.transpose(0, 2, 1)
    Winv = np.linalg.inv(AT @ A)
    Ap = Winv @ AT
    ApT = Ap.transpose(0, 2, 1)
    Q = A @ Ap
    P, G = eye - Q, eye + c * Q
    second = ddA is not None
    X = np.empty((M, n, 2 if second else 1))  # p (and a) as columns
    X[:, :, 0] = p
    if second:
        X[:, :, 1] = a
    Xw = Ap @ X
    Xz = X - A @ Xw  # P y = y - A A^+ y
    w, z = Xw[:, :, 0], Xz[:, :, 0]
    pa = p[:, col]
    D = (pa[:, None, :] @ dA.reshape(M, r, n * m)).reshape(M, n, m)
    Dw, DTz = D @ Xw[:, :, :1], D.transpose(0, 2, 1) @ Xz[:, :, :1]
    ApTDTz, ApDw = ApT @ DTz, Ap @ Dw
    PDw = Dw - A @ ApDw
    b = c * (PDw + ApTDTz)[:, :, 0]
    if not second:
        b[:, col] -= c * ((dA @ Xw[:, None, :, :1])[..., 0] @ z[:, :, None])[..., 0]
        return G, b
    # d_r A and (d_r A)^T on the vectors they meet, as columns: (M, r, n, 2), (M, r, m, 2)
    Ym = np.empty((M, m, 2))
    Ym[:, :, 0], Ym[:, :, 1] = w, (Xw[:, :, 1:] - ApDw + Winv @ DTz)[:, :, 0]
    Yn = np.empty((M, n, 2))
    Yn[:, :, 0], Yn[:, :, 1] = z, (Xz[:, :, 1:] - PDw - ApTDTz)[:, :, 0]
    dAY, dATY = dA @ Ym[:, None], dA.transpose(0, 1, 3, 2) @ Yn[:, None]
    dAw, dATz = dAY[..., 0], dATY[..., 0]  # rows r: d_r A w, (d_r A)^T z
    U = dAw @ P + dATz @ Ap  # rows U_r = (d_r Q) p
    b[:, col] -= c * (dAw @ z[:, :, None])[..., 0]
    R = a + c * (a - Xz[:, :, 1]) + b  # G a + b
    PDAp = (P @ D) @ Ap
    Rp = c * (PDAp + PDAp.transpose(0, 2, 1))
    cU = c * U
    Rp[:, :, col] += cU.transpose(0, 2, 1)
    Rp[:, col, :] -= cU
    q = dATz @ Winv - dAw @ ApT  # rows q_r = (d_r A^+) p
    if callable(ddA):  # gradient covectors: d_s d_r A_ij symmetric in s, r, i
        T = ddA(np.stack([pa, z[:, col]], 1))  # along p and z: (M, 2, r, n, m)
        DD, Hzz = T[:, 0], (T[:, 1][:, :, col] @ w[:, None, :, None])[..., 0]
    else:
        DD = (pa[:, None, :] @ ddA.reshape(M, r, r * n * m)).reshape(M, r, n, m)
        Hzz = ((z[:, None, None, None, :] @ ddA) @ w[:, None, None, :, None])[..., 0, 0]
    # DD = sum_s p_s d_s d_r A, Hzz[s, r] = z^T (d_s d_r A) w
    S1 = (DD @ w[:, None, :, None])[..., 0] + q @ D.transpose(0, 2, 1)
    S2 = (z[:, None, None, :] @ DD)[:, :, 0] - U @ D
    # e_m + (d_m Q) a = P (d_m A y_m + S1_m) + A^+T ((d_m A)^T y_n + S2_m)
    e = (dAY[..., 1] + S1) @ P + (dATY[..., 1] + S2) @ Ap
    H = 2 * (Hzz + dATz @ q.transpose(0, 2, 1) - dAw @ U.transpose(0, 2, 1))
    Rx = np.zeros((M, n, n))
    Rx[:, :, col] = c * e.transpose(0, 2, 1)
    Rx[:, row, col] -= 0.5 * c * H
    return G, R, Rx, Rp, cU


def _terms_points_last(A: np.ndarray, dA: np.ndarray, ddA: np.ndarray | None,
                       active: np.ndarray, p: np.ndarray, a: np.ndarray | None,
                       k: float) -> tuple[np.ndarray, ...]:
    """:func:`geodesic_terms` by einsum with the points the *last* axis of every array
    (shapes (n, m, M), (r, n, m, M), ...), so that each contraction runs over the points
    in its inner loop."""
    E = np.einsum
    n, m = A.shape[:2]
    c = k - 1.0
    eye = np.eye(n)[:, :, None]
    col, row = active_index(active)  # a slice indexes much faster than a list
    if m == 0:  # no covectors: G = I, no force
        G = np.broadcast_to(eye, (n, n) + p.shape[1:]).copy()
        if ddA is None:
            return G, np.zeros_like(p)
        zeros = np.zeros((n, n) + p.shape[1:])
        return G, a.copy(), zeros, zeros.copy(), np.zeros((dA.shape[0], n) + p.shape[1:])
    Winv = gram_inverse(E("iab,icb->acb", A, A))
    Ap = E("acb,icb->aib", Winv, A)
    Q = E("iab,ajb->ijb", A, Ap)
    P, G = eye - Q, eye + c * Q
    second = ddA is not None
    X = np.stack([p, a]) if second else p[None]
    Xw = E("aib,kib->kab", Ap, X)
    Xz = X - E("iab,kab->kib", A, Xw)  # P y = y - A A^+ y
    w, z = Xw[0], Xz[0]
    pa = p[col]
    D = E("riab,rb->iab", dA, pa)
    Dw, DTz = E("iab,ab->ib", D, w), E("iab,ib->ab", D, z)
    ApTDTz = E("aib,ab->ib", Ap, DTz)
    ApDw = E("aib,ib->ab", Ap, Dw)
    PDw = Dw - E("iab,ab->ib", A, ApDw)
    b = c * (PDw + ApTDTz)
    if not second:
        b[col] -= c * E("ib,riab,ab->rb", z, dA, w)
        return G, b
    # d_r A and (d_r A)^T on the vectors they meet: (4, r, n, M) and (4, r, m, M)
    Ym = np.empty((4,) + w.shape)
    Ym[:2], Ym[2], Ym[3] = Xw, ApDw, E("acb,cb->ab", Winv, DTz)
    Yn = np.empty((4,) + z.shape)
    Yn[:2], Yn[2], Yn[3] = Xz, PDw, ApTDTz
    dAY, dATY = E("riab,kab->krib", dA, Ym), E("riab,kib->krab", dA, Yn)
    PdAY = E("ijb,krjb->krib", P, dAY)
    ApTdATY = E("aib,krab->krib", Ap, dATY)
    U = PdAY[0] + ApTdATY[0]  # (d_r Q) p
    b[col] -= c * E("ib,rib->rb", z, dAY[0])
    R = a + c * (a - Xz[1]) + b  # G a + b
    PDAp = E("icb,cjb->ijb", D - E("iab,acb->icb", A, E("aib,icb->acb", Ap, D)), Ap)
    Rp = c * (PDAp + PDAp.transpose(1, 0, 2))
    Rp[:, col] += c * U.transpose(1, 0, 2)
    Rp[col, :] -= c * U
    q = E("acb,rcb->rab", Winv, dATY[0]) - E("aib,rib->rab", Ap, dAY[0])
    ddAw = E("lmiab,ab->lmib", ddA, w)  # d_l d_m A w
    ddATz = E("lmiab,ib->lmab", ddA, z)
    S1 = E("srib,sb->rib", ddAw, pa) + E("iab,rab->rib", D, q)
    S2 = E("srab,sb->rab", ddATz, pa) - E("iab,rib->rab", D, U)
    # e_m + (d_m Q) a: -(d_m Q)(D w) + (d_m Q) a + (d_m A^+)^T D^T z + P S1 + A^+T S2
    e = (PdAY[1] - PdAY[2] + PdAY[3] + ApTdATY[1] - ApTdATY[2] - ApTdATY[3]
         + E("ijb,rjb->rib", P, S1) + E("aib,rab->rib", Ap, S2))
    H = 2 * (E("lmab,ab->mlb", ddATz, w) + E("lab,mab->mlb", dATY[0], q)
             - E("mib,lib->mlb", U, dAY[0]))
    Rx = np.zeros((n, n) + p.shape[1:])
    Rx[:, col] = c * e.transpose(1, 0, 2)
    Rx[row, col] -= 0.5 * c * H.transpose(1, 0, 2)
    return G, R, Rx, Rp, c * U
