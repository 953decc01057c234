"""The contract of the Lagrangian seam (``motionsketch_cli/lagrangian.py``): what the flow
minimises, R(x, p, a) = M(x) a + b(x, p) (the Euler-Lagrange equation of L, halved) and its
Jacobian blocks, which every discretisation and solver assembles unchanged.

Every implementation is reached as the pipeline reaches it, by
:func:`lagrangian.lagrangian_for` on a shipped problem's model: :class:`Riemannian` (seed
form, holonomic and non-holonomic, with an obstacle barrier), :class:`ProjectorRiemannian`
(symbolic, a Pinocchio robot, with a barrier), :class:`Drifted` (symbolic, a robot's
dynamics, over a horizon), each with its native code where the model has some and on the
numpy path.  For each:

* R (from :meth:`~Lagrangian.linearise` and from :meth:`~Lagrangian.split`) equals half the
  Euler-Lagrange expression d/dt dL/dp - dL/dx formed by central differences of the action
  L(x, p) alone (``ACTIONS``: made of the model's metric and drift values, not of the
  Lagrangian's code), and M = (d^2 L/dp^2) / 2;
* the blocks R_x, R_p, M against central differences of R; the flow's terms
  (:meth:`~Lagrangian.flow_linearisation`) against differences of M^-1 b;
* R affine in k (three values of k on one line), :meth:`~Lagrangian.k_derivative` its slope,
  :meth:`~Lagrangian.k_derivative_at_rest` the same where R = 0;
* the native path (the model's C terms) and the fused Chebyshev calls
  (:meth:`~Lagrangian.linearise_lu`, :meth:`~Lagrangian.residual_nodes`,
  :meth:`~Lagrangian.k_derivative_at_rest_nodes`) agree with the numpy path to rounding.

A new Lagrangian subclass is covered once :func:`lagrangian.lagrangian_for` returns it for some
model: add its action L(x, p) to ``ACTIONS`` and a shipped problem that reaches it to
``CASES``; ``test_every_lagrangian_class_is_exercised`` fails until both are there.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from motionsketch_cli import lagrangian as lagrangians
from motionsketch_cli.discretise.chebyshev import ChebyshevGrid, differentiation
from motionsketch_cli.discretise.residual import CovariantSystem
from motionsketch_cli.lagrangian import (
    Drifted,
    Lagrangian,
    ProjectorRiemannian,
    Riemannian,
    lagrangian_for,
    residual,
)
from motionsketch_cli.spec.settings import native_options

from ..helpers import perturbed


def energy(lagrangian, x, p, k):
    """L = p^T G(x) p (eq. 5): the model's metric at order 0."""
    G = lagrangian.model.metric(x, k)[0][0]
    return np.einsum("...i,...ij,...j->...", p, G, p)


def drifted_energy(lagrangian, x, p, k):
    """L = w^T G(x) w, w = p - T f0(x): the affine GHF's action in t/T."""
    w = p - lagrangian.horizon * lagrangian.model.drift(x)[0][0]
    G = lagrangian.model.metric(x, k)[0][0]
    return np.einsum("...i,...ij,...j->...", w, G, w)


#: Each Lagrangian class's action L(x, p), from the model's values alone.
ACTIONS = {Riemannian: energy, ProjectorRiemannian: energy, Drifted: drifted_energy}

#: (problem, native code on, horizon: None for the file's).
CASES = {
    "two_link_vertical": ("two_link_vertical", True, None),  # Riemannian, C terms
    "two_link_vertical-numpy": ("two_link_vertical", False, None),
    "unicycle_obstacle": ("unicycle_obstacle", True, None),  # non-holonomic, C terms x the
    # barrier factor
    "unicycle_obstacle-numpy": ("unicycle_obstacle", False, None),
    "three_link_rail": ("three_link_rail", True, None),  # ProjectorRiemannian, C table
    "three_link_rail-numpy": ("three_link_rail", False, None),
    "panda_plane": ("panda_plane", True, None),  # a robot's C terms
    "panda_plane-numpy": ("panda_plane", False, None),  # covectors_along
    "panda_obstacle": ("panda_obstacle", True, None),  # barrier_terms
    "panda_obstacle-numpy": ("panda_obstacle", False, None),
    "double_integrator": ("double_integrator", True, None),  # Drifted
    "dynamic_unicycle-T2.5": ("dynamic_unicycle", True, 2.5),
    "double_pendulum_urdf": ("double_pendulum_urdf", True, None),  # second jets by differences
}
#: The cases with native code, and their numpy twins.
NATIVE = sorted(name for name in CASES if f"{name}-numpy" in CASES)

