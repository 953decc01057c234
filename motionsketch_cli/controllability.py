"""Chow's rank condition along a curve, from the compiled Lie brackets (eq. 2).

The fields f_i and their brackets up to the compiled depth span Delta_depth(x).
A driftless system is controllable where Delta reaches the dimension of the
space it can move in: n for a purely non-holonomic system, n - (number of
holonomic constraints) when q(x) = 0 confines it to a submanifold (the fields
are tangent to it, and so are all their brackets).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .compiled import CompiledProblem

#: Singular values below this fraction of the largest count as zero.
RANK_TOL = 1e-8


@dataclass(frozen=True)
class Controllability:
    """The rank of the Lie-bracket distributions along a curve.

    Attributes
    ----------
    depth : int
        Deepest bracket looked at.
    target : int
        The rank needed (n minus the number of holonomic constraints).
    rank : ndarray of int, shape (N,)
        Rank of Delta_depth at each point.
    rank_by_depth : ndarray of int, shape (depth + 1, N)
    t : ndarray, shape (N,)
    v : ndarray, shape (N, n)
    """

    depth: int
    target: int
    rank: np.ndarray
    rank_by_depth: np.ndarray
    t: np.ndarray
    v: np.ndarray

    @property
    def controllable(self) -> bool:
        return bool((self.rank >= self.target).all())

    @property
    def depth_reached(self) -> int | None:
        """Smallest depth at which the rank is reached at every point, or None."""
        for d, ranks in enumerate(self.rank_by_depth):
            if (ranks >= self.target).all():
                return d
        return None

    def summary(self) -> str:
        if self.controllable:
            return (f"Chow's condition holds along the sketch: the Lie brackets reach rank "
                    f"{self.target} at depth {self.depth_reached} at all {len(self.t)} points")
        i = int(np.argmin(self.rank))
        return (f"Chow's condition fails: the Lie brackets up to depth {self.depth} reach rank "
                f"{self.rank[i]} < {self.target} at t = {self.t[i]:.4g} "
                f"(x = {np.round(self.v[i], 6).tolist()}); the goal may be unreachable")


def _rank(B: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(B, axis=-2, keepdims=True)
    B = np.where(norms > 0, B / np.where(norms > 0, norms, 1.0), 0.0)
    if B.shape[-1] == 0:
        return np.zeros(B.shape[:-2], dtype=int)
    sv = np.linalg.svd(B, compute_uv=False)
    return (sv > RANK_TOL * np.maximum(sv[..., :1], 1e-300)).sum(axis=-1)


def controllability(compiled: CompiledProblem, v: np.ndarray, t: np.ndarray) -> Controllability:
    """Evaluate the rank of Delta_0 ... Delta_depth (eq. 2) at the points of ``v`` (N, n)."""
    B = compiled.brackets(v)
    depths = np.asarray(compiled.bracket_depths, dtype=int)
    depth = compiled.lie_depth
    by_depth = np.stack([_rank(B[..., depths <= d]) for d in range(depth + 1)])
    return Controllability(depth=depth, target=compiled.n - compiled.n_holonomic,
                           rank=by_depth[-1], rank_by_depth=by_depth, t=t, v=v)
