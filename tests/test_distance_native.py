"""The exact-distance barrier in C (:mod:`backends.pinocchio.distance_native`) against the
numpy function it replaces (:func:`distance_barrier.distance_barrier`): the same beta, dbeta
and ddbeta to rounding on the Panda with its shipped collision spheres (VAMP's 59, those of
``tests/data/vamp_panda_spherized.urdf``: ``tests/test_link_spheres.py``) and the self pairs
its SRDF leaves, every shape kind alone and together (a sphere, an axis-aligned and a turned
box, a cylinder on a tilted axis, a capsule), a power that is not an integer, points near
every kind's surface and inside it (NaN where numpy has NaN), a small arm with unaligned
revolute and prismatic joints; ``value`` is ``__call__``'s beta to the bit; the numpy path
serves, with the same numbers, without a compiler; the robot model serves it
(``RobotModel.barrier``, ``barrier_value``, the joint limits' term).

Fixtures: ``tests/test_checker.py``'s Panda, shapes (placed in the arm's reach, so that many
random configurations collide) and small arm.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from motionsketch_cli import load_problem  # noqa: E402
from motionsketch_cli.backends.pinocchio.collision import body_obstacles  # noqa: E402
from motionsketch_cli.backends.pinocchio.distance_barrier import (  # noqa: E402
    distance_barrier,
)
from motionsketch_cli.backends.pinocchio.distance_native import (  # noqa: E402
    NativeDistanceBarrier,
    distance_source,
)
from motionsketch_cli.backends.pinocchio.pointjets import point_jets  # noqa: E402
from motionsketch_cli.load import compile_problem  # noqa: E402
from motionsketch_cli.native import lib  # noqa: E402
from motionsketch_cli.spec.distance import distance_jet  # noqa: E402
from motionsketch_cli.spec.obstacles import FrameObstacle, Sphere  # noqa: E402
from motionsketch_cli.spec.settings import NativeOptions  # noqa: E402

from .helpers import compile_errors  # noqa: E402
from .test_checker import HOME, SHAPES, XYZ, configurations, panda, small_arm, world  # noqa: E402

#: Agreement of C and numpy, relative to each configuration's largest entry (the same
#: formulas, their sums in another order) ...
TOL = 1e-12
C, POWER = 1.0, 2.0


def both(obstacles, pairs, kinematics=None, c=C, power=POWER):
    """(the C barrier, the numpy function); skips where no library is built."""
    kin = kinematics if kinematics is not None else panda()[0]
    fast = NativeDistanceBarrier(obstacles, c, power, kin, pairs)
    if not fast.native:
        pytest.skip("no C compiler: the numpy path serves")
    return fast, distance_barrier(obstacles, c, power, kin, pairs)


def assert_agree(fast, slow, X, c=C, power=POWER) -> np.ndarray:
    """The jets agree at X (B, n): NaN at the same configurations (every entry), the finite
    ones within :data:`TOL` of each configuration's largest, times its conditioning where a
    term is close (its g at most g_0 = (c / (beta - 1))^(1/p): the frames' positions round
    at 1e-16 m, 1e-16 / g of the term, in C and in Pinocchio alike); returns which are
    finite."""
    mine, numpy_ = fast(X), slow(X)
    finite = np.isfinite(numpy_[0])
    with np.errstate(divide="ignore"):  # beta = 1: nothing within a reach (test_reach.py)
        closest = (c / (numpy_[0][finite] - 1.0)) ** (1.0 / power)
    tol = TOL * np.maximum(1.0, 1e-2 / closest)[:, None]
    for a, b in zip(mine, numpy_, strict=True):
        assert a.shape == b.shape
        flat_a, flat_b = a.reshape(len(X), -1), b.reshape(len(X), -1)
        assert (np.isnan(flat_a).all(axis=1) == ~finite).all()
        assert np.isfinite(flat_b[finite]).all() and np.isnan(flat_b[~finite]).all()
        scale = np.abs(flat_b[finite]).max(axis=1, keepdims=True)
        assert (np.abs(flat_a[finite] - flat_b[finite]) <= tol * scale).all()
    np.testing.assert_array_equal(fast.value(X), mine[0])  # the value path: to the bit
    return finite


def near_home(kin, count: int = 200, seed: int = 0, spread: float = 0.4) -> np.ndarray:
    """Configurations about the Panda's home, within its limits (most of them free)."""
    rng = np.random.default_rng(seed)
    return np.clip(HOME + spread * rng.normal(size=(count, len(HOME))), kin.lower, kin.upper)


