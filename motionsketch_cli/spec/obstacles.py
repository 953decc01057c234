"""Obstacles: one family of shapes, each a class with its barrier function, clearance and outline.

An obstacle lives in some state coordinates (``coords``, e.g. x and y) -- or, for a robot,
in the world's x, y, z, kept from the origins of some frames (:class:`FrameObstacle`):

* :class:`Circle` / :class:`Sphere`: centre c, radius r;
* :class:`Box`: corners ``lower`` and ``upper``.

``margin`` inflates it.  Each shape says, once:

* its *barrier function* g(y) (:meth:`Obstacle.g`), smooth, > 0 outside, in plain
  arithmetic that serves sympy symbols (the symbolic metric's barrier,
  :mod:`backends.symbolic.geometry`) and numpy arrays alike, and its numeric jet
  (:meth:`Obstacle.jet`: g, grad g, hess g, a robot's barrier by the chain rule):

  - circle/sphere: g = |y - c|^2 / (r + margin)^2 - 1;
  - box: g = (1/d) sum_i ((y_i - m_i) / (h_i + margin))^8 - 1, with m, h the
    centre and half-widths and d the number of coordinates: a smooth
    superellipse through the box's corners, so it contains the whole box
    (and bulges past its faces by at most d^(1/8) - 1, 9 % in the plane);

* its *clearance*, the signed Euclidean distance from a point to the inflated obstacle
  (negative inside), for checks and for ``errors/min_clearance``;
* its outline on a panel of two of its coordinates and its edges in 3-D (the figures);
* how it is read from a problem file (:meth:`Obstacle.parse`) and written to a result
  file (:meth:`Obstacle.to_dict`, :meth:`Obstacle.from_dict`: the HDF5 attributes).

A new shape is one subclass here, listed in :data:`SHAPES`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

#: Exponent of the box's superellipse barrier.
BOX_POWER = 8
#: Points of a circle's outline in the figures.
OUTLINE_POINTS = 97


@dataclass(frozen=True, kw_only=True, eq=False)
class Obstacle(ABC):
    """One obstacle in the state coordinates ``coords`` (indices) named ``coord_names``.

    Implementers give :attr:`kind` (the YAML ``type``), :attr:`keys` (its YAML keys beside
    ``type``, ``coords`` and ``margin``), and the methods marked abstract.
    """

    #: The YAML ``type`` of the shape.
    kind: ClassVar[str]
    #: The shape's own keys in a problem file (and in a result file's attributes) ...
    keys: ClassVar[tuple[str, ...]]
    #: ... and those of them that are one number (the others: one per coordinate).
    scalars: ClassVar[tuple[str, ...]] = ()

    coords: tuple[int, ...]
    coord_names: tuple[str, ...]
    margin: float = 0.0

    @property
    def type(self) -> str:
        """The shape's kind (``circle``, ``sphere``, ``box``): the result file's ``type``."""
        return self.kind

    def _identity(self) -> tuple:
        """What makes two obstacles equal: the shape, its coordinates, its margin and its
        numbers as plain floats (the generated ``__eq__`` would compare arrays with ``==``,
        whose truth value is ambiguous)."""
        numbers = tuple((key, tuple(np.ravel(value).tolist()))
                        for key, value in sorted(self.numbers().items()))
        return (self.kind, tuple(self.coords), tuple(self.coord_names), float(self.margin),
                numbers)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Obstacle):
            return NotImplemented
        return self._identity() == other._identity()

    def __hash__(self) -> int:
        return hash(self._identity())

    @property
    def label(self) -> str:
        """One line for messages: the shape, its numbers and its coordinates."""
        return f"{self.describe()} in ({', '.join(self.coord_names)})"

    def clearance(self, x: np.ndarray) -> np.ndarray:
        """Signed distance from x (shape (..., n)) to the inflated obstacle, shape (...)."""
        return self.distance(np.asarray(x, dtype=float)[..., list(self.coords)])

    @abstractmethod
    def describe(self) -> str:
        """The shape and its numbers, e.g. ``circle at (0, 0.5) radius 0.2``."""

    @abstractmethod
    def distance(self, y: np.ndarray) -> np.ndarray:
        """Signed distance of points y (..., d), in the obstacle's own coordinates, to the
        inflated obstacle (negative inside), shape (...)."""

    @abstractmethod
    def g(self, y: Sequence[Any], number: Callable[[float], Any] = float) -> Any:
        """The barrier function at the coordinates ``y`` (sympy symbols or numbers), its
        constants made by ``number`` (``sympy.Float`` for the symbolic metric)."""

    @abstractmethod
    def jet(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(g, grad g, hess g) at points y (..., d): shapes (...), (..., d), (..., d, d)."""

    @abstractmethod
    def outline(self, a: int, b: int, inflated: bool = False) -> np.ndarray:
        """The outline on the panel of its coordinates ``a`` and ``b`` (positions in
        ``coords``), a closed polygon, shape (K, 2); ``inflated``: of the margin's."""

    @abstractmethod
    def edges(self) -> list[np.ndarray]:
        """Lines drawing the inflated obstacle in 3-D (its coordinates x, y, z), each (K, 3)."""

    @abstractmethod
    def numbers(self) -> dict[str, Any]:
        """The shape's own numbers by key (its :attr:`keys`)."""

    @classmethod
    @abstractmethod
    def parse(cls, item: dict, path: str, d: int,
              vector: Callable[[Any, str, int], np.ndarray],
              scalar: Callable[[Any, str], float], error: Callable[[str, str], Exception]
              ) -> dict[str, Any]:
        """The shape's numbers from its YAML ``item`` in ``d`` coordinates: ``vector(raw,
        path, size)`` and ``scalar(raw, path)`` read constants, ``error(path, message)``
        makes the located error to raise."""

    def to_dict(self) -> dict[str, Any]:
        """The result file's attributes of the obstacle (``obstacles/J``)."""
        return {"type": self.kind, "coords": list(self.coord_names), "margin": self.margin,
                **self.numbers()}

    @staticmethod
    def from_dict(values: dict[str, Any], state: Sequence[str]) -> Obstacle:
        """The obstacle of :meth:`to_dict`'s ``values`` in the coordinates ``state``."""
        cls = SHAPES[str(values["type"])]
        coords = tuple(str(c) for c in values["coords"])
        numbers = {key: values[key] for key in cls.keys}
        return cls(coords=tuple(map(list(state).index, coords)), coord_names=coords,
                   margin=float(values.get("margin", 0.0)), **cls.convert(numbers))

    @classmethod
    def convert(cls, numbers: dict[str, Any]) -> dict[str, Any]:
        """The shape's numbers as its fields hold them (arrays, floats)."""
        return {key: np.asarray(value, dtype=float) for key, value in numbers.items()}


