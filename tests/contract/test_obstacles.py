"""The contract of the obstacle shapes (``motionsketch_cli/spec/obstacles.py``): every class
in :data:`obstacles.SHAPES`, its barrier function (the symbolic metric's and a robot's
barrier factor), its clearance (the checks, ``errors/min_clearance``), its outline (the
figures), its parsing from a problem file and its round trip through a result file.

Parametrised over the registry, so a new shape is tested as soon as it is listed in
:data:`SHAPES`; it fails ``test_every_shape_has_examples`` until ``EXAMPLES`` holds a
problem file's item of it (one in 3 coordinates to be kept from a robot's frames).  For
each example:

* parsing by the loader's reader gives the shape with its numbers, and parses
  :meth:`~Obstacle.to_dict` back to the same obstacle; :meth:`~Obstacle.from_dict` (the result
  file's reader) too, from plain lists;
* g (:meth:`~Obstacle.g` on numbers and on sympy symbols, :meth:`~Obstacle.jet`) agrees with
  the clearance's sign: negative inside, and positive only outside (well outside, always);
  its gradient and Hessian against central differences;
* the outline is finite and closed, grows by the margin when inflated, and lies on the
  obstacle (2 coordinates); the 3-D edges lie on the inflated obstacle's surface;
* :class:`FrameObstacle` around it: the clearance is the least over the frames' positions,
  and its result-file attributes read back as the shape in x, y, z.
"""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest
import yaml

from motionsketch_cli.spec import sections
from motionsketch_cli.spec.obstacles import SHAPES, FrameObstacle, Obstacle
from motionsketch_cli.spec.yaml import Fields, read_yaml

#: The states the examples live in.
STATE = ("x", "y", "z", "w")
#: Problem-file items of every shape (YAML, as under ``obstacles:``), in 2 and 3 coordinates
#: (3-D ones in x, y, z, the world's of a robot), some with expressions and out of order.
EXAMPLES = {
    "circle": ["{type: circle, coords: [w, y], center: [0.5, -sqrt(2)/4], radius: 0.4, "
               "margin: 0.1}"],
    "sphere": ["{type: sphere, coords: [z, x], center: [1, 2], radius: 0.5}",
               "{type: sphere, coords: [x, y, z], center: [0.2, -0.1, 0.3], radius: 0.3, "
               "margin: 0.05}"],
    "box": ["{type: box, coords: [y, w], lower: [-0.2, 0.1], upper: [0.6, pi/6], margin: 0.05}",
            "{type: box, coords: [x, y, z], lower: [0, 0, 0], upper: [0.5, 0.2, 0.4], "
            "margin: 0.02}",
            # turned: 30 degrees about (1, 1, 1) / sqrt(3), MoveIt's center/size form
            "{type: box, coords: [x, y, z], center: [0.1, -0.2, 0.3], size: [0.5, 0.2, 0.4], "
            "orientation: [0.1494292, 0.1494292, 0.1494292, 0.9659258], margin: 0.02}"],
    "cylinder": ["{type: cylinder, coords: [x, y, z], center: [0.2, 0.1, -0.1], radius: 0.15, "
                 "length: 0.6, orientation: [0.3826834, 0, 0, 0.9238795], margin: 0.02}",
                 "{type: cylinder, coords: [y, z, x], center: [0, 0, 0], radius: 0.3, "
                 "length: 0.5}"],
    "capsule": ["{type: capsule, coords: [x, w], a: [0, 0], b: [0.8, 0.3], radius: 0.2, "
                "margin: 0.05}",
                "{type: capsule, coords: [x, y, z], a: [0.1, 0.2, 0.3], b: [0.5, -0.1, 0.4], "
                "radius: 0.15, margin: 0.01}",
                "{type: capsule, coords: [x, y, z], center: [0, 0.1, 0.2], length: 0.5, "
                "radius: 0.1, orientation: [0, 0.3826834, 0, 0.9238795]}"],
}
CASES = [(kind, i) for kind in sorted(SHAPES) for i in range(len(EXAMPLES.get(kind, ())))]
#: Those in the world's x, y, z (what a robot keeps from its frames).
WORLD = [(kind, i) for kind, i in CASES
         if yaml.safe_load(EXAMPLES[kind][i])["coords"] == ["x", "y", "z"]]