@pytest.mark.parametrize("part", ["world", "self", "both"])
def test_the_c_jets_are_numpys_on_the_panda(part):
    kin, _, pairs = panda()
    obstacles = world(*SHAPES) if part != "self" else ()
    fast, slow = both(obstacles, pairs if part != "world" else None)
    X = np.concatenate([configurations(kin, 300, seed=1), near_home(kin)])
    finite = assert_agree(fast, slow, X)
    assert 20 < finite.sum() < len(X)  # both kinds of configuration were met


@pytest.mark.parametrize("count", [10, 300])
def test_a_call_split_among_threads_gives_the_same_numbers_to_the_bit(count, monkeypatch):
    """MSKETCH_NATIVE_THREADS: the points are split into contiguous runs (from SPLIT points
    on), each on its own thread and scratch; every number is the one thread's."""
    from motionsketch_cli.backends.pinocchio.distance_native import SPLIT

    kin, _, pairs = panda()
    X = np.concatenate([configurations(kin, count // 2, seed=2),
                        near_home(kin, count - count // 2)])
    runs = {}
    for threads in ("1", "2", "3"):
        monkeypatch.setenv("MSKETCH_NATIVE_THREADS", threads)
        fast, _ = both(world(*SHAPES), pairs)
        assert len(fast._works) == int(threads)
        runs[threads] = (*fast(X), fast.value(X))
    assert (count >= SPLIT) == (count == 300)
    for other in ("2", "3"):
        for a, b in zip(runs["1"], runs[other], strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", SHAPES)
def test_every_shape_kind_alone(name):
    kin, _, _ = panda()
    fast, slow = both(world(name), None)
    finite = assert_agree(fast, slow, np.concatenate([configurations(kin, 300, seed=2),
                                                      near_home(kin, seed=2)]))
    assert 20 < finite.sum()


def test_a_power_that_is_not_an_integer_and_another_strength():
    kin, _, pairs = panda()
    fast, slow = both(world("turned box", "cylinder"), pairs, c=0.3, power=1.5)
    assert_agree(fast, slow, near_home(kin, seed=3), c=0.3, power=1.5)


def _point(kin, frame: str, q: np.ndarray) -> np.ndarray:
    return kin.positions(q[None], (frame,))[0, 0]


def _gradient(shape, y: np.ndarray) -> np.ndarray:
    """The gradient of the shape's distance at y (3,), outside it."""
    if shape.kind == "sphere":
        return (y - shape.center) / np.linalg.norm(y - shape.center)
    return distance_jet(shape, y[None])[1][0]


@pytest.mark.parametrize("name", SHAPES)
def test_points_near_the_surface_and_inside(name):
    """A shape grown (its margin) until the frame touches it at home, then the arm moved
    along the distance's gradient: at d = 1e-2 .. 1e-6 outside both agree (to the rounding
    of the frame's position against d), inside both have no value."""
    kin, body, _ = panda()
    frame = body.frames[40]
    shape = SHAPES[name]
    p0 = _point(kin, frame, HOME)
    outward = _gradient(shape, p0)
    for _ in range(60):  # a corner's or a rim's inflation is not a shift: a few rounds
        d0 = float(shape.distance(p0[None])[0])
        if abs(d0) < 1e-13:
            break
        shape = dataclasses.replace(shape, margin=shape.margin + d0)
    assert abs(d0) < 1e-13
    obstacle = FrameObstacle(shape, (frame,), functools.partial(kin.positions, names=(frame,)))
    fast, slow = both((obstacle,), None)
    grad = _gradient(shape, p0 + 1e-7 * outward)  # the grown shape's, just outside
    _, J, _ = point_jets(kin, (frame,)).jets(HOME[None])
    v = J[0, 0].T @ grad  # dd/dq at home
    v /= v @ v
    steps = np.array([1e-2, 1e-3, 1e-4, 1e-5, 1e-6])
    outside = HOME + steps[:, None] * v
    inside = HOME - steps[:, None] * v
    d = shape.distance(np.array([_point(kin, frame, q) for q in outside]))
    assert (d > 0.5 * steps).all() and (d < 2 * steps).all()
    assert assert_agree(fast, slow, outside).all()
    assert not assert_agree(fast, slow, inside).any()


def test_a_small_arm_with_unaligned_revolute_and_prismatic_joints():
    kin, body, pairs = small_arm()
    shapes = [SHAPES["turned box"], SHAPES["cylinder"], SHAPES["capsule"], SHAPES["box"],
              Sphere(center=np.array([0.2, 0.3, 0.4]), radius=0.1, **XYZ)]
    obstacles = tuple(o for s in shapes for o in body_obstacles(s, body, kin.positions))
    fast, slow = both(obstacles, pairs, kinematics=kin)
    finite = assert_agree(fast, slow, configurations(kin, 500, seed=6))
    assert 20 < finite.sum() < 500


def test_batches_of_any_shape_and_configurations_not_finite():
    kin, _, pairs = panda()
    fast, slow = both(world("capsule"), pairs)
    X = near_home(kin, 12, seed=4, spread=0.1)
    X[3, 2] = np.nan
    X[7, 0] = np.inf
    flat = fast(X)
    for a, b in zip(fast(X.reshape(3, 4, -1)), flat, strict=True):
        np.testing.assert_array_equal(a.reshape(b.shape), b)
    assert all(np.isnan(a[[3, 7]]).all() for a in flat)
    assert np.isfinite(flat[0][[0, 1, 2, 4, 5, 6]]).all()
    one = fast(X[0])
    assert one[0].shape == () and one[1].shape == (7,) and one[2].shape == (7, 7)
    np.testing.assert_array_equal(fast.value(X[0]), flat[0][0])
    np.testing.assert_array_equal(np.isnan(slow(X)[0]), np.isnan(flat[0]))
    with pytest.raises(ValueError, match="shape"):
        fast(X[:, :3])


def test_the_numpy_path_serves_without_a_compiler(monkeypatch, tmp_path):
    kin, _, pairs = panda()
    obstacles = world("turned box", "sphere")
    X = near_home(kin, 20, seed=5)
    reference = distance_barrier(obstacles, C, POWER, kin, pairs)(X)
    monkeypatch.setattr(lib, "_compiler", lambda: None)
    for slow in (NativeDistanceBarrier(obstacles, C, POWER, kin, pairs, folder=tmp_path),
                 NativeDistanceBarrier(obstacles, C, POWER, kin, pairs, native=False)):
        assert not slow.native
        for a, b in zip(slow(X), reference, strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(slow.value(X), reference[0])


def _distance_model(tmp_path, native):
    """A Panda problem of the distance form among every shape kind, with self pairs and its
    joint limits enforced (``tests/test_distance_barrier.py``'s, compiled with ``native``)."""
    scene = tmp_path / "s.scene.yaml"
    scene.write_text("obstacles:\n" + "".join(f"  - {{type: {kind}}}\n" for kind in (
        "box, center: [0.55, 0.0, 0.2], size: [0.1, 0.5, 0.02], "
        "orientation: [0, 0, 0.09983341664682815, 0.9950041652780258]",
        "box, center: [-0.4, 0.0, 0.2], size: [0.1, 0.3, 0.2]",
        "cylinder, center: [0.3, 0.4, 0.3], radius: 0.03, length: 0.4, "
        "orientation: [0, 0, 0, 1]",
        "capsule, a: [-0.3, 0.3, 0.5], b: [-0.3, -0.3, 0.5], radius: 0.03",
        "sphere, center: [0.0, -0.5, 0.6], radius: 0.05")))
    problem = tmp_path / "p.yaml"
    problem.write_text(
        "robot: {model: panda, locked: {panda_finger_joint1: 0, panda_finger_joint2: 0},"
        " self_collision: true}\nstart: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]\n"
        "goal: [0.3, -0.6, 0, -2.2, 0, 1.571, 0.785]\nscene: s.scene.yaml\n"
        "metric: {barrier: {form: distance}}\nsketch: {planner: none}\n")
    loaded = load_problem(problem)
    return loaded, compile_problem(loaded, native=native)


def test_the_robot_model_serves_the_c_barrier_and_its_value(tmp_path):
    loaded, model = _distance_model(tmp_path, NativeOptions(folder=tmp_path / "native"))
    if model._distance_code is None:
        pytest.skip("no C compiler: the numpy path serves")
    assert model.limit_barrier is not None
    x = loaded.sketch(np.linspace(0, 1, 9))
    near = x[4].copy()  # joint 7 within its limit's zone: the limits' term counts
    near[6] = model.kinematics.upper[6] - 0.3 * model.limit_barrier.upper_zone[6]
    x = np.concatenate([x, near[None]])
    mine, numpy_ = model.barrier(x), model._numpy_barrier(x)
    numpy_ = model.limit_barrier.add(numpy_, x)
    for a, b in zip(mine, numpy_, strict=True):
        np.testing.assert_allclose(a, b, rtol=TOL, atol=TOL * np.abs(b).max())
    assert model.limit_barrier.terms(x[-1:])[0][0] > 0
    np.testing.assert_array_equal(model.barrier_value(x), mine[0])
    np.testing.assert_array_equal(model.barrier_value(x.reshape(2, 5, -1)),
                                  mine[0].reshape(2, 5))
    # numpy only: the model's value is its barrier's
    _, off = _distance_model(tmp_path, NativeOptions(enabled=False))
    assert off._distance_code is None
    np.testing.assert_array_equal(off.barrier_value(x), off.barrier(x)[0])
    np.testing.assert_allclose(off.barrier_value(x), mine[0], rtol=TOL)


def test_spheres_alone_take_the_c_barrier_in_the_superellipse_form_too(tmp_path):
    """A sphere's barrier function is one in both forms: a joint-space robot among spheres
    (PHLAME's Kinova worlds: no tasks, so no tasks' C code) gets the distance form's C
    barrier, equal to the superellipse form's numpy barrier; a box keeps it numpy's."""
    problem = tmp_path / "p.yaml"
    body = ("robot: {model: panda, locked: {panda_finger_joint1: 0, panda_finger_joint2: 0},"
            " self_collision: true}\nstart: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]\n"
            "goal: [0.3, -0.6, 0, -2.2, 0, 1.571, 0.785]\nsketch: {planner: none}\n"
            "obstacles:\n  - {type: sphere, center: [0.0, -0.5, 0.6], radius: 0.05}\n"
            "  - {type: sphere, center: [0.5, 0.3, 0.2], radius: 0.08}\n")
    problem.write_text(body)
    loaded = load_problem(problem)
    model = compile_problem(loaded, native=NativeOptions(folder=tmp_path / "native"))
    assert model.barrier_form == "superellipse"
    if model._distance_code is None:
        pytest.skip("no C compiler: the numpy path serves")
    x = loaded.sketch(np.linspace(0, 1, 9))
    for a, b in zip(model.barrier(x), model.limit_barrier.add(model._numpy_barrier(x), x),
                    strict=True):
        np.testing.assert_allclose(a, b, rtol=TOL, atol=TOL * np.abs(b).max())
    problem.write_text(body + "  - {type: box, center: [-0.4, 0.0, 0.2], size: [0.1, 0.3, 0.2]}"
                       "\n")
    boxed = compile_problem(load_problem(problem), native=NativeOptions(folder=tmp_path / "n"))
    assert boxed._distance_code is None


@pytest.mark.skipif(lib._compiler() is None, reason="no C compiler")
def test_the_c_source_compiles_cleanly_under_wall_werror(tmp_path):
    assert compile_errors(tmp_path, distance_source()) == ""


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="no fork")
def test_a_child_forked_after_a_split_splits_on_threads_of_its_own(monkeypatch):
    """native.split's pools are per process: a child forked after the parent split a call
    (its pool's threads are not the child's) splits its own calls, and does not hang."""
    import multiprocessing

    monkeypatch.setenv("MSKETCH_NATIVE_THREADS", "2")
    kin, _, pairs = panda()
    fast, _ = both(world(*SHAPES), pairs)
    X = configurations(kin, 200, seed=5)
    expected = fast.value(X)  # the parent's pool now has its thread
    _FORKED[:] = [fast, X]  # the child's copy (fork), not pickled
    try:
        with multiprocessing.get_context("fork").Pool(1) as pool:
            got = pool.apply_async(_value_in_child).get(timeout=60)
    finally:
        _FORKED.clear()
    np.testing.assert_array_equal(got, expected)


_FORKED: list = []


def _value_in_child() -> np.ndarray:
    fast, X = _FORKED
    return fast.value(X)
