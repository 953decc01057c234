"""Systems with drift, the affine GHF (issue 12): xdot = f0(x) + F_d(x) u over [0, T].

What is checked here, each against a fact that does not come from the code under test:

* the Lagrangian L = w^T G w, w = p - T f0 (:class:`lagrangian.Drifted`): its Jacobian
  blocks against central differences of its residual, the residual itself against the
  Euler-Lagrange expression of L, and f0 = 0 against the Riemannian residual;
* the energy metric G = F^-T D F^-1 (w = F_d u gives w^T G w = |u|^2), and the mechanical
  form's G = blockdiag(k I, M W M);
* the model's drift jet and the control system's Jacobians against differences;
* the mechanical form against the same systems derived by hand (a pendulum, Kelly's
  cart-pole equations);
* the double integrator's exact minimum-energy transfer (u = 6 - 12 t, energy 12);
* the horizon T: a driftless plan reparametrised, its controls scaled by 1/T;
* bad input refused with exit code 2 and one line naming the file, the field and the line.

The shipped drift problems are compiled once per module (the cart-pole alone takes ~3 s).
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.integrate import simpson, trapezoid
from typer.testing import CliRunner

from motionsketch_cli import load_problem, solve, write_result
from motionsketch_cli.backends.pinocchio.kinematics import available as kinematics_available
from motionsketch_cli.cli.app import app
from motionsketch_cli.controllability import controllability
from motionsketch_cli.lagrangian import Drifted, Riemannian, lagrangian_for, residual
from motionsketch_cli.load import problem_from_text
from motionsketch_cli.status import Status
from motionsketch_cli.systems import Affine, OverHorizon, control_system

from .conftest import PROBLEMS, slow_if_costly
from .helpers import build

DRIFT_PROBLEMS = ("double_integrator", "dynamic_unicycle", "cart_pole", "double_pendulum",
                  "planar_quadrotor")
if kinematics_available():  # a robot with its dynamics from Pinocchio (the robots extra)
    DRIFT_PROBLEMS += ("double_pendulum_urdf",)
K = 1000.0
EPS = 1e-6

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def shipped_model():
    """``shipped_model(name)``: (problem, compiled) of a shipped problem, compiled once."""
    compiled: dict[str, tuple] = {}

    def get(name: str):
        if name not in compiled:
            problem = load_problem(PROBLEMS / f"{name}.yaml")
            compiled[name] = (problem, build(problem))
        return compiled[name]

    return get


def near_sketch(problem, model, M: int = 4, seed: int = 0) -> np.ndarray:
    """M points a little off the sketch (as the model contract test takes them)."""
    rng = np.random.default_rng(seed)
    return problem.sketch(rng.uniform(0.05, 0.95, M)) + 0.03 * rng.standard_normal((M, model.n))


def along(f, y: np.ndarray, axes, axis: int, eps: float = EPS) -> np.ndarray:
    """Central differences of f along each entry ``axes`` of the last axis of ``y`` (every
    row perturbed at once: the rows are independent points), stacked at ``axis``."""
    out = []
    for i in axes:
        e = np.zeros(y.shape[-1])
        e[i] = eps
        out.append((f(y + e) - f(y - e)) / (2 * eps))
    return np.stack(out, axis=axis)


def close(actual: np.ndarray, expected: np.ndarray, rtol: float) -> None:
    """|actual - expected| within rtol of the largest |expected| (the block's scale)."""
    assert actual.shape == expected.shape, (actual.shape, expected.shape)
    scale = max(float(np.abs(expected).max()), 1e-300)
    err = float(np.abs(actual - expected).max())
    assert err <= rtol * scale, (err, scale, err / scale)


def energy_metric(model, x: np.ndarray, k: float) -> np.ndarray:
    """G = F^-T D F^-1, D = diag(k (m times), 1 (p times)), from the model's frame."""
    F = model.frame(x)[0]
    H = np.linalg.inv(F)
    d = np.array([k] * model.m + [1.0] * model.p)
    return np.einsum("...ai,...a,...aj->...ij", H, d, H)


# --------------------------------------------------------------------------- the Lagrangian


@pytest.mark.slow
@pytest.mark.parametrize("name", slow_if_costly(DRIFT_PROBLEMS))
def test_drifted_jacobians_against_finite_differences(shipped_model, name):
    problem, model = shipped_model(name)
    assert model.has_drift
    chosen = lagrangian_for(model, problem.horizon)
    assert isinstance(chosen, Drifted) and chosen.horizon == problem.horizon
    rng = np.random.default_rng(3)
    n = model.n
    x = near_sketch(problem, model)
    p, a = rng.standard_normal(x.shape), rng.standard_normal(x.shape)
    for horizon in sorted({problem.horizon, 0.5}):  # the problem's, and one that is not 1
        lag = Drifted(model, horizon)
        R, Rx, Rp, M = lag.linearise(x, p, a, K)
        Ms, b = lag.split(x, p, K)
        assert R.shape == (len(x), n) and Rx.shape == Rp.shape == M.shape == (len(x), n, n)
        G = model.metric(x, K)[0][0]
        np.testing.assert_allclose(Ms, G, rtol=1e-13, atol=1e-13 * np.abs(G).max())
        np.testing.assert_allclose(M, G, rtol=1e-13, atol=1e-13 * np.abs(G).max())
        close(R, np.einsum("nlj,nj->nl", Ms, a) + b, 1e-12)  # R = M a + b
        close(R, residual(lag, x, p, a, K), 1e-12)
        # R_x[:, l, m] = dR_l / dx_m: the derivative axis last
        close(Rx, along(lambda y, lag=lag: residual(lag, y, p, a, K), x, range(n), axis=-1),
              1e-6)
        close(Rp, along(lambda q, lag=lag: residual(lag, x, q, a, K), p, range(n), axis=-1),
              1e-6)
        close(M, along(lambda c, lag=lag: residual(lag, x, p, c, K), a, range(n), axis=-1),
              1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("name", slow_if_costly(DRIFT_PROBLEMS))
def test_drifted_residual_is_half_the_euler_lagrange_expression(shipped_model, name):
    # L(x, p) = w^T G w, w = p - T f0(x), built here from the metric and the drift alone;
    # along a curve with x' = p, x'' = a: (1/2)(d/dt dL/dp - dL/dx)
    #   = G a + (1/2) d/de [2 G w](x + e p) - (1/2) dL/dx
    problem, model = shipped_model(name)
    T = problem.horizon
    rng = np.random.default_rng(4)
    x = near_sketch(problem, model, seed=1)
    p, a = rng.standard_normal(x.shape), rng.standard_normal(x.shape)

    def w_of(y, q):
        return q - T * model.drift(y)[0][0]

    def L(y, q=p):
        w = w_of(y, q)
        return np.einsum("ni,nij,nj->n", w, model.metric(y, K)[0][0], w)

    def momentum(y):  # dL/dp = 2 G w at fixed p
        return 2 * np.einsum("nij,nj->ni", model.metric(y, K)[0][0], w_of(y, p))

    eps = 1e-6
    d_dt = (momentum(x + eps * p) - momentum(x - eps * p)) / (2 * eps)
    L_x = along(L, x, range(model.n), axis=-1)
    G = model.metric(x, K)[0][0]
    expected = np.einsum("nij,nj->ni", G, a) + 0.5 * d_dt - 0.5 * L_x
    close(residual(lagrangian_for(model, problem.horizon), x, p, a, K), expected, 1e-6)


@pytest.mark.parametrize("name", slow_if_costly(DRIFT_PROBLEMS))
def test_energy_metric_and_the_action_of_the_inputs(shipped_model, name):
    # G = F^-T D F^-1 with F = [F_c F_d] (the mechanical form's blockdiag(k I, M W M) is
    # this too); a velocity beside the drift that the inputs make, w = F_d u, costs |u|^2
    problem, model = shipped_model(name)
    x = near_sketch(problem, model, seed=2)
    for k in (K, 7.0):
        G = model.metric(x, k)[0][0]
        close(G, energy_metric(model, x, k), 1e-10)
        np.testing.assert_allclose(G, np.swapaxes(G, -1, -2), rtol=0, atol=1e-12 * k)
    u = np.random.default_rng(5).standard_normal((len(x), model.p))
    w = np.einsum("nak,nk->na", model.frame(x)[0][..., model.m:], u)
    action = np.einsum("ni,nij,nj->n", w, model.metric(x, K)[0][0], w)
    np.testing.assert_allclose(action, np.sum(u**2, axis=1), rtol=1e-9)


BROCKETT = """\
name: brockett_small
state: [x1, x2, x3]
vector_fields:
  u1: [1, 0, -x2]
  u2: [0, 1, x1]
metric: {k: 100, form: energy}
start: [0, 0, 0]
goal: [0, 0, 1]
sketch:
  x1: 0.2*sin(2*pi*t)
  x2: 0.2*(1 - cos(2*pi*t))
solver: {method: steady, discretisation: differences, points: 80, warm_s: 0.5, warm_k: 30,
         warm_ds_max: 0, newton_test: residual, landing: change}
"""
#: The same system with a drift that is zero: the affine GHF must reduce to the geodesic one.
BROCKETT_ZERO_DRIFT = BROCKETT.replace("metric:", "drift: {x1: 0, x3: 0}\nmetric:")


@pytest.fixture(scope="module")
def brockett_pair():
    plain, drifted = problem_from_text(BROCKETT), problem_from_text(BROCKETT_ZERO_DRIFT)
    return plain, build(plain), drifted, build(drifted)


@pytest.mark.slow
def test_zero_drift_gives_the_riemannian_residual(brockett_pair):
    problem, plain, _, drifted = brockett_pair
    assert not plain.has_drift and drifted.has_drift
    assert isinstance(lagrangian_for(drifted), Drifted)
    assert isinstance(lagrangian_for(plain), Riemannian)
    rng = np.random.default_rng(6)
    x = near_sketch(problem, plain, M=6)
    p, a = rng.standard_normal(x.shape), rng.standard_normal(x.shape)
    for k in (100.0, K):
        geodesic = Riemannian(plain).linearise(x, p, a, k)
        affine = Drifted(drifted, 1.0).linearise(x, p, a, k)
        for name, want, got in zip(("R", "R_x", "R_p", "M"), geodesic, affine, strict=True):
            assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), name
        for want, got in zip(Riemannian(plain).split(x, p, k), Drifted(drifted).split(x, p, k),
                             strict=True):
            assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


def test_zero_drift_solves_like_the_driftless_problem(brockett_pair):
    plain_problem, plain, drifted_problem, drifted = brockett_pair
    a = solve(plain_problem, model=plain)
    b = solve(drifted_problem, model=drifted)
    # the same explicit solver settings; a system with drift falls back on the descent
    # where its route does not finish (neither needs to)
    assert replace(b.settings, steady=replace(b.settings.steady, fallback=False)) == a.settings
    assert b.settings.steady.fallback and not b.fallback
    assert str(a.status) == str(b.status) == "finished"
    assert a.corrected is not None and b.corrected is not None
    np.testing.assert_allclose(b.path, a.path, rtol=0, atol=1e-8)
    # the pure controls alike; the landed ones up to RK4's O(h^4): a system with drift lands
    # with extrapolated steps (landing.correct_controls(extrapolate=True)), to O(h^5)
    for which, tol in (("controls", 1e-8), ("corrected", 1e-6)):
        ua, ub = getattr(a, which).u, getattr(b, which).u
        np.testing.assert_allclose(ub, ua, rtol=0, atol=tol * np.abs(ua).max())
    # the drift problem's energy is Simpson's rule, the driftless one's the trapezoid: compare
    # each with its own rule applied to the other's controls
    t = a.flow.t
    for which, tol in (("controls", 1e-8), ("corrected", 1e-6)):
        ua, ub = getattr(a, which).u, getattr(b, which).u
        assert getattr(b, which).errors.energy == pytest.approx(
            simpson(np.sum(ua**2, axis=1), x=t), rel=tol)
        assert getattr(a, which).errors.energy == pytest.approx(
            trapezoid(np.sum(ub**2, axis=1), x=t), rel=tol)
    # the driftless landing is RK4 on 80 points: its miss in the independent integration is
    # O(h^4) (4e-8, at DOP853's own global error); the drift one's extrapolated steps, checked
    # on the knots (replay), land to O(h^5)
    assert a.corrected.errors.final_state_error < 1e-6
    assert b.corrected.errors.final_state_error < 1e-9
    assert b.corrected.errors.integration_error < 1e-10
    assert a.corrected.errors.integration_error is None


# --------------------------------------------------------------------------- jets, systems


@pytest.mark.parametrize("name", slow_if_costly(DRIFT_PROBLEMS))
def test_drift_jet_against_finite_differences(shipped_model, name):
    problem, model = shipped_model(name)
    x = near_sketch(problem, model, M=5, seed=7)
    n = model.n
    (f0,), active = model.drift(x, 0)
    (f0b, df0), active1 = model.drift(x, 1)
    (f0c, df0c, ddf0), active2 = model.drift(x, 2)
    np.testing.assert_array_equal(active, active1)
    np.testing.assert_array_equal(active, active2)
    np.testing.assert_allclose(f0b, f0, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(f0c, f0, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(df0c, df0, rtol=1e-14, atol=1e-14)
    r = len(active)
    assert f0.shape == (5, n) and df0.shape == (5, r, n) and ddf0.shape == (5, r, r, n)
    # df0[:, a, i] = d f0_i / d x_active[a]: the derivative axis first after the batch
    close(df0, along(lambda y: model.drift(y)[0][0], x, active, axis=1), 1e-6)
    close(ddf0, along(lambda y: model.drift(y, 1)[0][1], x, active, axis=1), 1e-6)
    inactive = [i for i in range(n) if i not in set(active.tolist())]
    if inactive:
        assert np.abs(along(lambda y: model.drift(y)[0][0], x, inactive, axis=1)).max() < 1e-9


@pytest.mark.parametrize("name", slow_if_costly(DRIFT_PROBLEMS))
def test_affine_system_jacobians_and_round_trip(shipped_model, name):
    problem, model = shipped_model(name)
    system = Affine(model)
    n, p = system.n, system.p
    assert (n, p) == (model.n, model.p) and system.names == tuple(model.field_names)
    rng = np.random.default_rng(8)
    x = near_sketch(problem, model, M=5, seed=9)
    u = rng.standard_normal((5, p))
    f, f_x, f_u = system.linearised(x, u)
    # xdot = f0 + F_d u, written out from the model's drift and frame
    Fd = model.frame(x)[0][..., model.m:]
    np.testing.assert_allclose(f, model.drift(x)[0][0] + np.einsum("nak,nk->na", Fd, u),
                               rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(system.velocity(x, u), f, rtol=1e-13, atol=1e-13)
    assert f_x.shape == (5, n, n) and f_u.shape == (5, n, p)
    # f_x[:, a, m] = d f_a / d x_m
    close(f_x, along(lambda y: system.velocity(y, u), x, range(n), axis=-1), 1e-6)
    close(f_u, along(lambda c: system.velocity(x, c), u, range(p), axis=-1), 1e-6)
    # the controls of the velocity they make are themselves
    np.testing.assert_allclose(system.controls(x, system.velocity(x, u)), u, rtol=0,
                               atol=1e-9 * max(1.0, np.abs(u).max()))
    # one point at a time (a single state, not a batch)
    np.testing.assert_allclose(system.velocity(x[0], u[0]), f[0], rtol=1e-13, atol=1e-13)
    # over a horizon T, in s = t/T: dx/ds = T f(x, u); the controls of dx/ds are those of
    # the physical velocity (dx/ds) / T
    T = 2.0
    over = OverHorizon(system, T)
    np.testing.assert_allclose(over.velocity(x, u), T * f, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(over.controls(x, T * system.velocity(x, u)), u, rtol=0,
                               atol=1e-9 * max(1.0, np.abs(u).max()))
    g, g_x, g_u = over.linearised(x, u)
    close(g_x, along(lambda y: over.velocity(y, u), x, range(n), axis=-1), 1e-6)
    close(g_u, along(lambda c: over.velocity(x, c), u, range(p), axis=-1), 1e-6)
    np.testing.assert_allclose(g, T * f, rtol=1e-13, atol=1e-13)
    # what the pipeline drives: Affine, over the horizon where T != 1
    chosen = control_system(model, problem.horizon)
    if problem.horizon == 1.0:
        assert isinstance(chosen, Affine)
    else:
        assert isinstance(chosen, OverHorizon) and isinstance(chosen.system, Affine)
        assert chosen.horizon == problem.horizon


@pytest.mark.parametrize("name", slow_if_costly(DRIFT_PROBLEMS))
def test_accessibility_is_what_is_checked_with_drift(shipped_model, name):
    problem, model = shipped_model(name)
    t = np.linspace(0.0, 1.0, 50)
    chow = controllability(model, control_system(model, problem.horizon), problem.sketch(t), t)
    assert chow.test == "accessibility"
    assert chow.controllable
    assert "accessibility rank condition" in chow.summary()


# --------------------------------------------------------------------------- mechanics


PENDULUM = """\
name: pendulum
state: [th, th_dot]
mechanics:
  kinetic: 0.5*(2 + cos(th))*th_dot**2
  potential: -9.81*cos(th)
  actuated: [th]
metric: {k: 100}
start: {th: 0, th_dot: 0}
goal: {th: 1, th_dot: 0}
solver: {method: steady, points: 60, landing: change}
"""
# The same pendulum by hand: M = 2 + cos th, M' = -sin th, and Euler-Lagrange
#   M thdd + M' thd^2 - (1/2) M' thd^2 + V' = tau,  V' = 9.81 sin th
#   => thdd = (tau + (1/2) sin th thd^2 - 9.81 sin th) / (2 + cos th)
PENDULUM_BY_HAND = """\
name: pendulum_by_hand
state: [th, th_dot]
drift:
  th: th_dot
  th_dot: (0.5*sin(th)*th_dot**2 - 9.81*sin(th))/(2 + cos(th))
vector_fields:
  tau_th: [0, 1/(2 + cos(th))]
metric: {k: 100}
start: {th: 0, th_dot: 0}
goal: {th: 1, th_dot: 0}
sketch:
  th: (1 - cos(pi*t))/2
  th_dot: pi/2*sin(pi*t)
solver: {method: steady, points: 60, landing: change}
"""


@pytest.mark.slow
def test_mechanical_pendulum_is_the_hand_written_control_affine_system():
    mech_problem = problem_from_text(PENDULUM)
    hand_problem = problem_from_text(PENDULUM_BY_HAND)
    mech, hand = build(mech_problem), build(hand_problem)
    assert mech.has_drift and mech.form == "energy" and mech.field_names == ("tau_th",)
    rng = np.random.default_rng(10)
    x = np.column_stack([rng.uniform(-np.pi, np.pi, 8), rng.normal(0, 2, 8)])
    th, thd = x.T
    f0 = np.column_stack([thd, (0.5 * np.sin(th) * thd**2 - 9.81 * np.sin(th))
                          / (2 + np.cos(th))])
    field = np.column_stack([np.zeros(8), 1 / (2 + np.cos(th))])
    for model in (mech, hand):
        np.testing.assert_allclose(model.drift(x)[0][0], f0, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.frame(x)[0][..., model.m:][..., 0], field,
                                   rtol=1e-12, atol=1e-12)
    # a fully actuated pendulum: F_c = (1, 0) either way, so the metrics agree too:
    # G = blockdiag(k, M^2) (M W M with W = 1)
    G = mech.metric(x, 100.0)[0][0]
    np.testing.assert_allclose(G, hand.metric(x, 100.0)[0][0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(G[:, 1, 1], (2 + np.cos(th)) ** 2, rtol=1e-12)
    np.testing.assert_allclose(G[:, 0, 0], 100.0, rtol=1e-12)
    np.testing.assert_allclose(G[:, 0, 1], 0.0, atol=1e-12)
    # the default sketch of the mechanical form is the hand file's cosine blend: one solve
    np.testing.assert_allclose(mech_problem.sketch(np.linspace(0, 1, 9)),
                               hand_problem.sketch(np.linspace(0, 1, 9)), rtol=0, atol=1e-12)
    a = solve(mech_problem, model=mech)
    b = solve(hand_problem, model=hand)
    np.testing.assert_allclose(a.path, b.path, rtol=0, atol=1e-8)
    np.testing.assert_allclose(a.corrected.u, b.corrected.u, rtol=0,
                               atol=1e-7 * np.abs(b.corrected.u).max())


def kelly_cart_pole(x: np.ndarray, u: float, m1=1.0, m2=0.3, l=0.5, g=9.81) -> np.ndarray:
    """Kelly (SIAM Review 2017, eq. 6.1-6.2): the cart-pole's state derivative, th = 0 down."""
    _, th, xd, thd = x.T
    s, c = np.sin(th), np.cos(th)
    xdd = (l * m2 * s * thd**2 + u + m2 * g * c * s) / (m1 + m2 * (1 - c**2))
    thdd = -(l * m2 * c * s * thd**2 + u * c + (m1 + m2) * g * s) / (l * m1 + l * m2 * (1 - c**2))
    return np.column_stack([xd, thd, xdd, thdd])


def random_cart_pole_states(M: int = 8, seed: int = 11) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.normal(0, 1, M), rng.uniform(-np.pi, np.pi, M),
                            rng.normal(0, 2, M), rng.normal(0, 3, M)])


def test_cart_pole_matches_kellys_equations(shipped_model):
    problem, model = shipped_model("cart_pole")
    assert problem.horizon == 2.0 and model.field_names == ("tau_x",) and model.p == 1
    x = random_cart_pole_states()
    drift = kelly_cart_pole(x, 0.0)
    np.testing.assert_allclose(model.drift(x)[0][0], drift, rtol=1e-12, atol=1e-12)
    # the input field: what a unit force adds to the drift (Kelly's equations are affine in u)
    field = kelly_cart_pole(x, 1.0) - drift
    np.testing.assert_allclose(model.frame(x)[0][..., model.m:][..., 0], field, rtol=1e-12,
                               atol=1e-12)
    u = np.random.default_rng(12).normal(0, 5, (len(x), 1))
    np.testing.assert_allclose(Affine(model).velocity(x, u),
                               np.stack([kelly_cart_pole(x[i:i + 1], u[i, 0])[0]
                                         for i in range(len(x))]), rtol=1e-12, atol=1e-12)


def test_cart_pole_metric_is_blockdiag_k_and_mwm(shipped_model):
    # G = blockdiag(k I, M W M): tau = M vdot + C v + grad V weighed by W = diag(1, k), the
    # cart (actuated) by 1 and the pole (unactuated) by k
    _, model = shipped_model("cart_pole")
    m1, m2, l = 1.0, 0.3, 0.5
    x = random_cart_pole_states(seed=13)
    c = np.cos(x[:, 1])
    mass = np.zeros((len(x), 2, 2))
    mass[:, 0, 0], mass[:, 1, 1] = m1 + m2, m2 * l**2
    mass[:, 0, 1] = mass[:, 1, 0] = m2 * l * c
    for k in (K, 7.0):
        G = model.metric(x, k)[0][0]
        W = np.diag([1.0, k])
        np.testing.assert_allclose(G[:, :2, :2], np.broadcast_to(k * np.eye(2), (len(x), 2, 2)),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(G[:, :2, 2:], 0.0, atol=1e-12 * k)
        np.testing.assert_allclose(G[:, 2:, :2], 0.0, atol=1e-12 * k)
        np.testing.assert_allclose(G[:, 2:, 2:], mass @ W @ mass, rtol=1e-12, atol=1e-12 * k)


# --------------------------------------------------------------------------- solves


@pytest.fixture(scope="module")
def double_integrator(shipped_model):
    problem, model = shipped_model("double_integrator")
    solved = {}

    def get(discretisation: str, k: float = K):
        key = (discretisation, k)
        if key not in solved:
            solved[key] = solve(problem, model=model, method="steady",
                                discretisation=discretisation, k=k)
        return solved[key]

    return get


@pytest.mark.parametrize("discretisation", ["differences", "chebyshev"])
def test_double_integrator_lands_on_the_minimum_energy_transfer(double_integrator,
                                                                discretisation):
    # x'' = u from rest at 0 to rest at 1 in T = 1: u* = 6 - 12 t, energy 12 exactly
    s = double_integrator(discretisation)
    assert str(s.status) == "finished" and s.corrected is not None
    t = s.flow.t
    assert t[0] == 0.0 and t[-1] == 1.0
    errors = s.corrected.errors
    assert errors.final_state_error < 1e-8
    assert errors.energy == pytest.approx(12.0, rel=1e-6)
    u_star = 6 - 12 * t
    du = s.corrected.u[:, 0] - u_star
    # any control that lands has energy 12 + int (u - u*)^2 dt: int u* du = 12 dx(1) - 6 dv(1)
    # vanishes for it, so the excess energy is the distance to u* squared
    assert errors.energy - 12.0 == pytest.approx(simpson(du**2, x=t), abs=1e-8)
    # on the grid RK4 integrates u*'s cubic path exactly and the landing recovers u* (to
    # 1e-13, measured; the GHF's controls are 7e-2 off); on Chebyshev nodes it keeps the least
    # change
    # of the GHF's O(1/k) controls (measured 2.8e-3 at k = 1e3, bounded by the energy's
    # excess: sqrt(1e-6 * 12) = 3.5e-3 in L2)
    assert np.abs(du).max() < (1e-4 if discretisation == "differences" else 5e-3)


def test_double_integrator_pure_energy_converges_like_one_over_k(double_integrator):
    errors = {k: abs(double_integrator("differences", k).controls.errors.energy - 12.0)
              for k in (1e3, 1e4)}
    assert errors[1e3] < 0.5  # O(1/k) away, and not there yet
    ratio = errors[1e3] / errors[1e4]
    assert 7.0 < ratio < 14.0, (errors, ratio)
    # and the plan itself approaches x* = 3 t^2 - 2 t^3 at the same rate
    miss = {}
    for k in (1e3, 1e4):
        s = double_integrator("differences", k)
        t = s.flow.t
        miss[k] = np.abs(s.path[:, 0] - (3 * t**2 - 2 * t**3)).max()
    assert 7.0 < miss[1e3] / miss[1e4] < 14.0, miss


#: The optima the swing-ups are compared with: Kelly (2017, SIAM Review, sec. 6-7) gives
#: 57.97 for the cart-pole; CasADi + IPOPT (scripts/peers_drift.py) 45.77 on the double
#: pendulum's 600 points (the issue's runs from a straight line: 48.9-50.0).
SWING_UP_OPTIMA = {"cart_pole": 57.97, "double_pendulum": 45.77}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SWING_UP_OPTIMA))
def test_the_swing_ups_land_on_the_goal_near_the_optimum(shipped_model, name):
    problem, model = shipped_model(name)
    s = solve(problem, model=model)
    assert s.status is Status.FINISHED
    landed = s.corrected.errors
    # the followed path on the controls' knots, extrapolated: its error estimated and small
    assert landed.integration_error < 1e-7
    assert landed.final_state_error < 1e-6
    assert s.controls.errors.final_state_error > 1e-3  # open-loop GHF controls alone do not
    assert SWING_UP_OPTIMA[name] <= landed.energy <= 1.1 * SWING_UP_OPTIMA[name]


UNICYCLE = """\
name: unicycle_horizon
state: [x, y, theta]
vector_fields:
  v: [cos(theta), sin(theta), 0]
  w: [0, 0, 1]
metric: {k: 300}
start: {x: 0, y: 0, theta: 0}
goal: {x: 0, y: 1, theta: 0}
sketch:
  theta: 0.5*sin(pi*t)
solver: {method: steady, discretisation: differences, points: 101, warm_s: 0.1,
         warm_k: 30, newton_test: residual, landing: change}
"""
#: The same motion over [0, 2]: the sketch rewritten in the time t in [0, 2].
UNICYCLE_T2 = UNICYCLE.replace("0.5*sin(pi*t)", "0.5*sin(pi*t/2)").replace(
    "metric:", "horizon: 2\nmetric:")


def test_horizon_rescales_time_and_controls_of_a_driftless_plan(tmp_path):
    one, two = problem_from_text(UNICYCLE), problem_from_text(UNICYCLE_T2)
    assert (one.horizon, two.horizon) == (1.0, 2.0)
    # the stored sketch is in the fraction t/T: the two files give the same curve
    s = np.linspace(0, 1, 11)
    np.testing.assert_allclose(two.sketch(s), one.sketch(s), rtol=0, atol=1e-12)
    a = solve(one, model=build(one))
    b = solve(two, model=build(two))
    assert str(a.status) == str(b.status) == "finished"
    assert not a.model.has_drift and b.problem.horizon == 2.0
    # the path in t/T is the same geodesic; the controls of x(t/T) are 1/T of x(t)'s
    np.testing.assert_allclose(b.path, a.path, rtol=0, atol=1e-8)
    np.testing.assert_allclose(b.controls.u, a.controls.u / 2, rtol=0,
                               atol=1e-8 * np.abs(a.controls.u).max())
    np.testing.assert_allclose(b.corrected.u, a.corrected.u / 2, rtol=0,
                               atol=1e-8 * np.abs(a.corrected.u).max())
    # int_0^T |u / T|^2 dt = E_1 / T
    for which in ("controls", "corrected"):
        assert getattr(b, which).errors.energy == pytest.approx(
            getattr(a, which).errors.energy / 2, rel=1e-8)
    assert b.corrected.errors.final_state_error < 1e-6
    out = write_result(tmp_path / "t2.h5", b)
    with h5py.File(out) as f:
        assert f["t"][0] == 0.0 and f["t"][-1] == pytest.approx(2.0, abs=1e-15)
        assert f["solver/horizon"][()] == 2.0
        assert not f["solver/drift"][()]
        np.testing.assert_allclose(f["corrected/u"][()], b.corrected.u)


# --------------------------------------------------------------------------- bad input


DI = """\
name: di
state: [x, v]
drift: {x: v}
vector_fields:
  u: [0, 1]
metric: {k: 100}
start: {x: 0, v: 0}
goal: {x: 1, v: 0}
sketch:
  v: 0.5*sin(pi*t)
solver: {points: 40}
"""
SINGULAR = """\
name: singular
state: [x, y]
drift: {x: 1}
vector_fields:
  u: [0, x]
metric: {k: 100}
start: {x: -1, y: 0}
goal: {x: 1, y: 1}
solver: {points: 41}
"""

#: case: (text, field, line, words in the message)
BAD = {
    "drift names an unknown state": (DI.replace("drift: {x: v}", "drift: {x: v, z: 1}"),
                                     "drift.z", 3, "not a state"),
    "horizon zero": (DI.replace("metric:", "horizon: 0\nmetric:"), "horizon", 6, "positive"),
    "horizon negative": (DI.replace("metric:", "horizon: -1\nmetric:"), "horizon", 6,
                         "positive"),
    "drift without fields": (DI.replace("vector_fields:\n  u: [0, 1]\n", ""), "drift", 3,
                             "vector_fields"),
    "drift with the seed form": (DI.replace("{k: 100}", "{k: 100, form: seed}"),
                                 "metric.form", 6, "energy"),
    "drift with the projector form": (DI.replace("{k: 100}", "{k: 100, form: projector}"),
                                      "metric.form", 6, "energy"),
    "drift with constraints": (DI.replace("metric:", "constraints: {holonomic: [x - v]}\n"
                                          "metric:"), "constraints", 6, "drift"),
    "velocity not named <coord>_dot": (PENDULUM.replace("th_dot", "thd"), "state", 2, "_dot"),
    "odd mechanical state": (PENDULUM.replace("[th, th_dot]", "[th, th_dot, z]"), "state", 2,
                             "even"),
    "kinetic not quadratic": (PENDULUM.replace("0.5*(2 + cos(th))*th_dot**2",
                                               "0.5*th_dot**2 + th_dot**4"),
                              "mechanics.kinetic", 4, "quadratic"),
    "kinetic with a linear term": (PENDULUM.replace("0.5*(2 + cos(th))*th_dot**2",
                                                    "0.5*th_dot**2 + th*th_dot"),
                                   "mechanics.kinetic", 4, "quadratic"),
    "actuated names a velocity": (PENDULUM.replace("actuated: [th]", "actuated: [th_dot]"),
                                  "mechanics.actuated[0]", 6, "not a coordinate"),
    "actuated names nothing known": (PENDULUM.replace("actuated: [th]", "actuated: [phi]"),
                                     "mechanics.actuated[0]", 6, "not a coordinate"),
    "mechanics beside fields": (PENDULUM.replace("metric:", "vector_fields: {u: [0, 1]}\n"
                                                 "metric:"), "mechanics", 3, "vector_fields"),
    "F singular on the sketch": (SINGULAR, "vector_fields", 4, "rank"),
}


@pytest.mark.parametrize("command", ["check", "solve"])
@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_drift_input_exits_2_with_one_line(case, command, tmp_path, monkeypatch):
    text, field, line, words = BAD[case]
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    result = run(command, path)
    assert result.exit_code == 2, (result.exit_code, result.output)
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"{path}:{line}: `{field}`: "), lines[0]
    assert words in lines[0], lines[0]
    assert not (tmp_path / "results").exists() or not any((tmp_path / "results").iterdir())


def test_the_fixtures_are_good_input_but_for_the_singular_sketch(tmp_path):
    # the bad cases above differ from these in one field: these must load (and the singular
    # one fail only on the sketch, at x = 0, half way)
    for text in (DI, PENDULUM, PENDULUM_BY_HAND, UNICYCLE, UNICYCLE_T2, SINGULAR):
        problem_from_text(text)
    path = tmp_path / "singular.yaml"
    path.write_text(SINGULAR)
    message = run("check", path).stderr
    assert re.search(r"t=0\.5\b", message) and "x = [0.0, 0.5]" in message, message


# --------------------------------------------------------------------------- the CLI


@pytest.mark.slow
def test_check_of_the_cart_pole_names_the_accessibility_rank_condition():
    result = run("check", PROBLEMS / "cart_pole.yaml")
    assert result.exit_code == 0, result.output
    assert "accessibility rank condition holds" in result.stdout
    assert "Chow" not in result.stdout


def test_solve_and_report_of_the_double_integrator(tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "di.h5"
    result = run("solve", PROBLEMS / "double_integrator.yaml", "-o", out, "-q")
    assert result.exit_code == 0, result.output
    with h5py.File(out) as f:
        assert f["solver/horizon"][()] == 1.0
        assert bool(f["solver/drift"][()])
        assert f["t"][0] == 0.0 and f["t"][-1] == 1.0
        assert f["errors_corrected/energy"][()] == pytest.approx(12.0, rel=1e-6)
        assert f["errors_corrected/final_state_error"][()] < 1e-8
        # the followed path on the controls' knots: its error estimate is stored beside
        assert 0 <= f["errors_corrected/integration_error"][()] < 1e-12
    report = run("report", out)
    assert report.exit_code == 0, report.output
    assert "double_integrator" in report.stdout and "corrected" in report.stdout
    assert "estimated integration error" in report.stdout
    data = run("report", out, "--json")
    assert data.exit_code == 0


# ------------------------------------------------------------- dynamics from Pinocchio

needs_pinocchio = pytest.mark.skipif(not kinematics_available(),
                                     reason="needs the robots extra (Pinocchio)")


@needs_pinocchio
def test_the_urdf_pendulum_is_pinocchios_dynamics(shipped_model):
    """f0 = (v, aba(q, v, 0)), F_d = (0, M^-1), G = blockdiag(k I, M^2) (both joints
    actuated: W = I), checked against Pinocchio's own forward dynamics and crba, and the
    drift's accelerations against the equations of motion M a + nle(q, v) = 0 (rnea)."""
    import pinocchio as pin

    problem, model = shipped_model("double_pendulum_urdf")
    assert model.state_names == ("joint1", "joint2", "joint1_dot", "joint2_dot")
    assert model.field_names == ("tau_joint1", "tau_joint2") and model.has_drift
    pm, data = model.kinematics.model, model.kinematics.data
    x = near_sketch(problem, model, 5)
    f = model.drift(x)[0][0]
    F = model.frame(x)[0]
    G = model.metric(x, K)[0][0]
    for b in range(len(x)):
        q, v = x[b, :2], x[b, 2:]
        M = pin.crba(pm, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(f[b, :2], v, rtol=0, atol=0)
        acc = f[b, 2:]
        np.testing.assert_allclose(M @ acc + pin.nonLinearEffects(pm, data, q, v), 0,
                                   atol=1e-10 * max(1.0, np.abs(M @ acc).max()))
        np.testing.assert_allclose(F[b, 2:, 2:], np.linalg.inv(M), rtol=1e-12)
        np.testing.assert_allclose(G[b, 2:, 2:], M @ M, rtol=1e-12)
        np.testing.assert_allclose(G[b, :2, :2], K * np.eye(2), rtol=1e-15)


@pytest.mark.slow
@needs_pinocchio
def test_the_urdf_pendulum_lands_its_lift(shipped_model):
    """The shipped lift (hanging to horizontal in 1 s) plans and lands on the goal, its
    controls integrated through Pinocchio's forward dynamics."""
    problem, model = shipped_model("double_pendulum_urdf")
    solution = solve(problem, model=model)
    assert solution.status == Status.FINISHED, solution.message
    assert solution.controls.errors.final_state_error < 1e-2  # the pure GHF's, O(1/k)
    assert solution.corrected.errors.final_state_error < 1e-6
    # the landing changes the controls little where the plan is nearly admissible
    pure, landed = solution.controls.errors.energy, solution.corrected.errors.energy
    assert abs(landed - pure) <= 1e-2 * pure


@needs_pinocchio
@pytest.mark.parametrize("change, field, words", [
    ("  dynamics: true\n", "  dynamics: true\n  actuated: [joint3]\n", "robot.actuated[0]"),
    ("  dynamics: true\n", "  dynamics: yes please\n", "robot.dynamics"),
    ("horizon: 1\n", "horizon: 1\ntasks: [{frame: joint2, point: fixed}]\n", "tasks"),
    ("metric:\n  k: 1000\n", "metric:\n  k: 1000\n  form: projector\n", "metric.form"),
])
def test_bad_dynamics_input_exits_2(tmp_path, change, field, words):
    text = (PROBLEMS / "double_pendulum_urdf.yaml").read_text()
    assert change in text
    path = tmp_path / "bad.yaml"
    path.write_text(text.replace(change, field))
    result = run("check", path)
    assert result.exit_code == 2, result.output
    assert f"`{words}`" in result.output and "Traceback" not in result.output


@needs_pinocchio
def test_check_of_the_urdf_pendulum_describes_its_dynamics():
    result = run("check", PROBLEMS / "double_pendulum_urdf.yaml")
    assert result.exit_code == 0, result.output
    assert "aba(q, v, 0)" in result.output
    assert "accessibility rank condition holds" in result.output


def test_mechanics_checks_are_numeric_and_bounded():
    """A mass matrix that is not symmetric, a kinetic energy that is not a quadratic form in
    the velocities (though it looks like one term by term), and too many coordinates are
    refused by field; the checks evaluate at random points (no symbolic simplify)."""
    from motionsketch_cli.errors import ProblemValueError
    from motionsketch_cli.load import problem_from_text

    base = """\
state: [a, b, a_dot, b_dot]
mechanics:
  mass_matrix: [[2, MIXED], [cos(a), 1]]
  potential: 0
  actuated: [a, b]
start: {a: 0, b: 0, a_dot: 0, b_dot: 0}
goal: {a: 1, b: 0, a_dot: 0, b_dot: 0}
"""
    symmetric = problem_from_text(base.replace("MIXED", "cos(a)"), "m.yaml")
    assert symmetric.system.mechanics.n_q == 2
    # sin(a)**2 + cos(a)**2 - 1 + cos(a) equals cos(a): symmetric, though written otherwise
    problem_from_text(base.replace("MIXED", "sin(a)**2 + cos(a)**2 - 1 + cos(a)"), "m.yaml")
    with pytest.raises(ProblemValueError) as info:
        problem_from_text(base.replace("MIXED", "sin(a)"), "m.yaml")
    assert info.value.field == "mechanics.mass_matrix" and "symmetric" in info.value.message
    kinetic = base.replace("  mass_matrix: [[2, MIXED], [cos(a), 1]]\n",
                           "  kinetic: a_dot**2 + a_dot*b_dot**2\n")
    with pytest.raises(ProblemValueError) as info:
        problem_from_text(kinetic, "m.yaml")
    assert info.value.field == "mechanics.kinetic"
    names = [f"q{i}" for i in range(7)]
    many = (f"state: [{', '.join(names + [n + '_dot' for n in names])}]\n"
            "mechanics: {kinetic: 0.5*q0_dot**2, actuated: [q0]}\n"
            f"start: [{', '.join(['0'] * 14)}]\ngoal: [{', '.join(['0'] * 14)}]\n")
    with pytest.raises(ProblemValueError) as info:
        problem_from_text(many, "m.yaml")
    assert info.value.field == "state" and "at most 6" in info.value.message
