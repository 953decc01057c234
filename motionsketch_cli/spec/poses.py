"""Poses of world shapes: unit quaternions as rotations; the round solids' barrier jet; and
the points that draw a turned shape (its corners, rims, wireframe, and the convex hull of
its shadow on a panel of two coordinates).  Numpy only: the geometry of
:mod:`spec.obstacles`' shapes, which say which of it they use.

Quaternions are ``[qx, qy, qz, qw]``, the order of ROS, MoveIt and Eigen's ``coeffs()``; the
rotation is that of the quaternion divided by its norm (a file's is checked to be unit
within :data:`UNIT_TOL` before, :func:`unit_error`), so that a shape stores the numbers as
given and the same numbers always give the same matrix.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

#: How far from 1 a quaternion's norm may be (a file's 6-digit numbers are unit to ~1e-7).
UNIT_TOL = 1e-6
#: The quaternion of no rotation, ``[qx, qy, qz, qw]``.
IDENTITY = (0.0, 0.0, 0.0, 1.0)


def unit_error(q: np.ndarray) -> str | None:
    """Why ``q`` (4 numbers) is no unit quaternion, or None."""
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > UNIT_TOL:
        return (f"expected a unit quaternion [qx, qy, qz, qw] (norm 1 within {UNIT_TOL:g}), "
                f"got norm {norm:.9g}; normalise it")
    return None


def read_quaternion(raw: Any, path: str, vector: Callable, error: Callable) -> np.ndarray:
    """A file's ``orientation`` read by ``vector(raw, path, 4)``: 4 numbers [qx, qy, qz, qw]
    of norm 1 within :data:`UNIT_TOL` (else ``error(path, why)`` is raised), kept as given."""
    q = vector(raw, path, 4)
    why = unit_error(q)
    if why:
        raise error(path, why)
    return q


def rotation(q: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) of the quaternion ``q = [qx, qy, qz, qw]`` (normalised)."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quaternion(R: np.ndarray) -> np.ndarray:
    """The unit quaternion ``[qx, qy, qz, qw]`` (qw >= 0) of the rotation matrix ``R``."""
    R = np.asarray(R, dtype=float)
    trace = np.trace(R)
    if trace > 0:
        s = 2 * np.sqrt(1 + trace)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i], q[j], q[k] = s / 4, (R[j, i] + R[i, j]) / s, (R[k, i] + R[i, k]) / s
    q = np.asarray(q)
    return q if q[3] >= 0 else -q


def product(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The quaternion product p q (the rotation q, then p), ``[qx, qy, qz, qw]``."""
    (x1, y1, z1, w1), (x2, y2, z2, w2) = np.asarray(p, float), np.asarray(q, float)
    return np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                     w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])


def perpendicular(e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) that make a right-handed orthonormal frame with the unit ``e``."""
    helper = np.eye(3)[int(np.argmin(np.abs(e)))]
    u = np.cross(e, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(e, u)


def hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of points (K, 2) as a closed polygon (H + 1, 2), counter-clockwise
    (Andrew's monotone chain)."""
    pts = np.unique(np.asarray(points, dtype=float), axis=0)  # sorted by x, then y
    if len(pts) < 3:
        return np.vstack([pts, pts[:1]])

    def chain(seq: np.ndarray) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = chain(pts), chain(pts[::-1])
    ring = np.array(lower[:-1] + upper[:-1])
    return np.vstack([ring, ring[:1]])


