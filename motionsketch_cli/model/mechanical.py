"""The mechanical form shared by both backends (numpy only): the input weights of a
Lagrangian system M(q) qdd + C(q, qd) qd + grad V(q) = B tau.

With the state X = (q, v) and the frame F_c = [(I, 0), (0, M^-1 B_perp)], F = [F_c F_d]
(:mod:`backends.symbolic.mechanics`, :mod:`backends.pinocchio.dynamic`), the affine GHF's
Lagrangian is k |qd - v|^2 + tau^T W tau with W = S^-T diag(k.., 1..) S^-1, S = [B_perp B].
"""

from __future__ import annotations

import numpy as np


def _orthonormal_complement(B: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the directions orthogonal to B's columns (unit vectors where
    B selects coordinates), shape (n_q, n_q - p)."""
    nq, p = B.shape
    if p == nq:
        return np.zeros((nq, 0))
    selected = (np.abs(B) > 0).sum(axis=1)
    if ((np.abs(B) > 0).sum(axis=0) == 1).all() and (selected <= 1).all():
        return np.eye(nq)[:, selected == 0]  # a selection: the other unit vectors
    U, _, _ = np.linalg.svd(B)
    return U[:, p:]


def input_weights(B: np.ndarray, effort: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(B_perp, S, W_k, W_1) for the input matrix B (n_q, p): S = [B_perp B] and the weights
    W = S^-T diag(k.., w..) S^-1 = k W_k + W_1 of tau^T W tau (the module docstring), w the
    inputs' ``effort`` weights (p,; default 1: tau^T W_1 tau = |u|^2, else u^T diag(w) u)."""
    perp = _orthonormal_complement(B)
    S = np.column_stack([perp, B])
    Sinv = np.linalg.inv(S)
    m_perp = perp.shape[1]
    w = np.ones(B.shape[1]) if effort is None else np.asarray(effort, dtype=float)
    return (perp, S, Sinv[:m_perp].T @ Sinv[:m_perp],
            Sinv[m_perp:].T @ (w[:, None] * Sinv[m_perp:]))