def _nums(values: np.ndarray) -> str:
    return ", ".join(f"{a:g}" for a in values)


@dataclass(frozen=True, kw_only=True, eq=False)
class Sphere(Obstacle):
    """A ball of radius ``radius`` about ``center`` in any number of coordinates."""

    kind: ClassVar[str] = "sphere"
    keys: ClassVar[tuple[str, ...]] = ("center", "radius")
    scalars: ClassVar[tuple[str, ...]] = ("radius",)

    center: np.ndarray
    radius: float

    def describe(self) -> str:
        return f"{self.kind} at ({_nums(self.center)}) radius {self.radius:g}"

    def distance(self, y: np.ndarray) -> np.ndarray:
        return np.linalg.norm(y - self.center, axis=-1) - (self.radius + self.margin)

    def g(self, y: Sequence[Any], number: Callable[[float], Any] = float) -> Any:
        r = number(self.radius + self.margin)
        return sum((yi - number(c)) ** 2 for yi, c in zip(y, self.center, strict=True)) \
            / r**2 - 1

    def jet(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rho2 = (self.radius + self.margin) ** 2
        r = y - self.center
        d = y.shape[-1]
        hess = np.broadcast_to(2 * np.eye(d) / rho2, y.shape + (d,))
        return (r * r).sum(axis=-1) / rho2 - 1, 2 * r / rho2, hess

    def outline(self, a: int, b: int, inflated: bool = False) -> np.ndarray:
        angle = np.linspace(0.0, 2 * np.pi, OUTLINE_POINTS)
        r = self.radius + (self.margin if inflated else 0.0)
        return np.stack([self.center[a] + r * np.cos(angle),
                         self.center[b] + r * np.sin(angle)], axis=-1)

    def edges(self) -> list[np.ndarray]:
        u, w = np.mgrid[0:2 * np.pi:16j, 0:np.pi:9j]
        r = self.radius + self.margin
        c = self.center
        x, y, z = (c[0] + r * np.cos(u) * np.sin(w), c[1] + r * np.sin(u) * np.sin(w),
                   c[2] + r * np.cos(w))
        grid = np.stack([x, y, z], axis=-1)  # (16, 9, 3): meridians and parallels
        return [*grid, *grid.transpose(1, 0, 2)]

    def numbers(self) -> dict[str, Any]:
        return {"center": self.center, "radius": self.radius}

    @classmethod
    def parse(cls, item, path, d, vector, scalar, error):
        for key in cls.keys:
            if key not in item:
                raise error(path, f"missing key `{key}` of the {cls.kind}")
        return {"center": vector(item["center"], f"{path}.center", d),
                "radius": scalar(item["radius"], f"{path}.radius")}

    @classmethod
    def convert(cls, numbers: dict[str, Any]) -> dict[str, Any]:
        return {"center": np.asarray(numbers["center"], dtype=float),
                "radius": float(numbers["radius"])}


@dataclass(frozen=True, kw_only=True, eq=False)
class Circle(Sphere):
    """A disc in two coordinates (a :class:`Sphere` in the plane)."""

    kind: ClassVar[str] = "circle"

    @classmethod
    def parse(cls, item, path, d, vector, scalar, error):
        if d != 2:
            raise error(f"{path}.coords", f"a circle lives in 2 coordinates, got {d}; use "
                        "`sphere` for other dimensions")
        return super().parse(item, path, d, vector, scalar, error)


@dataclass(frozen=True, kw_only=True, eq=False)
class Box(Obstacle):
    """An axis-aligned box from ``lower`` to ``upper``."""

    kind: ClassVar[str] = "box"
    keys: ClassVar[tuple[str, ...]] = ("lower", "upper")

    lower: np.ndarray
    upper: np.ndarray

    def describe(self) -> str:
        return f"box [{_nums(self.lower)}] - [{_nums(self.upper)}]"

    def distance(self, y: np.ndarray) -> np.ndarray:
        lo, hi = self.lower - self.margin, self.upper + self.margin
        outside = np.maximum(np.maximum(lo - y, y - hi), 0.0)
        inside = np.minimum(y - lo, hi - y).min(axis=-1)
        return np.where((outside > 0).any(axis=-1), np.linalg.norm(outside, axis=-1), -inside)

    def g(self, y: Sequence[Any], number: Callable[[float], Any] = float) -> Any:
        pairs = list(zip(self.lower, self.upper, strict=True))
        mid = [(number(a) + number(b)) / 2 for a, b in pairs]
        half = [(number(b) - number(a)) / 2 + self.margin for a, b in pairs]
        terms = [((yi - m) / h) ** BOX_POWER for yi, m, h in zip(y, mid, half, strict=True)]
        return sum(terms) / len(terms) - 1

    def jet(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        mid = (self.lower + self.upper) / 2
        half = (self.upper - self.lower) / 2 + self.margin
        d = len(mid)
        z = (y - mid) / half
        g = (z**BOX_POWER).sum(axis=-1) / d - 1
        grad = BOX_POWER * z ** (BOX_POWER - 1) / half / d
        hess = np.zeros(y.shape + (d,))
        idx = np.arange(d)
        hess[..., idx, idx] = BOX_POWER * (BOX_POWER - 1) * z ** (BOX_POWER - 2) / half**2 / d
        return g, grad, hess

    def outline(self, a: int, b: int, inflated: bool = False) -> np.ndarray:
        m = self.margin if inflated else 0.0
        (x0, y0), (x1, y1) = self.lower[[a, b]] - m, self.upper[[a, b]] + m
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])

    def edges(self) -> list[np.ndarray]:
        lo, hi = self.lower - self.margin, self.upper + self.margin
        out = []
        for corner in np.array(np.meshgrid([0, 1], [0, 1], [0, 1])).T.reshape(-1, 3):
            for axis in range(3):
                if corner[axis] == 0:
                    end = corner.copy()
                    end[axis] = 1
                    out.append(np.array([lo + c * (hi - lo) for c in (corner, end)]))
        return out

    def numbers(self) -> dict[str, Any]:
        return {"lower": self.lower, "upper": self.upper}

    @classmethod
    def parse(cls, item, path, d, vector, scalar, error):
        for key in cls.keys:
            if key not in item:
                raise error(path, f"missing key `{key}` of the box")
        lower = vector(item["lower"], f"{path}.lower", d)
        upper = vector(item["upper"], f"{path}.upper", d)
        if not (upper > lower).all():
            raise error(f"{path}.upper", "every entry must exceed `lower`'s")
        return {"lower": lower, "upper": upper}