K = 300.0
#: Central differences' step in x and along the curve: the terms are of size ~1-1e3 here
#: and smooth, so their error is rounding (eps / H ~ 2e-10, relative) and truncation
#: (H^2 ~ 1e-12): RTOL leaves three orders of margin, and a wrong term is off by O(1).
H = 1e-6
RTOL = 1e-6
#: L is quadratic in p and R affine in a: central differences in them are exact for any
#: step (up to rounding); one of size ~1 keeps the rounding smallest.
HP = 1.0
#: The same numbers by other sums (C against numpy, an identity in k): a few thousand ulps
#: of the largest term, room for reordered sums of terms that cancel.
ROUNDING = 1e-12


def action(lagrangian):
    """The action of the Lagrangian's class (or of the nearest base listed)."""
    return next(ACTIONS[c] for c in type(lagrangian).__mro__ if c in ACTIONS)


def _classes() -> set[type]:
    return {c for c in vars(lagrangians).values() if inspect.isclass(c)
            and issubclass(c, Lagrangian) and not inspect.isabstract(c)}


def lagrangian_of(loaded, case: str) -> tuple:
    name, native, horizon = CASES[case]
    problem, model = loaded(name, native)
    return problem, lagrangian_for(model, problem.horizon if horizon is None else horizon)


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request, loaded):
    return lagrangian_of(loaded, request.param)


def state(problem, n: int, M: int = 5, seed: int = 0) -> tuple[np.ndarray, ...]:
    """(x, p, a) at M points near the sketch (clear of the obstacles), p and a of size ~1."""
    rng = np.random.default_rng(seed)
    v = problem.sketch(rng.uniform(0.1, 0.9, M))
    x = perturbed(problem, v, 0.03 * rng.standard_normal((M, n)))
    return x, rng.standard_normal((M, n)), rng.standard_normal((M, n))


def along(f, z: np.ndarray, step: float = H) -> np.ndarray:
    """Central differences of a pointwise f along each coordinate of z (M, d), derivative
    axis last: (M, ..., d)."""
    columns = []
    for i in range(z.shape[-1]):
        e = np.zeros(z.shape[-1])
        e[i] = step
        columns.append((f(z + e) - f(z - e)) / (2 * step))
    return np.stack(columns, axis=-1)


def close(actual, expected, rtol=RTOL, scale=None):
    assert actual.shape == expected.shape
    if scale is None:
        scale = np.abs(expected).max(initial=0.0)
    assert np.abs(actual - expected).max(initial=0.0) <= rtol * max(scale, 1e-300)


def euler_lagrange(lagrangian, x, p, a, k) -> tuple[np.ndarray, float]:
    """Half the Euler-Lagrange expression of the class's action by differences, and the
    size of its two terms (the scale its error is relative to):

        1/2 (d/dt dL/dp - dL/dx),  d/dt dL/dp = d/ds dL/dp(x + s p, p + s a) at s = 0.
    """
    L = action(lagrangian)

    def L_p(y, q):
        return along(lambda w: L(lagrangian, y, w, k), q, HP)

    rate = (L_p(x + H * p, p + H * a) - L_p(x - H * p, p - H * a)) / (2 * H)
    L_x = along(lambda y: L(lagrangian, y, p, k), x)
    scale = max(np.abs(rate).max(), np.abs(L_x).max())
    return 0.5 * (rate - L_x), 0.5 * scale


def test_every_lagrangian_class_is_exercised(loaded):
    seen = {type(lagrangian_of(loaded, name)[1]) for name in CASES}
    assert _classes() <= seen, f"not exercised: {_classes() - seen}"
    assert _classes() <= set(ACTIONS), f"no action: {_classes() - set(ACTIONS)}"


def test_shapes(case):
    problem, lag = case
    n = problem.n
    x, p, a = state(problem, n)
    M, b = lag.split(x, p, K)
    assert M.shape == (len(x), n, n) and b.shape == (len(x), n)
    R, Rx, Rp, G = lag.linearise(x, p, a, K)
    assert R.shape == (len(x), n) and Rx.shape == Rp.shape == G.shape == (len(x), n, n)
    assert all(np.isfinite(t).all() for t in (M, b, R, Rx, Rp, G))


