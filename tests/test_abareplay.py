"""A robot's torques replayed on Pinocchio's ``aba`` (:mod:`backends.pinocchio.abareplay`) and
its forward dynamics in one pass a point (:meth:`DynamicsModel.forward`), against the system
assembled from the model's drift and frame (f0 + F_d u, F_d = (0, M^-1 B): crba, its inverse,
aba(q, v, 0)): the same velocity, Jacobians and path to rounding, at every level, over a
horizon, fully and under-actuated, and the same knot where a path leaves the finite
numbers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from motionsketch_cli.backends.pinocchio.kinematics import available
from motionsketch_cli.controls.follow import replay
from motionsketch_cli.load import problem_from_text
from motionsketch_cli.systems import ControlSystem, OverHorizon, control_system

from .conftest import PROBLEMS
from .helpers import build, replays_blow_up_alike

pytestmark = pytest.mark.skipif(not available(), reason="needs the robots extra (Pinocchio)")

TEXT = (PROBLEMS / "double_pendulum_urdf.yaml").read_text()
#: The lift fully actuated (as shipped), and with its elbow alone (B = e_2, an acrobot).
VARIANTS = {"actuated": TEXT,
            "elbow": TEXT.replace("  dynamics: true\n", "  dynamics: true\n  actuated: [joint2]\n")}


class Assembled(ControlSystem):
    """xdot = f0(x) + F_d(x) u from the model's drift and frame, no replay of its own: the
    numpy loop of :func:`replay`, independent of ``aba`` under torques."""

    def __init__(self, model, scale: float = 1.0) -> None:
        self.model, self.scale = model, scale
        self.names, self.n, self.p = model.field_names, model.n, model.p

    def controls(self, x, v_t):
        raise NotImplementedError

    def velocity(self, x, u):
        B = self.model.frame(x)[0][..., self.model.m:]
        return self.scale * (self.model.drift(x)[0][0] + np.einsum("...ak,...k->...a", B, u))

    def linearised(self, x, u):
        raise NotImplementedError


def model_of(variant: str):
    problem = problem_from_text(VARIANTS[variant], PROBLEMS / "double_pendulum_urdf.yaml")
    return problem, build(problem)


def torques(p: int, t: np.ndarray, scale: float, seed: int) -> CubicSpline:
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0, 2 * np.pi, (3, p))
    u = sum(np.sin((k + 1) * np.pi * t[:, None] + phases[k]) / (k + 1) for k in range(3))
    return CubicSpline(t, scale * u, axis=0)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_the_forward_dynamics_is_the_assembled_system(variant):
    problem, model = model_of(variant)
    system = control_system(model)
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(scale=1.0, size=(6, 2)), rng.normal(size=(6, 2))], axis=1)
    u = rng.normal(size=(6, model.p))
    f, f_x, f_u = model.forward(x, u, 1)
    scale = np.abs(f).max()
    np.testing.assert_allclose(f, Assembled(model).velocity(x, u), rtol=0, atol=1e-13 * scale)
    # aba, and computeABADerivatives' acceleration (ABA's own pass) beside the derivatives
    np.testing.assert_allclose(model.forward(x, u)[0], f, rtol=0, atol=1e-13 * scale)
    # the assembled Jacobians: f_x from dF (dM^-1 = -M^-1 dM M^-1 through the RNEA's
    # derivatives) and the drift's, f_u = F_d
    F, dF = model.frame(x, 1)
    (_, df0), _ = model.drift(x, 1)
    assembled = np.einsum("...mak,...k->...am", dF[..., model.m:], u) + np.swapaxes(df0, -1, -2)
    np.testing.assert_allclose(f_x, assembled, rtol=0, atol=1e-11 * np.abs(f_x).max())
    np.testing.assert_allclose(f_u, F[..., model.m:], rtol=0, atol=1e-13 * np.abs(f_u).max())
    # the system takes them, a point at a time too
    np.testing.assert_allclose(system.velocity(x[0], u[0]), f[0], rtol=0, atol=1e-13 * scale)
    for got, want in zip(system.linearised(x, u), (f, f_x, f_u), strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("horizon", [1.0, 2.0])
def test_the_aba_replay_is_the_assembled_replay_to_rounding(variant, horizon):
    problem, model = model_of(variant)
    system = control_system(model, horizon)
    assert isinstance(system, OverHorizon) == (horizon != 1.0)
    assert system.native_replay.scale == horizon
    t = np.linspace(0.0, 1.0, 41)
    # from upright (unstable): small torques, so that rounding's growth stays near rounding
    # (0.5 N m on the elbow alone grows it to 1e-6 in 1 s, 2 N m overflows)
    spline = torques(model.p, t, 0.1, seed=5)
    fast = replay(system, t, spline, problem.start)
    slow = replay(Assembled(model, horizon), t, spline, problem.start)
    assert fast.finite and slow.finite and fast.levels == slow.levels
    scale = max(1.0, float(np.abs(slow.x).max()))
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(fast.extrapolated, slow.extrapolated, rtol=0, atol=1e-12 * scale)
    # the path moved: a test of a pendulum at rest would pass for any replay
    assert np.abs(slow.x[-1, -1] - slow.x[-1, 0]).max() > 1.0
    # the velocity at a point (a followed path's DOP853 stages)
    x, u = slow.x[-1, 7], spline(0.3)
    np.testing.assert_allclose(system.native_replay.velocity(x, u),
                               Assembled(model, horizon).velocity(x, u), rtol=0,
                               atol=1e-13 * scale)


def test_a_path_that_leaves_the_finite_numbers_ends_at_the_same_knot():
    problem, model = model_of("actuated")
    replays_blow_up_alike(control_system(model), Assembled(model), np.linspace(0.0, 1.0, 21),
                          problem.start, 1e160)


@pytest.mark.parametrize("points", [1, 7, 8, 300])
def test_the_batched_dynamics_is_the_loop_over_points(points):
    """``forward`` and ``inverse`` without derivatives take Pinocchio's batched calls
    (``abaInParallel``, ``rneaInParallel``) from :data:`kinematics.BATCHED` points on: the
    same numbers as ``aba`` and ``rnea`` point by point, to rounding, in any batch shape."""
    import pinocchio as pin

    _, model = model_of("actuated")
    kin = model.kinematics
    rng = np.random.default_rng(points)
    x = rng.uniform(-3, 3, (points, 2, 2 * kin.model.nv))
    y = rng.uniform(-5, 5, (points, 2, kin.model.nv))
    data = kin.model.createData()
    for method, one in ((kin.forward, pin.aba), (kin.inverse, pin.rnea)):
        (got,) = method(x, y, 0)
        assert got.shape == y.shape
        want = np.array([[one(kin.model, data, a[:2], a[2:], b) for a, b in zip(xa, ya,
                                                                                  strict=True)]
                         for xa, ya in zip(x, y, strict=True)])
        assert np.abs(got - want).max() <= 1e-12 * (1.0 + np.abs(want).max())
        (single,) = method(x[0, 0], y[0, 0], 0)  # one point: shape (nv,)
        assert single.shape == (kin.model.nv,)
        assert np.abs(single - want[0, 0]).max() <= 1e-12 * (1.0 + np.abs(want).max())