#: The shapes by their YAML ``type``.
SHAPES: dict[str, type[Obstacle]] = {cls.kind: cls for cls in (Circle, Sphere, Box)}


@dataclass(frozen=True)
class FrameObstacle:
    """An obstacle in the world's x, y, z (``shape``), kept from the origins of a robot's
    ``frames``: its clearance at joint values q is the smallest over those frames, their
    world positions given by ``positions(q)`` (shape (len(frames), ..., 3); the backend's
    kinematics)."""

    shape: Obstacle
    frames: tuple[str, ...]
    positions: Callable[[np.ndarray], np.ndarray] | None = field(
        default=None, repr=False, compare=False)

    @property
    def type(self) -> str:
        return self.shape.kind

    @property
    def margin(self) -> float:
        return self.shape.margin

    @property
    def label(self) -> str:
        return f"{self.shape.label} from {', '.join(self.frames)}"

    def clearance(self, x: np.ndarray) -> np.ndarray:
        """The smallest signed distance of the frames at joint values x (..., n), (...)."""
        return self.shape.distance(self.positions(np.asarray(x, dtype=float))).min(axis=0)

    def to_dict(self) -> dict[str, Any]:
        return {**self.shape.to_dict(), "frames": list(self.frames)}


def min_clearance(obstacles: Sequence[Obstacle | FrameObstacle], x: np.ndarray) -> np.ndarray:
    """The smallest clearance over all obstacles at each point, shape (...); +inf if none."""
    x = np.asarray(x, dtype=float)
    if not obstacles:
        return np.full(x.shape[:-1], np.inf)
    return np.min([o.clearance(x) for o in obstacles], axis=0)


def first_entry(obstacles: Sequence[Obstacle | FrameObstacle], v: np.ndarray, t: np.ndarray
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
