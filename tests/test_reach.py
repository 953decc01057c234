"""A barrier of finite reach (``metric.barrier.reach``, :mod:`backends.pinocchio.reach`): the
fade's weights are the derivatives of its values (finite differences) and join the barrier
without a reach and zero twice continuously; the C code (which skips what is beyond reach)
gives numpy's numbers on the Panda among every shape kind with its self pairs; a term within
R / 2 is the one without a reach to the bit and a term beyond R is nothing; the barrier's
derivatives match finite differences where terms fade; the file's key is checked (located
errors), described by ``msketch check``, written by ``msketch import moveit``; a solve with a
reach lands clear of the scene, as one without.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from motionsketch_cli.backends.pinocchio.reach import cut, weights

from .helpers import differences

C, POWER, REACH = 1.0, 2.0, 0.1


def test_the_weights_are_the_derivatives_of_the_values_and_join_smoothly():
    ell = np.array([0.05])
    cuts = cut(ell, REACH)
    ga, gR = cuts[0]
    assert ga == pytest.approx((1 + REACH / 2 / 0.05) ** 2 - 1)
    assert gR == pytest.approx((1 + REACH / 0.05) ** 2 - 1)
    g = np.linspace(0.5 * ga, 1.2 * gR, 4001)[None]
    v, w1, w2 = weights(g, C, POWER, cuts)
    h = 1e-6
    vp, w1p, _ = weights(g + h, C, POWER, cuts)
    vm, w1m, _ = weights(g - h, C, POWER, cuts)
    # central differences: O(h^2) and the rounding of v / h, against each one's largest
    assert w1 == pytest.approx((vp - vm) / (2 * h), rel=1e-6, abs=1e-8 * np.abs(w1).max())
    assert w2 == pytest.approx((w1p - w1m) / (2 * h), rel=1e-5, abs=1e-8 * np.abs(w2).max())
    plain = weights(g, C, POWER)
    inner, outer = g <= ga, g >= gR
    for a, b in zip((v, w1, w2), plain, strict=True):
        np.testing.assert_array_equal(a[inner], b[inner])  # the barrier without a reach
        assert (a[outer] == 0).all()
    for edge in (ga, gR):  # value, slope and curvature continuous at both ends of the fade
        below = weights(np.array([[edge * (1 - 1e-9)]]), C, POWER, cuts)
        above = weights(np.array([[edge * (1 + 1e-9)]]), C, POWER, cuts)
        for a, b in zip(below, above, strict=True):
            assert a == pytest.approx(b, rel=1e-6, abs=1e-9)
    assert np.isnan(weights(np.array([[-0.1, 0.0]]), C, POWER, cut(ell[:1], REACH))[0]).all()
    assert np.isinf(cut(ell, None)).all()


pin = pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from motionsketch_cli.backends.pinocchio.distance_barrier import distance_barrier  # noqa: E402
from motionsketch_cli.backends.pinocchio.distance_native import (  # noqa: E402
    NativeDistanceBarrier,
)
from motionsketch_cli.spec.obstacles import FrameObstacle, Sphere  # noqa: E402

from .test_checker import HOME, SHAPES, XYZ, configurations, panda, world  # noqa: E402
from .test_distance_native import assert_agree, near_home  # noqa: E402


def _both(obstacles, pairs, reach=REACH):
    kin = panda()[0]
    fast = NativeDistanceBarrier(obstacles, C, POWER, kin, pairs, reach=reach)
    if not fast.native:
        pytest.skip("no C compiler: the numpy path serves")
    return fast, distance_barrier(obstacles, C, POWER, kin, pairs, reach)


@pytest.mark.parametrize("reach", [0.05, 0.3])
def test_the_c_jets_are_numpys_with_a_reach(reach):
    kin, _, pairs = panda()
    fast, slow = _both(world(*SHAPES), pairs, reach)
    X = np.concatenate([configurations(kin, 300, seed=1), near_home(kin)])
    finite = assert_agree(fast, slow, X)
    assert 20 < finite.sum() < len(X)
    far = fast(X)[0][finite] == 1.0  # nothing within reach: beta is 1 exactly
    assert not far.all()
    if reach < 0.1:
        assert far.any()


def _one_sphere(kin, frame):
    shape = Sphere(center=np.array([0.45, 0.1, 0.45]), radius=0.1, **XYZ)
    return shape, (FrameObstacle(shape, (frame,),
                                 functools.partial(kin.positions, names=(frame,))),)


def test_a_term_within_half_the_reach_is_unchanged_and_one_beyond_it_is_nothing():
    kin, body, _ = panda()
    frame = body.frames[40]
    shape, obstacles = _one_sphere(kin, frame)
    plain = NativeDistanceBarrier(obstacles, C, POWER, kin)
    fast, _ = _both(obstacles, None)
    X = configurations(kin, 2000, seed=7)
    gap = shape.distance(kin.positions(X, (frame,)).reshape(-1, 3))  # one frame
    near, far = (gap > 0) & (gap < REACH / 2), gap >= REACH
    assert near.sum() > 10 and far.sum() > 10
    for a, b in zip(fast(X[near]), plain(X[near]), strict=True):
        np.testing.assert_array_equal(a, b)
    beta, db, ddb = fast(X[far])
    assert (beta == 1.0).all() and (db == 0).all() and (ddb == 0).all()
    assert (fast.value(X[far]) == 1.0).all()


def test_the_barrier_matches_finite_differences_where_terms_fade():
    kin, _, pairs = panda()
    fast, _ = _both(world(*SHAPES), pairs)
    X = near_home(kin, 400, seed=8, spread=0.5)
    beta = fast(X)[0]
    fading = np.flatnonzero(np.isfinite(beta) & (beta > 1) & (beta < 1.2))[:6]
    assert len(fading) >= 3
    b, db, ddb = fast(X[fading])
    bd, dbd, _ = differences(fast, X[fading])
    assert db == pytest.approx(bd, rel=1e-6, abs=1e-7)
    assert ddb == pytest.approx(dbd, rel=1e-5, abs=1e-5)


def test_the_numpy_path_serves_a_reach_without_a_compiler(monkeypatch):
    from motionsketch_cli.native import lib

    kin, _, pairs = panda()
    obstacles = world("turned box", "capsule")
    X = near_home(kin, 30, seed=9)
    fast, slow = _both(obstacles, pairs)
    monkeypatch.setattr(lib, "_compiler", lambda: None)
    fallback = NativeDistanceBarrier(obstacles, C, POWER, kin, pairs, folder=None, native=False,
                                     reach=REACH)
    assert not fallback.native
    for a, b in zip(fallback(X), slow(X), strict=True):
        np.testing.assert_array_equal(a, b)
    assert_agree(fast, slow, X)


PROBLEM = """\
robot: {model: panda, locked: {panda_finger_joint1: 0, panda_finger_joint2: 0}}
start: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
goal: [0.6, -0.5, 0.1, -2.0, 0, 1.571, 0.785]
obstacles:
  - {type: box, center: [0.5, 0.2, 0.45], size: [0.1, 0.1, 0.1]}