#: Central differences' step: g is a polynomial of size ~1 here (the box's of degree 8), so
#: their error is rounding (eps / H ~ 2e-10) and truncation (H^2 |g'''| ~ 1e-9): below RTOL.
H = 1e-6
RTOL = 1e-6


def parse(text: str) -> Obstacle:
    """The obstacle of one YAML item, read as the loader reads a problem's ``obstacles``."""
    data, lines = read_yaml(f"obstacles:\n  - {text}\n", "<test>")
    (obstacle,) = sections.obstacles(Fields(data, lines, "<test>"), STATE, {})
    return obstacle


def plain(values: dict) -> dict:
    """A result file's attributes as plain data (lists, floats)."""
    return json.loads(json.dumps({k: v.tolist() if isinstance(v, np.ndarray) else v
                                  for k, v in values.items()}))


def same(a: Obstacle, b: Obstacle) -> None:
    """The same shape, coordinates, margin and numbers."""
    assert type(a) is type(b)
    assert (a.coords, a.coord_names, a.margin) == (b.coords, b.coord_names, b.margin)
    mine, theirs = a.numbers(), b.numbers()
    assert set(mine) == set(theirs)
    assert set(type(a).keys) <= set(mine) <= set(type(a).keys) | set(type(a).optional)
    for key in mine:
        np.testing.assert_array_equal(np.asarray(mine[key]), np.asarray(theirs[key]))


