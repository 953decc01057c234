"""The controls' replay of a system with drift in C (:mod:`native.replay`) against the numpy
loop of :func:`controls.follow.replay` it stands in for: the same path to rounding at every
level, the horizon's scale applied, the same knot where a path leaves the finite numbers, and
none without native code."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from motionsketch_cli import load_problem
from motionsketch_cli.controls.follow import replay
from motionsketch_cli.native import lib as native
from motionsketch_cli.spec.settings import NativeOptions
from motionsketch_cli.systems import ControlSystem, control_system

from .conftest import PROBLEMS
from .helpers import build, replays_blow_up_alike

pytestmark = pytest.mark.skipif(native._compiler() is None, reason="no C compiler")

DRIFT = ("double_integrator", "dynamic_unicycle", "cart_pole", "planar_quadrotor",
         "double_pendulum")


class NumpyOnly(ControlSystem):
    """The same system without its native replay: the numpy loop."""

    def __init__(self, system: ControlSystem) -> None:
        self.system, self.names, self.n, self.p = system, system.names, system.n, system.p

    def controls(self, x, v_t):
        return self.system.controls(x, v_t)

    def velocity(self, x, u):
        return self.system.velocity(x, u)

    def linearised(self, x, u):
        return self.system.linearised(x, u)


def system_of(name: str, folder=None) -> tuple[ControlSystem, object]:
    problem = load_problem(PROBLEMS / f"{name}.yaml")
    model = build(problem, native=NativeOptions(enabled=True, folder=folder))
    return control_system(model, problem.horizon), problem


def controls(p: int, t: np.ndarray, scale: float, seed: int) -> CubicSpline:
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0, 2 * np.pi, (3, p))
    u = sum(np.sin((k + 1) * np.pi * t[:, None] + phases[k]) / (k + 1) for k in range(3))
    return CubicSpline(t, scale * u, axis=0)


@pytest.mark.parametrize("name", DRIFT)
def test_the_c_replay_is_the_numpy_replay_to_rounding(name, tmp_path):
    system, problem = system_of(name, tmp_path)
    assert system.native_replay is not None
    t = np.linspace(0.0, 1.0, 41)
    spline = controls(system.p, t, 0.5, seed=len(name))
    start = problem.start
    fast, slow = replay(system, t, spline, start), replay(NumpyOnly(system), t, spline, start)
    assert fast.finite and slow.finite and fast.levels == slow.levels
    scale = np.abs(slow.x).max()
    # an unstable system (the pendulums) grows rounding along the path: tolerances by the
    # growth of the numpy path's own levels' spread, at least a few units of rounding
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-12 * max(scale, 1.0))
    np.testing.assert_allclose(fast.extrapolated, slow.extrapolated, rtol=0,
                               atol=1e-12 * max(scale, 1.0))


def test_the_horizon_scales_the_velocity(tmp_path):
    # the cart-pole runs over T = 2 (OverHorizon): its C replay is T f, as the numpy one
    system, problem = system_of("cart_pole", tmp_path)
    assert problem.horizon != 1.0
    inner = system.system.native_replay
    assert system.native_replay.scale == problem.horizon * inner.scale


def test_a_path_that_leaves_the_finite_numbers_ends_at_the_same_knot(tmp_path):
    # the cart-pole pushed by 1e200: its velocity's squares overflow at once
    system, problem = system_of("cart_pole", tmp_path)
    fast, slow = replays_blow_up_alike(system, NumpyOnly(system), np.linspace(0.0, 1.0, 21),
                                       problem.start, 1e200)
    finite = np.isfinite(slow.x)
    np.testing.assert_allclose(fast.x[finite], slow.x[finite], rtol=1e-12)


def test_no_native_code_when_it_is_off_and_none_for_the_projector_form():
    problem = load_problem(PROBLEMS / "cart_pole.yaml")
    off = build(problem, native=NativeOptions(enabled=False))
    assert off.native_replay() is None
    assert control_system(off, problem.horizon).native_replay is None
    rail = build(load_problem(PROBLEMS / "three_link_rail.yaml"),  # no fields: P u
                 native=NativeOptions(enabled=True))
    assert rail.native_replay() is None and control_system(rail).native_replay is None


@pytest.mark.parametrize("name", ["two_link_vertical", "unicycle_parallel_park", *DRIFT])
def test_the_velocity_at_a_point_is_numpys(name, tmp_path):
    # every stage of a followed path's integration asks for one point: one C call there
    system, problem = system_of(name, tmp_path)
    inner = system.system if problem.horizon != 1.0 else system
    native = inner.native_replay
    assert native is not None
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = problem.start + rng.normal(scale=0.3, size=system.n)
        u = rng.normal(size=system.p)
        model = inner.model
        B = model.frame(x)[0][..., model.m:]
        numpy_velocity = model.drift(x)[0][0] + B @ u
        np.testing.assert_allclose(native.velocity(x, u), numpy_velocity, rtol=1e-14,
                                   atol=1e-14 * np.abs(numpy_velocity).max())
        np.testing.assert_array_equal(inner.velocity(x, u), native.velocity(x, u))
