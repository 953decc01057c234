"""Obstacles: one family of shapes, each a class with its barrier function, clearance and outline.

An obstacle lives in some state coordinates (``coords``, e.g. x and y) -- or, for a robot,
in the world's x, y, z, kept from the origins of some frames (:class:`FrameObstacle`):

:class:`Circle` / :class:`Sphere` (g = |y - c|^2 / (r + margin)^2 - 1), :class:`Box`
(axis-aligned or turned by a quaternion), :class:`Cylinder` and :class:`Capsule`; each
class's docstring gives its distance and barrier.  ``margin`` inflates it.  Each shape
says, once:

* its *barrier function* g(y) (:meth:`Obstacle.g`), smooth, > 0 outside, in plain
  arithmetic that serves sympy symbols (the symbolic metric's barrier,
  :mod:`backends.symbolic.geometry`) and numpy arrays alike, and its numeric jet
  (:meth:`Obstacle.jet`: g, grad g, hess g, a robot's barrier by the chain rule);

* its *clearance*, the signed Euclidean distance from a point to the inflated obstacle
  (negative inside), for checks and for ``errors/min_clearance``;
* its outline on a panel of two of its coordinates and its edges in 3-D (the figures);
* how it is read from a problem file (:meth:`Obstacle.parse`) and written to a result
  file (:meth:`Obstacle.to_dict`, :meth:`Obstacle.from_dict`: the HDF5 attributes).

A new shape is one subclass here, listed in :data:`SHAPES`.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from motionsketch_cli.spec import poses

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
    #: ... and those of them that are one number (the others: one per coordinate, but for
    #: those of :attr:`sizes`, of a fixed length: a quaternion's 4) ...
    scalars: ClassVar[tuple[str, ...]] = ()
    sizes: ClassVar[dict[str, int]] = {}
    #: ... and the stored keys that a shape may lack (a box's ``orientation``).
    optional: ClassVar[tuple[str, ...]] = ()
    #: Keys a problem file may also give (other forms of the same numbers, e.g. a box's
    #: ``center`` and ``size``), beside :attr:`keys` and :attr:`optional`.
    aliases: ClassVar[tuple[str, ...]] = ()

    coords: tuple[int, ...]
    coord_names: tuple[str, ...]
    margin: float = 0.0

    @property
    def type(self) -> str:
        """The shape's kind (``circle``, ``sphere``, ``box``): the result file's ``type``."""
        return self.kind

    @classmethod
    def file_keys(cls) -> tuple[str, ...]:
        """Every key of the shape a problem file may give."""
        return (*cls.keys, *cls.optional, *cls.aliases)

    @classmethod
    def size_of(cls, key: str, d: int) -> tuple[int, ...]:
        """The shape of a stored number ``key`` of the shape in ``d`` coordinates."""
        if key in cls.scalars:
            return ()
        return (cls.sizes.get(key, d),)

    @classmethod
    def dimension_error(cls, d: int, present: Sequence[str]) -> str | None:
        """Why the shape cannot live in ``d`` coordinates with the keys ``present``, or None."""
        return None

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
        numbers = {key: values[key] for key in (*cls.keys, *cls.optional) if key in values}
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
    """A box from ``lower`` to ``upper``: axis-aligned, or (3 coordinates) turned about its
    centre m = (lower + upper) / 2 by the unit quaternion ``orientation`` R (its own axes
    are R's columns), so that a point y has the box coordinates z = R^T (y - m).

    A file gives ``lower``/``upper`` or ``center``/``size`` (full widths, MoveIt's box
    ``dimensions``), each with an optional ``orientation`` ``[qx, qy, qz, qw]``; the result
    file keeps ``lower``/``upper`` and, for a turned box, ``orientation``.

    * distance: the exact signed distance to the box grown by its margin m (the box plus a
      ball of radius m: its edges and corners rounded, so that a sphere of radius m about a
      point is clear of the box exactly where it is positive), d_box - m, in the box
      coordinates, where it is that of an axis-aligned box (distances are invariant under
      rotation): |max(|z| - h, 0)| outside, max_i(|z_i| - h_i) inside;
    * barrier: the superellipse g = (1/d) sum_i (z_i / (h_i + margin))^8 - 1 through the
      box's corners, in the box coordinates: it contains the box and bulges past a face
      by at most d^(1/8) - 1 (9 % in 3 coordinates); grad g = R grad_z g and
      hess g = R hess_z g R^T, hess_z g diagonal.  Without a rotation the numbers are
      those of the axis-aligned box to the bit.
    """

    kind: ClassVar[str] = "box"
    keys: ClassVar[tuple[str, ...]] = ("lower", "upper")
    optional: ClassVar[tuple[str, ...]] = ("orientation",)
    aliases: ClassVar[tuple[str, ...]] = ("center", "size")
    sizes: ClassVar[dict[str, int]] = {"orientation": 4}

    lower: np.ndarray
    upper: np.ndarray
    #: The unit quaternion [qx, qy, qz, qw] turning the box about its centre (None: none).
    orientation: np.ndarray | None = None

    @functools.cached_property
    def rotation(self) -> np.ndarray | None:
        """R (3, 3) of :attr:`orientation`, or None for an axis-aligned box."""
        return None if self.orientation is None else poses.rotation(self.orientation)

    def describe(self) -> str:
        if self.orientation is None:
            return f"box [{_nums(self.lower)}] - [{_nums(self.upper)}]"
        return (f"box at ({_nums((self.lower + self.upper) / 2)}) size "
                f"({_nums(self.upper - self.lower)}) orientation ({_nums(self.orientation)})")

    def _local(self, y: np.ndarray) -> np.ndarray:
        """Box coordinates z = R^T (y - m) of points y (..., 3)."""
        r = y - (self.lower + self.upper) / 2  # sums, not BLAS: the same bits for any layout
        return (r[..., :, None] * self.rotation).sum(axis=-2)

    def distance(self, y: np.ndarray) -> np.ndarray:
        if self.rotation is not None:  # distances are invariant under rotation
            half = (self.upper - self.lower) / 2
            return poses.box_distance(self._local(y), -half, half) - self.margin
        return poses.box_distance(y, self.lower, self.upper) - self.margin

    def g(self, y: Sequence[Any], number: Callable[[float], Any] = float) -> Any:
        pairs = list(zip(self.lower, self.upper, strict=True))
        mid = [(number(a) + number(b)) / 2 for a, b in pairs]
        half = [(number(b) - number(a)) / 2 + self.margin for a, b in pairs]
        if self.rotation is not None:  # z_i = sum_j R_ji (y_j - m_j)
            r = [yi - m for yi, m in zip(y, mid, strict=True)]
            z = [sum(number(self.rotation[j, i]) * r[j] for j in range(3)) for i in range(3)]
            terms = [(zi / h) ** BOX_POWER for zi, h in zip(z, half, strict=True)]
            return sum(terms) / len(terms) - 1
        terms = [((yi - m) / h) ** BOX_POWER for yi, m, h in zip(y, mid, half, strict=True)]
        return sum(terms) / len(terms) - 1

    def jet(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        mid = (self.lower + self.upper) / 2
        half = (self.upper - self.lower) / 2 + self.margin
        d = len(mid)
        z = ((y - mid) if self.rotation is None else self._local(y)) / half
        g = (z**BOX_POWER).sum(axis=-1) / d - 1
        grad = BOX_POWER * z ** (BOX_POWER - 1) / half / d
        diagonal = BOX_POWER * (BOX_POWER - 1) * z ** (BOX_POWER - 2) / half**2 / d
        if self.rotation is not None:
            R = self.rotation
            return g, grad @ R.T, np.einsum("ia,...a,ja->...ij", R, diagonal, R)
        hess = np.zeros(y.shape + (d,))
        idx = np.arange(d)
        hess[..., idx, idx] = diagonal
        return g, grad, hess

    def corners(self, inflated: bool = True) -> np.ndarray:
        """The 8 corners (8, 3) of the (inflated) turned box, in the world."""
        half = (self.upper - self.lower) / 2 + (self.margin if inflated else 0.0)
        return poses.corners((self.lower + self.upper) / 2, half, self.rotation)

    def outline(self, a: int, b: int, inflated: bool = False) -> np.ndarray:
        if self.rotation is not None:  # the shadow of the corners: their convex hull
            return poses.hull(self.corners(inflated)[:, [a, b]])
        m = self.margin if inflated else 0.0
        (x0, y0), (x1, y1) = self.lower[[a, b]] - m, self.upper[[a, b]] + m
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])

    def edges(self) -> list[np.ndarray]:
        if self.rotation is not None:
            corner = self.corners()  # index = 4 i + 2 j + k for the signs of x, y, z
            return [corner[[c, c | bit]] for c in range(8) for bit in (4, 2, 1)
                    if not c & bit]
        return poses.box_lines(self.lower - self.margin, self.upper + self.margin)

    def numbers(self) -> dict[str, Any]:
        out = {"lower": self.lower, "upper": self.upper}
        if self.orientation is not None:
            out["orientation"] = self.orientation
        return out

    @classmethod
    def dimension_error(cls, d: int, present: Sequence[str]) -> str | None:
        if "orientation" in present and d != 3:
            return f"an `orientation` (a quaternion) turns a box in 3 coordinates, not {d}"
        return None

    @classmethod
    def parse(cls, item, path, d, vector, scalar, error):
        if "center" in item or "size" in item:
            for key in ("center", "size"):
                if key not in item:
                    raise error(path, f"missing key `{key}` of the box (give `center` and "
                                "`size`, or `lower` and `upper`)")
                if key.replace("center", "lower").replace("size", "upper") in item:
                    raise error(path, "give `center` and `size`, or `lower` and `upper`, "
                                "not both")
            center = vector(item["center"], f"{path}.center", d)
            size = vector(item["size"], f"{path}.size", d)
            if not (size > 0).all():
                i = int(np.argmin(size > 0))
                raise error(f"{path}.size[{i}]", f"expected a positive width, got {size[i]:g}")
            lower, upper = center - size / 2, center + size / 2
        else:
            for key in cls.keys:
                if key not in item:
                    raise error(path, f"missing key `{key}` of the box")
            lower = vector(item["lower"], f"{path}.lower", d)
            upper = vector(item["upper"], f"{path}.upper", d)
            if not (upper > lower).all():
                raise error(f"{path}.upper", "every entry must exceed `lower`'s")
        out = {"lower": lower, "upper": upper}
        if "orientation" in item:
            why = cls.dimension_error(d, ("orientation",))
            if why:
                raise error(f"{path}.orientation", why)
            q = poses.read_quaternion(item["orientation"], f"{path}.orientation", vector,
                                      error)
            if not np.array_equal(poses.rotation(q), np.eye(3)):  # the identity: aligned
                out["orientation"] = q
        return out

    @classmethod
    def convert(cls, numbers: dict[str, Any]) -> dict[str, Any]:
        return {key: np.asarray(value, dtype=float) for key, value in numbers.items()}


class _Axial(Obstacle):
    """A shape round about an axis (its properties): the unit ``axis`` e through ``middle``
    m, its radial extent ``radial`` and its half-length ``axial`` (both inflated).  At a point
    y, t = e . (y - m) is the axial coordinate and s = |y - m|^2 - t^2 the squared
    distance from the axis; the barrier is the superellipse

        g = ((s / rho^2)^4 + (t / H)^8) / 2 - 1      (rho = radial, H = axial)

    which contains the cylinder of radius rho and half-length H (g <= 0 on it: each term is
    at most 1), passes through its rims and bulges past its faces by at most 2^(1/8) - 1
    (9 %), with the exact jet (u = s / rho^2, w = t / H, ds = 2 (y - m - t e)):

        grad g = 2 u^3 ds / rho^2 + 4 w^7 e / H,
        hess g = 6 u^2 ds ds^T / rho^4 + 4 u^3 (I - e e^T) / rho^2 + 28 w^6 e e^T / H^2.
    """

    def _axial_coordinates(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r = y - m, t, s) at points y (..., d)."""
        r = y - self.middle
        t = (r * self.axis).sum(axis=-1)  # not BLAS: the same bits for any layout
        return r, t, np.maximum((r * r).sum(axis=-1) - t * t, 0.0)

    def g(self, y: Sequence[Any], number: Callable[[float], Any] = float) -> Any:
        r = [yi - number(m) for yi, m in zip(y, self.middle, strict=True)]
        t = sum(number(e) * ri for e, ri in zip(self.axis, r, strict=True))
        s = sum(ri**2 for ri in r) - t**2
        rho2, H = number(self.radial**2), number(self.axial)
        return ((s / rho2) ** 4 + (t / H) ** 8) / 2 - 1

    def jet(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return poses.axial_jet(y - self.middle, self.axis, self.radial**2, self.axial)


@dataclass(frozen=True, kw_only=True, eq=False)
class Cylinder(_Axial):
    """A solid cylinder in 3 coordinates: radius ``radius``, length ``length`` along its axis
    e = R z (the turned z axis, MoveIt's and URDF's convention), centred at ``center``; R
    the unit quaternion ``orientation`` [qx, qy, qz, qw] (default: none, the axis along z).
    Its barrier is inflated to radius + margin, half-length length / 2 + margin (sharp rims,
    as the box's keeps its corners); its distance is to the cylinder grown by the margin with
    rounded rims (the cylinder plus a ball of radius margin).

    * distance: exact, in the axial coordinates (t, rho = |radial part|): with
      a = rho - radius and b = |t| - length / 2,
      sqrt(max(a, 0)^2 + max(b, 0)^2) + min(max(a, b), 0) - margin;
    * barrier: the axial superellipse (:class:`_Axial`) through the inflated rims.
    """

    kind: ClassVar[str] = "cylinder"
    keys: ClassVar[tuple[str, ...]] = ("center", "radius", "length", "orientation")
    scalars: ClassVar[tuple[str, ...]] = ("radius", "length")
    sizes: ClassVar[dict[str, int]] = {"orientation": 4}

    center: np.ndarray
    radius: float
    length: float
    orientation: np.ndarray

    @property
    def middle(self) -> np.ndarray:
        return self.center

    @functools.cached_property
    def axis(self) -> np.ndarray:
        return poses.rotation(self.orientation)[:, 2]

    @property
    def radial(self) -> float:
        return self.radius + self.margin

    @property
    def axial(self) -> float:
        return self.length / 2 + self.margin

    def describe(self) -> str:
        return (f"cylinder at ({_nums(self.center)}) radius {self.radius:g} length "
                f"{self.length:g} axis ({_nums(self.axis)})")

    def distance(self, y: np.ndarray) -> np.ndarray:
        _, t, s = self._axial_coordinates(y)  # grown by the margin with rounded rims
        return poses.cylinder_distance(t, np.sqrt(s), self.radius, self.length / 2) \
            - self.margin

    def rims(self, inflated: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The two rim circles (K, 3) of the (inflated) cylinder."""
        m = self.margin if inflated else 0.0
        u, v = poses.perpendicular(self.axis)
        half = (self.length / 2 + m) * self.axis
        return tuple(poses.circle(self.center + sign * half, u, v, self.radius + m)
                     for sign in (-1, 1))

    def outline(self, a: int, b: int, inflated: bool = False) -> np.ndarray:
        # a cylinder is the convex hull of its rims, so its shadow is that of theirs
        return poses.hull(np.vstack(self.rims(inflated))[:, [a, b]])

    def edges(self) -> list[np.ndarray]:
        low, high = self.rims()
        step = (len(low) - 1) // 8
        return [low, high, *(np.array([low[i], high[i]]) for i in range(0, len(low) - 1, step))]

    def numbers(self) -> dict[str, Any]:
        return {"center": self.center, "radius": self.radius, "length": self.length,
                "orientation": self.orientation}

    @classmethod
    def dimension_error(cls, d: int, present: Sequence[str]) -> str | None:
        return None if d == 3 else f"a cylinder lives in 3 coordinates, got {d}"

    @classmethod
    def parse(cls, item, path, d, vector, scalar, error):
        why = cls.dimension_error(d, ())
        if why:
            raise error(f"{path}.coords", why)
        for key in ("center", "radius", "length"):
            if key not in item:
                raise error(path, f"missing key `{key}` of the cylinder")
        q = (poses.read_quaternion(item["orientation"], f"{path}.orientation", vector,
                                      error)
             if "orientation" in item else np.array(poses.IDENTITY))
        return {"center": vector(item["center"], f"{path}.center", 3),
                "radius": scalar(item["radius"], f"{path}.radius"),
                "length": scalar(item["length"], f"{path}.length"), "orientation": q}

    @classmethod
    def convert(cls, numbers: dict[str, Any]) -> dict[str, Any]:
        return {key: float(value) if key in cls.scalars else np.asarray(value, dtype=float)
                for key, value in numbers.items()}


@dataclass(frozen=True, kw_only=True, eq=False)
class Capsule(_Axial):
    """The points within ``radius`` of the segment from ``a`` to ``b`` (any number of
    coordinates; a stadium in the plane).  A file gives ``a``, ``b`` and ``radius``, or (3
    coordinates) ``center``, ``length`` (of the segment, between the caps' centres: FCL's
    and coal's ``lz``), ``radius`` and ``orientation`` (the segment along the turned z, as a
    cylinder's axis); the result file keeps ``a``, ``b``, ``radius``.  Inflated: radius +
    margin.

    * distance: exact, |y - p(y)| - (radius + margin), p(y) the nearest point of the segment
      (t clipped to the half-length);
    * barrier: the axial superellipse (:class:`_Axial`) of the cylinder that holds the
      capsule, radius + margin and half-length |b - a| / 2 + radius + margin: it contains
      the capsule, touches its sides' middles and stays within 9 % of that cylinder.
    """

    kind: ClassVar[str] = "capsule"
    keys: ClassVar[tuple[str, ...]] = ("a", "b", "radius")
    scalars: ClassVar[tuple[str, ...]] = ("radius",)
    aliases: ClassVar[tuple[str, ...]] = ("center", "length", "orientation")

    a: np.ndarray
    b: np.ndarray
    radius: float

    @property
    def middle(self) -> np.ndarray:
        return (self.a + self.b) / 2

    @functools.cached_property
    def axis(self) -> np.ndarray:
        return (self.b - self.a) / np.linalg.norm(self.b - self.a)

    @property
    def half(self) -> float:
        """Half the segment's length."""
        return float(np.linalg.norm(self.b - self.a)) / 2

    @property
    def radial(self) -> float:
        return self.radius + self.margin

    @property
    def axial(self) -> float:
        return self.half + self.radius + self.margin

    def describe(self) -> str:
        return f"capsule ({_nums(self.a)}) - ({_nums(self.b)}) radius {self.radius:g}"

    def distance(self, y: np.ndarray) -> np.ndarray:
        r, t, _ = self._axial_coordinates(y)
        near = np.clip(t, -self.half, self.half)[..., None] * self.axis
        return np.linalg.norm(r - near, axis=-1) - self.radial

    def outline(self, a: int, b: int, inflated: bool = False) -> np.ndarray:
        # the shadow of a ball is a disc of its radius: that of the capsule, a stadium
        r = self.radius + (self.margin if inflated else 0.0)
        return poses.stadium(self.a[[a, b]], self.b[[a, b]], r)

    def edges(self) -> list[np.ndarray]:
        return poses.capsule_lines(self.a, self.b, self.radial)

    def numbers(self) -> dict[str, Any]:
        return {"a": self.a, "b": self.b, "radius": self.radius}

    @classmethod
    def parse(cls, item, path, d, vector, scalar, error):
        if "radius" not in item:
            raise error(path, "missing key `radius` of the capsule")
        radius = scalar(item["radius"], f"{path}.radius")
        posed = [key for key in cls.aliases if key in item]
        if posed:
            if "a" in item or "b" in item:
                raise error(path, "give `a` and `b`, or `center`, `length` and "
                            "`orientation`, not both")
            if d != 3:
                raise error(f"{path}.{posed[0]}", f"a capsule's pose (`center`, `length`, "
                            f"`orientation`) is in 3 coordinates, not {d}; give `a` and `b`")
            for key in ("center", "length"):
                if key not in item:
                    raise error(path, f"missing key `{key}` of the capsule")
            center = vector(item["center"], f"{path}.center", 3)
            length = scalar(item["length"], f"{path}.length")
            q = (poses.read_quaternion(item["orientation"], f"{path}.orientation", vector,
                                      error)
                 if "orientation" in item else np.array(poses.IDENTITY))
            half = length / 2 * poses.rotation(q)[:, 2]
            a, b = center - half, center + half
        else:
            for key in ("a", "b"):
                if key not in item:
                    raise error(path, f"missing key `{key}` of the capsule (or give its "
                                "`center`, `length` and `orientation`)")
            a, b = vector(item["a"], f"{path}.a", d), vector(item["b"], f"{path}.b", d)
        if not np.linalg.norm(b - a) > 0:
            raise error(f"{path}.b", "a capsule's ends must differ (a ball is a `sphere`)")
        return {"a": a, "b": b, "radius": radius}

    @classmethod
    def convert(cls, numbers: dict[str, Any]) -> dict[str, Any]:
        return {"a": np.asarray(numbers["a"], dtype=float),
                "b": np.asarray(numbers["b"], dtype=float), "radius": float(numbers["radius"])}


#: The shapes by their YAML ``type``.
SHAPES: dict[str, type[Obstacle]] = {cls.kind: cls for cls in (Circle, Sphere, Box, Cylinder,
                                                                Capsule)}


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
    #: The shape this is one sphere of the cover of (:mod:`backends.pinocchio.meshclearance`).
    covers: Any = field(default=None, repr=False, compare=False)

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
    return None if not hits else min(hits)[::-1]  # (j, t)
