"""Rank measures of a frame, and whether a frame is usable along a curve (numpy only).

Both measures are scale-free and 1 for orthonormal columns: the smallest singular value of
the frame with its columns scaled to unit length, over the largest (a square F = [F_c F_f]
and covectors alone, the projector form, alike), and the spread of its columns' lengths.
Not Hadamard's ratio |det F| / prod |columns|, which is what an earlier version tested: it
is the product of all the scaled singular values, and a well-posed mechanical system drives
it to nothing (a pinned 22-joint humanoid's F_f = [0; M^-1], M positive definite with
eigenvalues 1e-3 to 66: 1e-13 and less at every state, where the smallest relative singular
value is 2e-5; issue 33).
"""

from __future__ import annotations

import numpy as np

from motionsketch_cli.model import connection
from motionsketch_cli.model.base import Model

#: Smallest rank measure of F (the smallest singular value of its columns scaled to unit
#: length, over the largest) accepted along a curve.
RANK_TOL = 1e-9
#: Smallest singular value, relative to the largest, that counts towards the rank of a set
#: of Lie brackets (Chow's and the accessibility condition, :mod:`controllability`).
BRACKET_RANK_TOL = 1e-8


def check_along(model: Model, v: np.ndarray, t: np.ndarray) -> str | None:
    """Why the frame is unusable along the curve ``v`` (shape (N, n)), or None if it is fine.

    A square F = [F_c F_f] must be finite and of full rank (:func:`full_rank_measure`);
    covectors alone (the projector form) must be finite and of full column rank
    (:func:`covector_rank_measure`).  Both measures are scale-free and 1 for
    orthonormal columns.
    """
    F = model.frame(v)[0]
    label = "F = [F_c F_f]" if F.shape[-1] == model.n else "F_c"
    bad = ~np.isfinite(F).all(axis=(-2, -1))
    if bad.any():
        i = int(np.argmax(bad))
        return f"{label} is not finite at t={t[i]:.4g} (x = {np.round(v[i], 6).tolist()})"
    rank = _screened(model, F)
    if (rank < RANK_TOL).any():
        i = int(np.argmin(rank))
        return (f"{label} loses rank at t={t[i]:.4g} (x = {np.round(v[i], 6).tolist()}, "
                f"rank measure {rank[i]:.2g})")
    return None


def _screened(model: Model, F: np.ndarray) -> np.ndarray:
    """:func:`frame_rank_measure`, but for a square F of n columns only where it may fall
    below :data:`RANK_TOL` (1 elsewhere): with unit columns sigma_max <= sqrt n, so the
    smallest relative singular value is at least Hadamard's ratio |det| / n^(n/2), a
    determinant where the SVD costs 10x (a flow's check of every snapshot)."""
    if F.shape[-1] != model.n or model.n == 0:
        return frame_rank_measure(model, F)
    n = model.n
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        norms = np.linalg.norm(F, axis=-2)
        spread = norms.min(axis=-1) / np.maximum(norms.max(axis=-1), 1e-300)
        bound = connection.rank_measure(F, norms) / n ** (n / 2)
    out = np.ones(F.shape[:-2])
    low = ~(bound >= RANK_TOL)  # NaN too
    if low.any():
        out[low] = full_rank_measure(F[low])
    return np.minimum(out, spread)


def frame_rank_measure(model: Model, F: np.ndarray) -> np.ndarray:
    """The rank measure of a frame: :func:`full_rank_measure` of a square F, else
    :func:`covector_rank_measure` of its covectors (1 where there are none)."""
    if F.shape[-1] == model.n:
        return full_rank_measure(F)
    return covector_rank_measure(F[..., : model.m])


def full_rank_measure(F: np.ndarray) -> np.ndarray:
    """The rank measure of a square frame F (..., n, n): :func:`covector_rank_measure` of
    all its columns, shape (...)."""
    return covector_rank_measure(F)


def covector_rank_measure(A: np.ndarray) -> np.ndarray:
    """min(the smallest singular value of A (shape (..., n, m)) with its columns scaled to
    unit length, over the largest; the smallest column's length over the largest's): 0 where
    the columns are dependent or one shrinks to nothing; 1 where there are none, and for
    orthonormal columns."""
    if A.shape[-1] == 0:
        return np.ones(A.shape[:-2])
    with np.errstate(over="ignore", invalid="ignore"):  # columns of 1e300: inf, rank lost
        norms = np.linalg.norm(A, axis=-2, keepdims=True)
        unit = A / np.maximum(norms, 1e-300)
        spread = norms.min(axis=(-2, -1)) / np.maximum(norms.max(axis=(-2, -1)), 1e-300)
    ratio = np.zeros(A.shape[:-2])  # 0 where the scaled columns are not finite
    finite = np.isfinite(unit).all(axis=(-2, -1))
    if finite.any():
        sv = np.linalg.svd(unit[finite], compute_uv=False)
        ratio[finite] = sv[..., -1] / np.maximum(sv[..., 0], 1e-300)
    return np.where(np.isfinite(spread), np.minimum(ratio, spread), 0.0)