def axial_jet(r: np.ndarray, e: np.ndarray, rho2: float, H: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(g, grad g, hess g) of the axial superellipse g = ((s / rho2)^4 + (t / H)^8) / 2 - 1
    at offsets r = y - m (..., d) from the middle, t = r . e, s = |r|^2 - t^2 (the
    cylinder's and the capsule's barrier, :class:`spec.obstacles._Axial`)."""
    t = (r * e).sum(axis=-1)
    s = (r * r).sum(axis=-1) - t * t  # as the plain-arithmetic g: one polynomial, not clipped
    u, w = s / rho2, t / H
    ds = 2 * (r - t[..., None] * e)
    g = (u**4 + w**8) / 2 - 1
    grad = (2 * u**3 / rho2)[..., None] * ds + (4 * w**7 / H)[..., None] * e
    ee = np.outer(e, e)
    hess = ((6 * u**2 / rho2**2)[..., None, None] * ds[..., :, None] * ds[..., None, :]
            + (4 * u**3 / rho2)[..., None, None] * (np.eye(len(e)) - ee)
            + (28 * w**6 / H**2)[..., None, None] * ee)
    return g, grad, hess


def circle(center: np.ndarray, u: np.ndarray, v: np.ndarray, r: float, points: int = 97
           ) -> np.ndarray:
    """A closed circle (points, len(center)) of radius r about ``center`` in the plane of
    the orthonormal u, v."""
    angle = np.linspace(0.0, 2 * np.pi, points)
    return center + r * (np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * v)


def corners(middle: np.ndarray, half: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of the box of half-widths ``half`` turned by R about ``middle``;
    corner 4 i + 2 j + k has the signs (i, j, k) of its box coordinates (0: minus)."""
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
    return middle + (signs * half) @ R.T


def capsule_lines(a: np.ndarray, b: np.ndarray, R: float) -> list[np.ndarray]:
    """A capsule's wireframe on its surface: the rings about its ends, 8 lines along its
    side and a meridian over each cap beside each line."""
    e = (b - a) / np.linalg.norm(b - a)
    u, v = perpendicular(e)
    lines = [circle(a, u, v, R), circle(b, u, v, R)]
    arc = np.linspace(0.0, np.pi / 2, 9)[:, None]
    for phi in np.linspace(0.0, 2 * np.pi, 9)[:-1]:
        n = np.cos(phi) * u + np.sin(phi) * v
        lines.append(np.array([a + R * n, b + R * n]))
        lines += [end + R * (np.cos(arc) * n + sign * np.sin(arc) * e)
                  for end, sign in ((a, -1), (b, 1))]
    return lines


def box_distance(z: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The signed distance of points z (..., d) to the axis-aligned box [lo, hi]."""
    outside = np.maximum(np.maximum(lo - z, z - hi), 0.0)
    inside = np.minimum(z - lo, hi - z).min(axis=-1)
    return np.where((outside > 0).any(axis=-1), np.linalg.norm(outside, axis=-1), -inside)


def box_lines(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """The 12 edges (2, 3) of the axis-aligned box [lo, hi]."""
    out = []
    for corner in np.array(np.meshgrid([0, 1], [0, 1], [0, 1])).T.reshape(-1, 3):
        for axis in range(3):
            if corner[axis] == 0:
                end = corner.copy()
                end[axis] = 1
                out.append(np.array([lo + c * (hi - lo) for c in (corner, end)]))
    return out


def cylinder_distance(t: np.ndarray, rho: np.ndarray, R: float, H: float) -> np.ndarray:
    """The signed distance of the points at axial coordinate t and distance rho from the axis
    to the cylinder of radius R and half-length H about it: with a = rho - R, b = |t| - H,
    sqrt(max(a, 0)^2 + max(b, 0)^2) + min(max(a, b), 0)."""
    a, b = rho - R, np.abs(t) - H
    return np.hypot(np.maximum(a, 0.0), np.maximum(b, 0.0)) + np.minimum(np.maximum(a, b), 0.0)


def stadium(a: np.ndarray, b: np.ndarray, r: float, points: int = 97) -> np.ndarray:
    """The closed outline of the points within r of the segment a-b in the plane: points
    of the circles about the ends (at the angles of a circle of ``points``, and where the
    sides leave them), those facing away from the other end, and their hull."""
    axis = b - a
    angle = np.linspace(0.0, 2 * np.pi, points)[:-1]
    if np.linalg.norm(axis) > 1e-12 * max(np.abs(a).max(), np.abs(b).max(), r):
        side = np.arctan2(axis[0], -axis[1])  # the direction perpendicular to the axis
        angle = np.concatenate([angle, [side, side + np.pi]])
    unit = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    facing = unit @ axis
    ends = [a + r * unit[facing <= 0], b + r * unit[facing >= 0]]
    return hull(np.vstack(ends))
