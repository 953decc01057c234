"""The exact-distance barrier of a world shape (``metric.barrier.form: distance``), for robot
problems among real scenes (issue 31).

The default barrier function of a box, a cylinder or a capsule is a superellipse through its
corners or rims (:mod:`spec.obstacles`): smooth, but it bulges past the faces (a box's by up
to 3^(1/8) - 1 = 15 % of its half-width), so that a goal a few millimetres in front of a
shelf's board is inside it and has no barrier value.  Here the barrier function is built on
the exact signed distance d(y) to the shape grown by its margin (the shape plus a ball: edges
rounded) instead, as the sphere's own:

    g = (1 + d / l)^2 - 1,    dg = 2 (1 + d / l) / l grad d,
    ddg = 2 / l^2 grad d grad d^T + 2 (1 + d / l) / l hess d,

l the shape's least inflated half-extent (a sphere's g is this with l its radius): g > 0
exactly outside the shape, g = 2 d / l + O(d^2) at its surface.  d is continuously
differentiable outside a convex shape and its Hessian, exact below, is piecewise continuous
(it jumps where the nearest point moves from a face to an edge).  With u the unit vector
from the nearest point, in the shape's own coordinates:

* box (half-widths h, z = R^T (y - m)): w_i = |z_i| - h_i on the axes where it is positive
  (the set A), d = |w|, grad_z = sign(z) w / d, hess_z = (P_A - grad_z grad_z^T) / d;
* cylinder (axis e, radius r, half-length H; t = e.(y - m), rho the distance from the axis,
  n its radial unit, a = rho - r, b = |t| - H): beside it (a > 0 >= b) d = a, grad = n,
  hess = (I - e e^T - n n^T) / rho; beyond a face (b > 0 >= a) d = b, grad = sign(t) e,
  hess = 0; beyond a rim d = hypot(a, b), grad = (a n + b sign(t) e) / d,
  hess = (n n^T + e e^T + a (I - e e^T - n n^T) / rho - grad grad^T) / d;
* capsule (segment of half-length L, radius r): with p the nearest point of the segment,
  d = |y - p| - r, grad = (y - p) / |y - p|, hess = (I - grad grad^T - [|t| < L] e e^T) /
  |y - p|;
* sphere: the sphere's own barrier (:meth:`spec.obstacles.Sphere.jet`), which is this.

Inside (d <= 0) g <= 0: the barrier has no value there, as for every shape.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionsketch_cli.spec.obstacles import Box, Capsule, Cylinder, Obstacle

#: The barrier forms a robot problem may choose (``metric.barrier.form``).
FORMS = ("superellipse", "distance")


def scale(shape: Obstacle) -> float:
    """l: the least inflated half-extent of ``shape``."""
    m = shape.margin
    if isinstance(shape, Box):
        return float(((shape.upper - shape.lower) / 2 + m).min())
    if isinstance(shape, Cylinder):
        return float(min(shape.radial, shape.axial))
    if isinstance(shape, Capsule):
        return float(shape.radial)
    return float(shape.radius + m)


@dataclass(frozen=True, eq=False)
class ShapeBatch:
    """Shapes of one kind, each evaluated at the points of one frame: ``frame`` (E,) the
    frames' indices, ``kind`` and the numbers of each entry (E, ...) that its jet needs: a
    sphere's and a capsule's radius grown by the margin, a box's and a cylinder's own numbers
    with the ``margin`` (E,) apart (their distance less it: the shape grown by a ball, its
    edges rounded)."""

    kind: str
    frame: np.ndarray
    middle: np.ndarray  # (E, 3)
    ell: np.ndarray  # (E,)
    rotation: np.ndarray | None = None  # boxes (E, 3, 3)
    half: np.ndarray | None = None  # boxes (E, 3); capsules' segments (E,)
    axis: np.ndarray | None = None  # cylinders and capsules (E, 3)
    radial: np.ndarray | None = None  # (E,): cylinders, capsules, spheres
    axial: np.ndarray | None = None  # cylinders (E,)
    margin: np.ndarray | None = None  # boxes and cylinders (E,)

    def distance_jet(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(d (E, B), grad (E, B, 3), hess (E, B, 3, 3)) at points y (E, B, 3)."""
        d, grad, hess = {"box": _box, "cylinder": _cylinder,
                         "capsule": _capsule}[self.kind](self, y)
        return (d if self.margin is None else d - self.margin[:, None]), grad, hess

    def barrier_jet(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(g, grad g, hess g) of the distance form at points y (E, B, 3)."""
        if self.kind == "sphere":
            r = y - self.middle[:, None]
            rho2 = (self.radial**2)[:, None]
            hess = np.broadcast_to((2 / rho2)[..., None, None] * np.eye(3), r.shape + (3,))
            return (r * r).sum(axis=-1) / rho2 - 1, 2 * r / rho2[..., None], hess
        ell = self.ell[:, None]
        d, grad, hess = self.distance_jet(y)
        f = 1.0 + d / ell
        dg = (2.0 * f / ell)[..., None] * grad
        ddg = (2.0 / ell**2)[..., None, None] * grad[..., :, None] * grad[..., None, :] \
            + (2.0 * f / ell)[..., None, None] * hess
        return f * f - 1.0, dg, ddg


def batches(entries: list[tuple[Obstacle, int]]) -> list[ShapeBatch]:
    """The entries (shape, frame index) gathered by kind (3 coordinates: a robot's world)."""
    out = []
    for kind in ("sphere", "box", "cylinder", "capsule"):
        mine = [(s, f) for s, f in entries if s.kind == kind]
        if not mine:
            continue
        shapes = [s for s, _ in mine]
        frame = np.array([f for _, f in mine], dtype=np.intp)
        ell = np.array([scale(s) for s in shapes])
        if kind == "sphere":
            out.append(ShapeBatch(kind, frame, np.array([s.center for s in shapes]), ell,
                                  radial=np.array([s.radius + s.margin for s in shapes])))
        elif kind == "box":
            out.append(ShapeBatch(
                kind, frame, np.array([(s.lower + s.upper) / 2 for s in shapes]), ell,
                rotation=np.array([np.eye(3) if s.rotation is None else s.rotation
                                   for s in shapes]),
                half=np.array([(s.upper - s.lower) / 2 for s in shapes]),
                margin=np.array([s.margin for s in shapes])))
        elif kind == "cylinder":
            out.append(ShapeBatch(kind, frame, np.array([s.middle for s in shapes]), ell,
                                  axis=np.array([s.axis for s in shapes]),
                                  radial=np.array([s.radius for s in shapes]),
                                  axial=np.array([s.length / 2 for s in shapes]),
                                  margin=np.array([s.margin for s in shapes])))
        else:
            out.append(ShapeBatch(kind, frame, np.array([s.middle for s in shapes]), ell,
                                  axis=np.array([s.axis for s in shapes]),
                                  half=np.array([s.half for s in shapes]),
                                  radial=np.array([s.radial for s in shapes])))
    return out


def distance_jet(shape: Obstacle, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(d, grad d, hess d) of one box, cylinder or capsule at points y (B, 3)."""
    (batch,) = batches([(shape, 0)])
    d, grad, hess = batch.distance_jet(np.asarray(y, dtype=float)[None])
    return d[0], grad[0], hess[0]


def barrier_jet(shape: Obstacle, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(g, grad g, hess g) of one shape's distance form at points y (B, 3)."""
    (batch,) = batches([(shape, 0)])
    g, grad, hess = batch.barrier_jet(np.asarray(y, dtype=float)[None])
    return g[0], grad[0], hess[0]


def _outer(a: np.ndarray) -> np.ndarray:
    return a[..., :, None] * a[..., None, :]


def _box(b: ShapeBatch, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    R = b.rotation
    z = np.einsum("ebj,eji->ebi", y - b.middle[:, None], R)  # z_i = sum_j R_ji (y_j - m_j)
    over = np.abs(z) - b.half[:, None]
    active = over > 0
    w = np.where(active, over, 0.0)
    inside = ~active.any(axis=-1)
    d = np.where(inside, over.max(axis=-1), np.linalg.norm(w, axis=-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        safe = np.where(inside, np.nan, d)
        gz = np.sign(z) * w / safe[..., None]
        hz = (np.where(active, 1.0, 0.0)[..., :, None] * np.eye(3) - _outer(gz)) \
            / safe[..., None, None]
    Rb = R[:, None]
    return d, np.einsum("ebij,ebj->ebi", Rb, gz), Rb @ hz @ np.swapaxes(Rb, -1, -2)


def _cylinder(b: ShapeBatch, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    e = b.axis[:, None]  # (E, 1, 3)
    r = y - b.middle[:, None]
    t = (r * e).sum(axis=-1)
    radial = r - t[..., None] * e
    rho = np.linalg.norm(radial, axis=-1)
    a, h = rho - b.radial[:, None], np.abs(t) - b.axial[:, None]
    side, face, rim = (a > 0) & (h <= 0), (h > 0) & (a <= 0), (a > 0) & (h > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = radial / rho[..., None]
        s = np.sign(t)[..., None] * e
        d = np.where(rim, np.hypot(a, h), np.maximum(a, h))
        grad = np.where(side[..., None], n, np.where(
            face[..., None], s, (a[..., None] * n + h[..., None] * s) / d[..., None]))
        ee = _outer(e)
        tangent = (np.eye(3) - ee - _outer(n)) / rho[..., None, None]
        rim_hess = (_outer(n) + ee + a[..., None, None] * tangent - _outer(grad)) \
            / d[..., None, None]
        hess = np.where(side[..., None, None], tangent,
                        np.where(face[..., None, None], 0.0, rim_hess))
    outside = (a > 0) | (h > 0)
    return (d, np.where(outside[..., None], grad, np.nan),
            np.where(outside[..., None, None], hess, np.nan))


def _capsule(b: ShapeBatch, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    e = b.axis[:, None]
    r = y - b.middle[:, None]
    t = (r * e).sum(axis=-1)
    half = b.half[:, None]
    gap = r - np.clip(t, -half, half)[..., None] * e
    length = np.linalg.norm(gap, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        grad = gap / length[..., None]
        along = (np.abs(t) < half)[..., None, None] * _outer(e)
        hess = (np.eye(3) - _outer(grad) - along) / length[..., None, None]
    return length - b.radial[:, None], grad, hess