def extent(obstacle: Obstacle) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) corners of the inflated obstacle, from its outlines on every panel."""
    d = len(obstacle.coords)
    lo, hi = np.full(d, np.inf), np.full(d, -np.inf)
    for a, b in itertools.permutations(range(d), 2):
        points = obstacle.outline(a, b, inflated=True)
        lo[[a, b]] = np.minimum(lo[[a, b]], points.min(axis=0))
        hi[[a, b]] = np.maximum(hi[[a, b]], points.max(axis=0))
    return lo, hi


def samples(obstacle: Obstacle, count: int = 4000, seed: int = 0) -> np.ndarray:
    """Points (count, d) around the obstacle, out to twice its extent."""
    lo, hi = extent(obstacle)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    rng = np.random.default_rng(seed)
    return mid + 2 * half * rng.uniform(-1, 1, (count, len(mid)))


def g_of(obstacle: Obstacle, y: np.ndarray) -> np.ndarray:
    """g in plain arithmetic on numpy arrays (the symbolic metric's expression)."""
    return np.asarray(obstacle.g([y[..., i] for i in range(y.shape[-1])]))


@pytest.fixture(params=CASES, ids=[f"{kind}-{i}" for kind, i in CASES])
def example(request):
    kind, i = request.param
    return kind, EXAMPLES[kind][i], parse(EXAMPLES[kind][i])


@pytest.fixture(params=WORLD, ids=[f"{kind}-{i}" for kind, i in WORLD])
def world(request):
    kind, i = request.param
    return kind, EXAMPLES[kind][i], parse(EXAMPLES[kind][i])


@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_every_shape_has_examples(kind):
    assert EXAMPLES.get(kind), f"add a problem file's item of the {kind} to EXAMPLES"
    assert SHAPES[kind].kind == kind


def test_robot_shapes_have_3d_examples():
    from motionsketch_cli.backends.pinocchio.spec import ROBOT_SHAPES

    # a mesh is no shape of its own: it becomes the spheres of its cover
    # (backends/pinocchio/worldmesh.py, tests/test_world_mesh.py)
    assert "mesh" in ROBOT_SHAPES and "mesh" not in SHAPES
    assert set(ROBOT_SHAPES) - {"mesh"} <= {kind for kind, _ in WORLD}


def test_parse(example):
    kind, _, obstacle = example
    assert isinstance(obstacle, SHAPES[kind]) and obstacle.type == kind
    assert obstacle.coords == tuple(STATE.index(c) for c in obstacle.coord_names)
    d = len(obstacle.coords)
    for key, value in obstacle.numbers().items():
        expected = type(obstacle).size_of(key, d)
        assert np.shape(value) == expected and np.isfinite(value).all()
    assert kind in obstacle.describe() and all(c in obstacle.label for c in obstacle.coord_names)


def test_round_trips(example):
    _, _, obstacle = example
    values = obstacle.to_dict()
    assert set(values) == {"type", "coords", "margin", *obstacle.numbers()}
    assert set(type(obstacle).keys) <= set(values)
    assert values["type"] == obstacle.type and values["coords"] == list(obstacle.coord_names)
    same(Obstacle.from_dict(values, STATE), obstacle)
    same(Obstacle.from_dict(plain(values), STATE), obstacle)  # as a result file holds it
    # the attributes are a problem file's item: it parses to the same obstacle
    same(parse(json.dumps(plain(values))), obstacle)


@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_equal_obstacles_compare_equal_and_hash_alike(kind):
    # equal numbers in distinct arrays (a result file's round trip): equal, one hash; another
    # number or margin: not equal
    obstacle = parse(EXAMPLES[kind][0])
    again = Obstacle.from_dict(plain(obstacle.to_dict()), STATE)
    assert again == obstacle and hash(again) == hash(obstacle) and len({again, obstacle}) == 1
    assert dataclasses.replace(obstacle, margin=obstacle.margin + 0.5) != obstacle
    key = type(obstacle).keys[0]
    moved = {**plain(obstacle.to_dict())}
    moved[key] = (np.asarray(moved[key], dtype=float) + 0.25).tolist()
    assert Obstacle.from_dict(moved, STATE) != obstacle


def test_barrier_sign_agrees_with_clearance(example):
    _, _, obstacle = example
    y = samples(obstacle)
    x = np.zeros((len(y), len(STATE)))
    x[:, list(obstacle.coords)] = y
    clearance = obstacle.clearance(x)
    np.testing.assert_array_equal(clearance, obstacle.distance(y))
    g = obstacle.jet(y)[0]
    np.testing.assert_allclose(g, g_of(obstacle, y), rtol=1e-12, atol=1e-12)
    inside, outside = clearance < 0, clearance > 0
    assert inside.sum() > 50 and outside.sum() > 50  # the samples see both
    assert np.all(g[inside] < 0), "g >= 0 inside the obstacle"
    assert np.all(clearance[g > 0] > 0), "g > 0 at a point that is not clear"
    # a smooth g may bulge a little past a flat face (the box's superellipse), no further
    lo, hi = extent(obstacle)
    far = clearance > 0.25 * (hi - lo).max() / 2
    assert far.sum() > 50 and np.all(g[far] > 0), "g <= 0 well outside the obstacle"


def test_barrier_on_symbols_is_the_same_function(example):
    import sympy as sp

    _, _, obstacle = example
    symbols = sp.symbols(f"y0:{len(obstacle.coords)}", real=True)
    expression = obstacle.g(list(symbols), sp.Float)
    f = sp.lambdify(symbols, expression, "numpy")
    y = samples(obstacle, 50, seed=1)
    np.testing.assert_allclose(f(*y.T), obstacle.jet(y)[0], rtol=1e-12, atol=1e-12)


def differences(f, y: np.ndarray) -> np.ndarray:
    """Central differences of a pointwise f along each coordinate, derivative axis last."""
    columns = []
    for i in range(y.shape[-1]):
        e = np.zeros(y.shape[-1])
        e[i] = H
        columns.append((f(y + e) - f(y - e)) / (2 * H))
    return np.stack(columns, axis=-1)


def test_barrier_jet_against_differences(example):
    _, _, obstacle = example
    y = samples(obstacle, 40, seed=2)
    g, grad, hess = obstacle.jet(y)
    d = y.shape[-1]
    assert g.shape == (len(y),) and grad.shape == (len(y), d) and hess.shape == (len(y), d, d)
    expected = differences(lambda z: g_of(obstacle, z), y)
    assert np.abs(grad - expected).max() <= RTOL * np.abs(expected).max()
    expected = differences(lambda z: obstacle.jet(z)[1], y)
    assert np.abs(hess - expected).max() <= RTOL * np.abs(expected).max()


def test_outline(example):
    _, _, obstacle = example
    d = len(obstacle.coords)
    for a, b in itertools.permutations(range(d), 2):
        plain_outline = obstacle.outline(a, b)
        inflated = obstacle.outline(a, b, inflated=True)
        for points in (plain_outline, inflated):
            assert points.ndim == 2 and points.shape[1] == 2 and len(points) >= 4
            assert np.isfinite(points).all()
            np.testing.assert_allclose(points[0], points[-1], atol=1e-12)  # closed
        # inflating grows the drawing by the margin on every side: exactly for round and
        # axis-aligned shapes, by more for turned ones (a turned box's corners move out
        # along its own axes; a tilted cylinder's sampled rims, to their sampling's 1e-3)
        m = obstacle.margin
        turned = getattr(obstacle, "orientation", None) is not None
        low, high = plain_outline.min(axis=0) - inflated.min(axis=0), \
            inflated.max(axis=0) - plain_outline.max(axis=0)
        if turned:
            size = (plain_outline.max(axis=0) - plain_outline.min(axis=0)).max()
            assert (low >= m - 1e-3 * size).all() and (high >= m - 1e-3 * size).all()
        else:
            np.testing.assert_allclose(low, m, atol=1e-12)
            np.testing.assert_allclose(high, m, atol=1e-12)
        if d == 2:  # the whole obstacle on the panel: the outline is its boundary
            y = np.empty((len(inflated), 2))
            y[:, [a, b]] = inflated
            # the drawing grows by the margin with sharp corners, the distance's surface has
            # them rounded (the shape plus a ball): on it, or out to (sqrt 2 - 1) m at a corner
            gap = obstacle.distance(y)
            assert (gap >= -1e-12).all() and (gap <= (np.sqrt(2) - 1) * m + 1e-12).all()
            y[:, [a, b]] = plain_outline
            np.testing.assert_allclose(obstacle.distance(y), -m, atol=1e-12)


def test_edges_in_3d(world):
    _, _, obstacle = world
    assert obstacle.coord_names == ("x", "y", "z")
    edges = obstacle.edges()
    assert edges
    for line in edges:
        assert line.ndim == 2 and line.shape[1] == 3 and len(line) >= 2
        assert np.isfinite(line).all()
        # they draw the inflated obstacle with sharp edges: on the distance's surface (the
        # shape plus a ball of the margin's radius), or out to (sqrt 3 - 1) m at a corner
        gap = obstacle.distance(line)
        m = obstacle.margin
        assert (gap >= -1e-12).all() and (gap <= (np.sqrt(3) - 1) * m + 1e-12).all()


def test_frame_obstacle(world):
    """A robot's obstacle in the world's x, y, z, kept from two frames whose positions are
    affine in the joints here (the clearance is the least over them)."""
    _, _, shape = world
    assert shape.coords == (0, 1, 2)
    rng = np.random.default_rng(3)
    A, c = rng.standard_normal((2, 3, 2)) * 0.3, rng.standard_normal((2, 3)) * 0.1

    def positions(q: np.ndarray) -> np.ndarray:  # (frames, ..., 3)
        return np.stack([q @ A[f].T + c[f] for f in range(2)])

    wrapped = FrameObstacle(shape, frames=("tool", "elbow"), positions=positions)
    assert (wrapped.type, wrapped.margin) == (shape.type, shape.margin)
    assert "tool" in wrapped.label and shape.label in wrapped.label
    q = rng.standard_normal((200, 2))
    expected = np.minimum(shape.distance(positions(q)[0]), shape.distance(positions(q)[1]))
    np.testing.assert_array_equal(wrapped.clearance(q), expected)
    values = wrapped.to_dict()
    assert plain(values) == {**plain(shape.to_dict()), "frames": ["tool", "elbow"]}
    # the result file's reader keeps the shape in the world's coordinates
    same(Obstacle.from_dict(plain(values), ("x", "y", "z")), shape)
