"""Rank measures of a frame, and whether a frame is usable along a curve (numpy only).

Both measures are scale-free and 1 for orthonormal columns: a square F = [F_c F_f] by
|det F| / prod |columns| (and its columns' spread), covectors alone (the projector form) by
their smallest relative singular value.
"""

from __future__ import annotations

import numpy as np

from motionsketch_cli.model import connection
from motionsketch_cli.model.base import Model

#: Smallest rank measure of F (|det F| / prod |F columns|, or the covectors' smallest
#: relative singular value) accepted along a curve.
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
    rank = frame_rank_measure(model, F)
    if (rank < RANK_TOL).any():
        i = int(np.argmin(rank))
        return (f"{label} loses rank at t={t[i]:.4g} (x = {np.round(v[i], 6).tolist()}, "
                f"rank measure {rank[i]:.2g})")
    return None


def frame_rank_measure(model: Model, F: np.ndarray) -> np.ndarray:
    """The rank measure of a frame: :func:`full_rank_measure` of a square F, else
    :func:`covector_rank_measure` of its covectors (1 where there are none)."""
    if F.shape[-1] == model.n:
        return full_rank_measure(F)
    return covector_rank_measure(F[..., : model.m])


def full_rank_measure(F: np.ndarray) -> np.ndarray:
    """min(|det F| / prod |columns|, smallest / largest column norm), shape (...).

    The first is blind to a column shrinking to nothing (it normalises each
    column); the second catches that.  Both are 1 for orthonormal columns.
    """
    with np.errstate(over="ignore", invalid="ignore"):  # columns of 1e300: inf, rank lost
        norms = np.linalg.norm(F, axis=-2)
        return np.minimum(connection.rank_measure(F, norms),
                          norms.min(axis=-1) / np.maximum(norms.max(axis=-1), 1e-300))


def covector_rank_measure(A: np.ndarray) -> np.ndarray:
    """The smallest singular value of A (shape (..., n, m)) with its columns scaled to unit
    length, over the largest: 0 where the covectors are dependent; 1 where none."""
    if A.shape[-1] == 0:
        return np.ones(A.shape[:-2])
    norms = np.linalg.norm(A, axis=-2, keepdims=True)
    sv = np.linalg.svd(A / np.maximum(norms, 1e-300), compute_uv=False)
    return np.minimum(sv[..., -1] / np.maximum(sv[..., 0], 1e-300),
                      norms.min(axis=(-2, -1)) / np.maximum(norms.max(axis=(-2, -1)), 1e-300))