metric: {barrier: BARRIER}
sketch: {planner: none}
"""


@pytest.mark.parametrize("barrier, field, words", [
    ("{reach: 0.1}", "metric.barrier.reach", "form: distance"),
    ("{form: distance, reach: -1}", "metric.barrier.reach", "positive"),
    ("{form: distance, reach: 1000}", "metric.barrier.reach", "at most 100"),
    ("{form: distance, reach: .nan}", "metric.barrier.reach", ""),
])
def test_a_bad_reach_is_a_located_error(tmp_path, barrier, field, words):
    from motionsketch_cli import load_problem
    from motionsketch_cli.cli.app import run
    from motionsketch_cli.errors import ProblemError

    path = tmp_path / "p.yaml"
    path.write_text(PROBLEM.replace("BARRIER", barrier))
    with pytest.raises(ProblemError) as info:
        load_problem(path)
    message = str(info.value)
    assert "p.yaml:6" in message and field in message and words in message
    assert run(["check", str(path)]) == 2


def test_a_solve_with_a_reach_lands_clear_and_check_describes_it(tmp_path, capsys):
    import h5py

    from motionsketch_cli.cli.app import run

    outcomes = {}
    for name, barrier in (("plain", "{form: distance}"), ("reach", "{form: distance, reach: 0.1}")):
        path = tmp_path / f"{name}.yaml"
        path.write_text(PROBLEM.replace("BARRIER", barrier))
        assert run(["solve", str(path), "-o", str(tmp_path / f"{name}.h5"), "-q"]) == 0
        with h5py.File(tmp_path / f"{name}.h5") as f:
            outcomes[name] = (float(f["errors_corrected/min_clearance"][()]),
                              float(f["errors_corrected/final_state_error"][()]))
    for clearance, final in outcomes.values():
        assert clearance > 0 and final <= 1e-8
    capsys.readouterr()
    assert run(["check", str(tmp_path / "reach.yaml")]) == 0
    assert "faded out between 0.05 and 0.1 m (reach)" in capsys.readouterr().out


def test_the_home_is_within_reach_of_the_test_shapes():
    """The fixtures' shapes are near the arm (else the tests above would test nothing)."""
    kin, _, pairs = panda()
    fast, _ = _both(world(*SHAPES), pairs)
    assert fast(HOME[None])[0][0] > 1.0
