"""Task constraints on a robot's frames as holonomic constraints c(q) = 0 (numpy only).

Every task of a problem file is a few scalar equations of two kinds, each zero at the
start pose, differentiated exactly to third order from the frame's world position p(q),
rotation R(q) and Jacobian through the joints' twists (:mod:`backends.pinocchio.twists`):

* position, c = e . (p - p0): the derivatives of the frame's origin p, along e;
* direction, c = e . (R a) for a unit local axis a and a world vector e: those of the
  direction u = R a fixed in the frame (d_i u = w_i x u), along e.

The tasks (issue 11): ``plane`` (normal n: e = n, through the start position), ``line``
(direction d: two unit e across d), ``point: fixed`` (e = x, y, z), ``orientation: fixed``
(r_0 . R0_1, r_0 . R0_2, r_1 . R0_2 with r_a the columns of R and R0 the start
rotation: regular near the start orientation), ``axis`` (a local axis keeps its start
direction u0: e two unit vectors across u0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionsketch_cli.backends.pinocchio.twists import projected_jet, twists

#: The task kinds of a problem file and the keys each takes.
KINDS = ("plane", "line", "point", "orientation", "axis")


@dataclass(frozen=True)
class Equation:
    """One scalar equation c(q) = 0 of a task on ``frame``: ``kind`` ``position``
    (c = e . (p - p0)) or ``direction`` (c = e . (R axis))."""

    frame: str
    kind: str
    e: np.ndarray
    p0: np.ndarray | None = None
    axis: np.ndarray | None = None
    label: str = ""


def across(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors orthogonal to ``d`` and to each other."""
    d = d / np.linalg.norm(d)
    helper = np.eye(3)[int(np.argmin(np.abs(d)))]
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(d, e1)


def equations(kind: str, spec: object, frame: str, p0: np.ndarray, R0: np.ndarray,
              label: str) -> list[Equation]:
    """The equations of one task (``spec`` already validated) at the start placement
    (p0, R0) of its frame."""
    if kind == "plane":
        normal = np.asarray(spec, dtype=float)
        return [Equation(frame, "position", normal / np.linalg.norm(normal), p0=p0,
                         label=f"{label}: plane")]
    if kind == "line":
        e1, e2 = across(np.asarray(spec, dtype=float))
        return [Equation(frame, "position", e, p0=p0, label=f"{label}: line {i}")
                for i, e in enumerate((e1, e2))]
    if kind == "point":
        return [Equation(frame, "position", e, p0=p0, label=f"{label}: point {'xyz'[i]}")
                for i, e in enumerate(np.eye(3))]
    if kind == "orientation":
        return [Equation(frame, "direction", R0[:, b], axis=np.eye(3)[a],
                         label=f"{label}: orientation r{a}.R0_{b}")
                for a, b in ((0, 1), (0, 2), (1, 2))]
    if kind == "axis":
        local = np.asarray(spec, dtype=float)
        local = local / np.linalg.norm(local)
        return [Equation(frame, "direction", e, axis=local, label=f"{label}: axis {i}")
                for i, e in enumerate(across(R0 @ local))]
    raise ValueError(f"unknown task kind {kind!r}")


@dataclass(frozen=True)
class TaskGroup:
    """The equations of one frame, stacked: their columns ``which`` in c, and per equation K
    whether it moves with the frame's origin (``moves`` 1, a position) or is a direction
    (0), its world vector ``e`` (K, 3), its local ``axis`` (K, 3; 0 for a position) and its
    ``offset`` e . p0 (0 for a direction)."""

    frame: str
    which: list[int]
    moves: np.ndarray
    e: np.ndarray
    axis: np.ndarray
    offset: np.ndarray


def task_groups(eqs: list[Equation] | tuple[Equation, ...]) -> list[TaskGroup]:
    """The equations grouped by frame (:func:`evaluate`; a model computes them once)."""
    groups = []
    for frame in dict.fromkeys(eq.frame for eq in eqs):
        which = [j for j, eq in enumerate(eqs) if eq.frame == frame]
        mine = [eqs[j] for j in which]
        position = np.array([eq.kind == "position" for eq in mine])
        groups.append(TaskGroup(
            frame, which, position.astype(float), np.stack([eq.e for eq in mine]),
            np.stack([np.zeros(3) if eq.kind == "position" else eq.axis for eq in mine]),
            np.array([eq.e @ eq.p0 if eq.kind == "position" else 0.0 for eq in mine])))
    return groups


def evaluate(eqs: list[Equation] | tuple[Equation, ...], kin: dict[str, tuple[np.ndarray, ...]],
             order: int, groups: list[TaskGroup] | None = None, along: bool = False
             ) -> tuple:
    """(c, dc[, ddc[, dddc]]) of the equations at B configurations, one derivative more than
    ``order`` (0, 1, 2: the jet of F_c = dc): shapes (B, m), (B, n, m), (B, n, n, m),
    (B, n, n, n, m), with ``ddc[b, a, i, j] = d^2 c_j / dq_a dq_i``, exact, from the frames'
    positions, rotations and Jacobians ``kin[frame] = (p (B, 3), R (B, 3, 3), J (B, 6, n))``
    through the joints' twists (:mod:`backends.pinocchio.twists`): a position equation
    differentiates the frame's origin, a direction equation the axis R a fixed in the frame.
    ``groups`` are :func:`task_groups` of ``eqs``, computed here if not given.  With ``along``
    (order 2) the third derivatives come as a :class:`TasksAlong`, contracted on demand."""
    B, n = next(iter(kin.values()))[2].shape[::2]
    m = len(eqs)
    lazy = along and order == 2
    out = [np.empty((B,) + (n,) * d + (m,)) for d in range(order + 2 - lazy)]
    third = TasksAlong(m, [])
    for group in task_groups(eqs) if groups is None else groups:
        p, R, J = kin[group.frame][:3]
        # the attached vectors: the origin for a position, R a for a direction
        x = group.moves[:, None] * p[:, None, :] + np.einsum("bij,kj->bki", R, group.axis)
        jets = projected_jet(x, group.moves, group.e, *twists(p, J), order, along=lazy)
        if lazy:
            third.parts.append((group.which, jets.pop()))
        for d, cd in enumerate(jets):
            out[d][..., group.which] = cd - group.offset if d == 0 else cd
    return (*out, third) if lazy else tuple(out)


@dataclass(frozen=True)
class TasksAlong:
    """The tasks' third derivatives contracted over their first index with directions
    (:class:`backends.pinocchio.twists.ThirdAlong` per frame, in the equations' columns):
    ``along(V)[b, l, j, i, c] = sum_k V[b, l, k] d^3 c_c / dq_k dq_j dq_i``, V (B, L, n)."""

    m: int
    parts: list

    def __call__(self, V: np.ndarray) -> np.ndarray:
        B, L, n = V.shape
        out = np.empty((B, L, n, n, self.m))
        for which, third in self.parts:
            out[..., which] = third(V)
        return out