def test_residual_is_the_euler_lagrange_equation(case):
    problem, lag = case
    x, p, a = state(problem, problem.n, seed=1)
    expected, scale = euler_lagrange(lag, x, p, a, K)
    close(lag.linearise(x, p, a, K)[0], expected, scale=scale)
    close(residual(lag, x, p, a, K), expected, scale=scale)


def test_mass_is_half_the_second_derivative_in_p(case):
    problem, lag = case
    x, p, _ = state(problem, problem.n, seed=2)
    L = action(lag)
    hessian = along(lambda q: along(lambda w: L(lag, x, w, K), q, HP), p, HP)
    M = lag.split(x, p, K)[0]
    close(M, 0.5 * hessian, rtol=ROUNDING * 100)
    close(lag.linearise(x, p, p, K)[3], M, rtol=ROUNDING)
    close(M, np.swapaxes(M, -1, -2), rtol=ROUNDING)


def test_blocks_against_differences_of_the_residual(case):
    problem, lag = case
    x, p, a = state(problem, problem.n, seed=3)
    R, Rx, Rp, M = lag.linearise(x, p, a, K)
    close(R, residual(lag, x, p, a, K), rtol=ROUNDING)
    close(Rx, along(lambda y: residual(lag, y, p, a, K), x))
    close(Rp, along(lambda q: residual(lag, x, q, a, K), p))
    close(M, along(lambda c: residual(lag, x, p, c, K), a, HP), rtol=ROUNDING * 100)


def test_flow_terms_against_differences(case):
    """v_s = a + A with A = M^-1 b: (M^-1, A, A_x, A_p) against A's differences."""
    problem, lag = case
    x, p, _ = state(problem, problem.n, seed=4)

    def A(y, q):
        M, b = lag.split(y, q, K)
        return np.linalg.solve(M, b[..., None])[..., 0]

    Minv, A0, Ax, Ap = lag.flow_linearisation(x, p, K)
    M = lag.split(x, p, K)[0]
    close(Minv @ M, np.broadcast_to(np.eye(problem.n), M.shape), rtol=1e-8)
    close(A0, A(x, p), rtol=1e-8)
    close(Ax, along(lambda y: A(y, p), x))
    close(Ap, along(lambda q: A(x, q), p))


def test_affine_in_k(case):
    """R(k) = R_0 + k R_1: three values of k on one line, and k_derivative its slope."""
    problem, lag = case
    x, p, a = state(problem, problem.n, seed=5)
    k1, k2, k3 = 10.0, 300.0, 1e4
    R1, R2, R3 = (residual(lag, x, p, a, k) for k in (k1, k2, k3))
    slope = (R2 - R1) / (k2 - k1)
    close(R3, R1 + (k3 - k1) * slope, rtol=1e-9, scale=np.abs(R3).max())
    close(lag.k_derivative(x, p, a), slope, rtol=1e-9, scale=np.abs(R3).max() / k3)


def test_k_derivative_at_rest(case):
    """Where R = 0 (a = -M^-1 b pointwise) the shortcut equals the slope in k."""
    problem, lag = case
    x, p, _ = state(problem, problem.n, seed=6)
    M, b = lag.split(x, p, K)
    a = -np.linalg.solve(M, b[..., None])[..., 0]
    slope = lag.k_derivative(x, p, a)
    # R vanishes to rounding of its terms (a backward-stable solve); the shortcuts divide
    # what is left of it by k (or k - 1)
    terms = max(np.abs(b).max(), np.abs(np.einsum("...ij,...j->...i", M, a)).max())
    close(lag.k_derivative_at_rest(x, p, a, K), slope, rtol=ROUNDING,
          scale=max(np.abs(slope).max(), terms / K))


@pytest.mark.parametrize("name", NATIVE)
def test_native_terms_agree_with_numpy(loaded, name):
    problem, fast = lagrangian_of(loaded, name)
    _, slow = lagrangian_of(loaded, f"{name}-numpy")
    assert fast.native is not None, "the case is meant to exercise native code"
    assert slow.native is None
    x, p, a = state(problem, problem.n, seed=7)
    for mine, theirs in zip(fast.split(x, p, K), slow.split(x, p, K), strict=True):
        close(mine, theirs, rtol=ROUNDING)
    for mine, theirs in zip(fast.linearise(x, p, a, K), slow.linearise(x, p, a, K),
                            strict=True):
        close(mine, theirs, rtol=ROUNDING)
    close(fast.k_derivative(x, p, a), slow.k_derivative(x, p, a), rtol=ROUNDING,
          scale=np.abs(residual(slow, x, p, a, K)).max() / K)


