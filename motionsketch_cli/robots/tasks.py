"""Task constraints on a robot's frames as holonomic constraints c(q) = 0 (numpy only).

Every task of a problem file is a few scalar equations of two kinds, each zero at the
start pose, with closed-form first and second derivatives from the frame's world
position p(q), rotation R(q), its Jacobian J = [J_v; J_w] (LOCAL_WORLD_ALIGNED: J_v = dp/dq,
column i of J_w the world angular velocity w_i of joint i) and its kinematic Hessian
H[:, i, a] = dJ[:, i]/dq_a:

* position, c = e . (p - p0):  dc_i = e . J_v,i,   ddc_ia = e . H_v[:, i, a];
* direction, c = e . (R a) for a unit local axis a and a world vector e:  with u = R a
  (du/dq_i = w_i x u),  dc_i = w_i . (u x e),
  ddc_ia = H_w[:, i, a] . (u x e) + (w_i . u)(w_a . e) - (w_i . w_a)(u . e).

The tasks (issue 11): ``plane`` (normal n: e = n, through the start position), ``line``
(direction d: two unit e across d), ``point: fixed`` (e = x, y, z), ``orientation: fixed``
(r_0 . R0_1, r_0 . R0_2, r_1 . R0_2 with r_a the columns of R and R0 the start
rotation: regular near the start orientation), ``axis`` (a local axis keeps its start
direction u0: e two unit vectors across u0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


def evaluate(eqs: list[Equation], kin: dict[str, tuple[np.ndarray, ...]], order: int
             ) -> tuple[np.ndarray, ...]:
    """(c, dc[, ddc]) of the equations at B configurations: shapes (B, m), (B, n, m),
    (B, n, n, m) with ``ddc[b, a, i, j] = d^2 c_j / dq_a dq_i``, from the frames'
    kinematics ``kin[frame] = (p (B, 3), R (B, 3, 3), J (B, 6, n)[, H (B, 6, n, n)])``."""
    values, grads, hessians = [], [], []
    for eq in eqs:
        p, R, J = kin[eq.frame][:3]
        Jv, Jw = J[:, :3], J[:, 3:]
        if eq.kind == "position":
            values.append((p - eq.p0) @ eq.e)
            grads.append(np.einsum("k,bki->bi", eq.e, Jv))
            if order:
                H = kin[eq.frame][3]
                hessians.append(np.einsum("k,bkia->bai", eq.e, H[:, :3]))
        else:
            u = R @ eq.axis  # (B, 3)
            ue = np.cross(u, eq.e)
            values.append(u @ eq.e)
            grads.append(np.einsum("bk,bki->bi", ue, Jw))
            if order:
                H = kin[eq.frame][3]
                wu = np.einsum("bki,bk->bi", Jw, u)
                we = Jw.transpose(0, 2, 1) @ eq.e
                ww = np.einsum("bki,bka->bai", Jw, Jw)
                hessians.append(np.einsum("bk,bkia->bai", ue, H[:, 3:])
                                + we[:, :, None] * wu[:, None, :]
                                - ww * (u @ eq.e)[:, None, None])
    out = (np.stack(values, axis=-1), np.stack(grads, axis=-1))
    return out + (np.stack(hessians, axis=-1),) if order else out
