"""Obstacles: their shapes, the barrier function g > 0 outside, and the true clearance.

An obstacle lives in some state coordinates (``coords``, e.g. x and y):

* ``circle`` / ``sphere``: centre c, radius r;
* ``box``: corners ``lower`` and ``upper``.

``margin`` inflates it.  Two functions describe it:

* the *barrier function* g(x), smooth, > 0 outside, used symbolically in the
  metric (:func:`geometry.barrier_factor`):

  - circle/sphere: g = |x - c|^2 / (r + margin)^2 - 1;
  - box: g = (1/d) sum_i ((x_i - m_i) / (h_i + margin))^8 - 1, with m, h the
    centre and half-widths and d the number of coordinates: a smooth
    superellipse through the box's corners, so it contains the whole box
    (and bulges past its faces by at most d^(1/8) - 1, 9 % in the plane);

* the *clearance*, the signed Euclidean distance from x to the inflated
  obstacle (negative inside), for checks and for ``errors/min_clearance``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Exponent of the box's superellipse barrier.
BOX_POWER = 8


@dataclass(frozen=True)
class Obstacle:
    """One obstacle (see the module docstring).

    Attributes
    ----------
    type : str
        ``circle``, ``sphere`` or ``box``.
    coords : tuple of int
        Indices of the state coordinates it lives in.
    coord_names : tuple of str
    center, radius : ndarray, float
        For circles and spheres.
    lower, upper : ndarray
        For boxes.
    margin : float
    """

    type: str
    coords: tuple[int, ...]
    coord_names: tuple[str, ...]
    center: np.ndarray | None = None
    radius: float | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    margin: float = 0.0

    @property
    def label(self) -> str:
        def nums(values: np.ndarray) -> str:
            return ", ".join(f"{a:g}" for a in values)

        where = f"in ({', '.join(self.coord_names)})"
        if self.type == "box":
            return f"box [{nums(self.lower)}] - [{nums(self.upper)}] {where}"
        return f"{self.type} at ({nums(self.center)}) radius {self.radius:g} {where}"

    def clearance(self, x: np.ndarray) -> np.ndarray:
        """Signed distance from x (shape (..., n)) to the inflated obstacle, shape (...)."""
        y = np.asarray(x, dtype=float)[..., list(self.coords)]
        if self.type == "box":
            lo, hi = self.lower - self.margin, self.upper + self.margin
            outside = np.maximum(np.maximum(lo - y, y - hi), 0.0)
            inside = np.minimum(y - lo, hi - y).min(axis=-1)
            return np.where((outside > 0).any(axis=-1), np.linalg.norm(outside, axis=-1),
                            -inside)
        return np.linalg.norm(y - self.center, axis=-1) - (self.radius + self.margin)


def min_clearance(obstacles: tuple[Obstacle, ...], x: np.ndarray) -> np.ndarray:
    """The smallest clearance over all obstacles at each point, shape (...); +inf if none."""
    x = np.asarray(x, dtype=float)
    if not obstacles:
        return np.full(x.shape[:-1], np.inf)
    return np.min([o.clearance(x) for o in obstacles], axis=0)


def first_entry(obstacles: tuple[Obstacle, ...], v: np.ndarray, t: np.ndarray
                ) -> tuple[int, float] | None:
    """(obstacle index, t) where the curve ``v`` (shape (N, n)) first enters one, or None."""
    hits = []
    for j, obstacle in enumerate(obstacles):
        inside = obstacle.clearance(v) <= 0
        if inside.any():
            hits.append((float(t[int(np.argmax(inside))]), j))
    if not hits:
        return None
    where, j = min(hits)
    return j, where