def dense_jacobian(grid: ChebyshevGrid, Rx, Rp, G, shift) -> np.ndarray:
    """dR_i/dv_j = R_x,i delta_ij + R_p,i D_ij + G_i D2_ij - shift G_i delta_ij over the
    interior nodes, written out (the documented matrix, not either assembly)."""
    D, D2 = differentiation(grid.N)
    Di, D2i = D[1:-1, 1:-1], D2[1:-1, 1:-1]
    M, n = grid.M, grid.n
    J = (np.einsum("ij,iab->iajb", Di, Rp) + np.einsum("ij,iab->iajb", D2i, G))
    for i in range(M):
        J[i, :, i, :] += Rx[i] - shift * G[i]
    return J.reshape(M * n, M * n)


@pytest.mark.parametrize("name", NATIVE)
def test_fused_chebyshev_calls_agree_with_numpy(loaded, name):
    """The fused native calls on a Chebyshev grid (one C call for the nodes' v_t, v_tt, the
    terms, the matrix and its LU) give the numpy path's R, blocks and matrix; each is a
    capability of its own, and where a Lagrangian has none the grid falls back."""
    problem, fast = lagrangian_of(loaded, name)
    _, slow = lagrangian_of(loaded, f"{name}-numpy")
    nodes, k, shift = 10, K, 3.0
    native_grid = ChebyshevGrid(nodes, problem.start, problem.goal, native=native_options())
    numpy_grid = ChebyshevGrid(nodes, problem.start, problem.goal, native=None)
    rng = np.random.default_rng(8)
    v = problem.sketch(numpy_grid.t[1:-1])
    y = perturbed(problem, v, 0.01 * rng.standard_normal(v.shape)).ravel()
    reference = CovariantSystem(numpy_grid, slow)
    R_ref, blocks_ref = reference.linearisation(y, k)
    scale = np.abs(R_ref).max()
    fused = CovariantSystem(native_grid, fast)
    used = 0

    R = native_grid.residual(fast, y, k)
    if R is not None:
        used += 1
        close(R, R_ref, rtol=ROUNDING, scale=scale)
    close(fused.residual(y, k), R_ref, rtol=ROUNDING, scale=scale)

    out = native_grid.linearise(fast, y, k, shift)
    if out is not None:
        used += 1
        R, blocks, lu = out
        close(R, R_ref, rtol=ROUNDING, scale=scale)
        for mine, theirs in zip(blocks, blocks_ref, strict=True):
            close(np.asarray(mine), theirs, rtol=ROUNDING)
        # the factors are of the documented matrix: a solve's backward error is rounding
        J = dense_jacobian(numpy_grid, *blocks_ref, shift)
        rhs = rng.standard_normal(len(y))
        solution = lu.solve(rhs)
        close(J @ solution, rhs, rtol=ROUNDING, scale=np.abs(J).max() * np.abs(solution).max())
        if lu.newton_step is not None:  # Newton's step for its own R, solved in the same call
            close(J @ lu.newton_step, -R_ref, rtol=ROUNDING,
                  scale=np.abs(J).max() * np.abs(lu.newton_step).max())

    expected = slow.k_derivative_at_rest(*numpy_grid.points(y), k).ravel()
    at_rest = native_grid.k_derivative_at_rest(fast, y, k)
    if at_rest is not None:
        used += 1
        close(at_rest, expected, rtol=ROUNDING, scale=scale / k)
    close(fused.k_derivative(y, k, at_rest=True), expected, rtol=ROUNDING, scale=scale / k)
    if isinstance(fast, Riemannian) and not problem.obstacles:
        assert used == 3, "the generated metric's C terms have every fused call"


def test_the_contract_catches_a_wrong_term(loaded):
    """A Riemannian whose geodesic force is 1 % off fails the Euler-Lagrange check."""
    problem, lag = lagrangian_of(loaded, "two_link_vertical-numpy")

    class Skewed(Riemannian):
        def split(self, x, p, k):
            M, b = super().split(x, p, k)
            return M, 1.01 * b

    with pytest.raises(AssertionError):
        test_residual_is_the_euler_lagrange_equation((problem, Skewed(lag.model)))
