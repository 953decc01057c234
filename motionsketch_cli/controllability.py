"""Chow's rank condition along a curve, from the Lie brackets of the system's generators (eq. 2).

The generators and their brackets up to a depth span Delta_depth(x).  A
driftless system is controllable where Delta reaches the dimension of the space
it can move in: n for a purely non-holonomic system, n - (number of holonomic
constraints) when q(x) = 0 confines it to a submanifold (the generators are
tangent to it, and so are all their brackets).

The generators are the fields f_i of a :class:`systems.Driftless` system, whose
brackets the model compiled (symbolically, to its ``lie_depth``), or the columns
P_i of the projector of a :class:`systems.Projected` one, whose brackets are
computed here from the projector's exact jet: [P_i, P_j] = DP_j P_i - DP_i P_j
to depth 1, and [P_l, [P_i, P_j]] to depth 2 (the jet's order bounds the depth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionsketch_cli.model.base import Model
from motionsketch_cli.model.projector import projector_jet
from motionsketch_cli.model.rank import BRACKET_RANK_TOL
from motionsketch_cli.systems import ControlSystem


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
    test: str = "chow"

    @property
    def name(self) -> str:
        """The test run: Chow's condition (driftless) or the accessibility rank condition
        (with drift: the Lie algebra of f0 and the fields)."""
        return ("the accessibility rank condition" if self.test == "accessibility"
                else "Chow's condition")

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
            return (f"{self.name.capitalize()} holds along the sketch: the Lie brackets reach "
                    f"rank "
                    f"{self.target} at depth {self.depth_reached} at all {len(self.t)} points")
        i = int(np.argmin(self.rank))
        return (f"{self.name.capitalize()} fails: the Lie brackets up to depth {self.depth} "
                f"reach rank "
                f"{self.rank[i]} < {self.target} at t = {self.t[i]:.4g} "
                f"(x = {np.round(self.v[i], 6).tolist()}); the goal may be unreachable")


def _rank(B: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(B, axis=-2, keepdims=True)
    B = np.where(norms > 0, B / np.where(norms > 0, norms, 1.0), 0.0)
    if B.shape[-1] == 0:
        return np.zeros(B.shape[:-2], dtype=int)
    sv = np.linalg.svd(B, compute_uv=False)
    return (sv > BRACKET_RANK_TOL * np.maximum(sv[..., :1], 1e-300)).sum(axis=-1)


#: The deepest bracket of the projector's columns: its exact jet has order 2.
PROJECTED_DEPTH = 2


def controllability(model: Model, system: ControlSystem, v: np.ndarray,
                    t: np.ndarray, depth: int | None = None) -> Controllability:
    """Evaluate the rank of Delta_0 ... Delta_depth (eq. 2) at the points of ``v`` (N, n).

    ``depth`` defaults to the model's ``lie_depth`` (fields) or PROJECTED_DEPTH.
    """
    target = model.n - model.n_holonomic
    if system.projected:  # (also over a horizon)
        depth = min(PROJECTED_DEPTH if depth is None else depth, PROJECTED_DEPTH)
        B, depths = _projected_brackets(model, v, depth, target)
    else:
        depth = model.lie_depth if depth is None else min(depth, model.lie_depth)
        B, depths = model.brackets(v), np.asarray(model.bracket_depths, dtype=int)
    by_depth = np.stack([_rank(B[..., depths <= d]) for d in range(depth + 1)])
    return Controllability(depth=depth, target=target, rank=by_depth[-1],
                           rank_by_depth=by_depth, t=t, v=v,
                           test="accessibility" if model.has_drift
                           else "chow")


def _projected_brackets(model: Model, x: np.ndarray, depth: int, target: int
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The columns of P = I - Q and their brackets up to ``depth`` (at most 2), as columns,
    with their depths; deeper ones are skipped once the rank is reached everywhere."""
    n, m = model.n, model.m
    eye = np.broadcast_to(np.eye(n), x.shape[:-1] + (n, n))
    if m == 0:
        return eye.copy(), np.zeros(n, dtype=int)
    # P alone first: where it has the rank already (holonomic constraints only: every arm)
    # no bracket is needed, and P's second jet (n^4 per point) is never formed
    P = eye - projector_jet(model.frame(x)[0][..., :m])[0]
    columns, depths = [P], [np.zeros(n, dtype=int)]
    if depth >= 1 and (_rank(P) < target).any():
        A, dA, ddA = (J[..., :m] for J in model.frame(x, order=2))
        Q, dQ, ddQ = projector_jet(A, dA, ddA)
        P, dP, ddP = eye - Q, -dQ, -ddQ
        columns = [P]
        # T[a, j, i] = sum_b d_b P_aj P_bi: the derivative of column j along column i
        T = np.einsum("...baj,...bi->...aji", dP, P)
        first = np.swapaxes(T, -1, -2) - T  # [P_i, P_j]_a at [a, i, j]
        i, j = np.triu_indices(n, 1)
        Y = first[..., i, j]  # (..., n, npairs)
        columns.append(Y)
        depths.append(np.ones(len(i), dtype=int))
        if depth >= 2 and (_rank(np.concatenate(columns, axis=-1)) < target).any():
            # D_c [P_i, P_j]_a = d_c T[a, j, i] - d_c T[a, i, j]
            dT = (np.einsum("...cbaj,...bi->...caji", ddP, P)
                  + np.einsum("...baj,...cbi->...caji", dP, dP))
            dY = (np.swapaxes(dT, -1, -2) - dT)[..., i, j]  # (..., c, a, npairs)
            # [P_l, Y]_a = sum_c D_c Y_a P_cl - sum_b d_b P_al Y_b
            second = (np.einsum("...cap,...cl->...alp", dY, P)
                      - np.einsum("...bal,...bp->...alp", dP, Y))
            columns.append(second.reshape(second.shape[:-2] + (-1,)))
            depths.append(np.full(n * len(i), 2, dtype=int))
    return np.concatenate(columns, axis=-1), np.concatenate(depths)
