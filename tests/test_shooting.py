"""The landing's least-change step by multiple shooting (:mod:`controls.shooting`): the same
step as the condensed one (the Gramian of the transitions, written here densely from its
definition), its states on the linearised recursion, ending on the goal."""

from __future__ import annotations

import numpy as np
import pytest

from motionsketch_cli.controls.landing import _gram, _local_cubic
from motionsketch_cli.controls.shooting import least_change_step


@pytest.mark.parametrize("seed", [0, 1])
def test_the_shooting_step_is_the_least_change_that_lands(seed):
    rng = np.random.default_rng(seed)
    N, n, p = 12, 3, 2
    A = np.eye(n) + 0.3 * rng.normal(size=(N - 1, n, n))
    B0, Bm, B1 = (rng.normal(size=(N - 1, n, p)) for _ in range(3))
    c, miss = 0.1 * rng.normal(size=(N - 1, n)), rng.normal(size=n)
    S, Q = _local_cubic(N), _gram(N).toarray()
    du, dx = least_change_step(A, B0, Bm, B1, S, _gram(N), c, miss)
    # the recursion dx_(j+1) = A_j dx_j + B du - c_j from dx_0 = 0, by a loop
    mid = S @ du
    state, path = np.zeros(n), []
    for j in range(N - 1):
        state = A[j] @ state + B0[j] @ du[j] + Bm[j] @ mid[j] + B1[j] @ du[j + 1] - c[j]
        path.append(state)
    assert np.allclose(dx, np.array(path), atol=1e-10)
    assert np.allclose(dx[-1], -miss, atol=1e-10)
    # the condensed step: the end's linear map J du + d of du (its columns by unit changes),
    # and du = Q^-1 J^T (J Q^-1 J^T)^-1 (-miss - d) with Q kron I_p
    def end(change):
        mid = S @ change
        state = np.zeros(n)
        for j in range(N - 1):
            state = A[j] @ state + B0[j] @ change[j] + Bm[j] @ mid[j] + B1[j] @ change[j + 1]
        return state

    d = path[-1] - end(du)  # the defects' part of the end alone
    J = np.stack([end(e.reshape(N, p)) for e in np.eye(N * p)], axis=1)
    H = np.kron(Q, np.eye(p))
    W = J @ np.linalg.solve(H, J.T)
    expected = np.linalg.solve(H, J.T @ np.linalg.solve(W, -miss - d))
    assert np.allclose(du.ravel(), expected, atol=1e-9 * (1 + np.abs(expected).max()))


def test_the_saddles_pattern_is_built_once_a_grid():
    """A landing's steps share one sparsity pattern (:func:`shooting._pattern`): the step
    on it is the step on a pattern built afresh, and another grid gets its own."""
    from motionsketch_cli.controls import shooting

    rng = np.random.default_rng(2)

    def step(N, n=3, p=2):
        A = np.eye(n) + 0.3 * rng.normal(size=(N - 1, n, n))
        B0, Bm, B1 = (rng.normal(size=(N - 1, n, p)) for _ in range(3))
        args = (A, B0, Bm, B1, _local_cubic(N), _gram(N), 0.1 * rng.normal(size=(N - 1, n)),
                rng.normal(size=n))
        return args, least_change_step(*args)

    step(12)
    first = shooting._LAST[0]
    args, (du, dx) = step(12)
    assert shooting._LAST[0] is first  # the same grid: the same pattern
    shooting._LAST.clear()
    fresh = least_change_step(*args)
    assert shooting._LAST[0] is not first
    assert np.array_equal(du, fresh[0]) and np.array_equal(dx, fresh[1])
    step(15)
    assert shooting._LAST[0].shape == (15, 3, 2)
    assert shooting._LAST[0].size == 15 * 2 + 2 * 14 * 3 + 3  # u, x and lam, mu


class Upright:
    """A cart-less inverted pendulum, xdot = (v, T^2 (sin q + u)) over a horizon T = 3:
    unstable (its Gramian ill-conditioned), nonlinear, one control."""

    names, n, p, state_free, projected, native_replay = ("u",), 2, 1, False, False, None
    T2 = 9.0

    def velocity(self, x, u):
        return np.stack([3.0 * x[..., 1], 3.0 * (np.sin(x[..., 0]) + u[..., 0])], axis=-1)

    def linearised(self, x, u):
        f = self.velocity(x, u)
        f_x = np.zeros(x.shape[:-1] + (2, 2))
        f_x[..., 0, 1], f_x[..., 1, 0] = 3.0, 3.0 * np.cos(x[..., 0])
        f_u = np.zeros(x.shape[:-1] + (2, 1))
        f_u[..., 1, 0] = 3.0
        return f, f_x, f_u


def test_a_landing_by_shooting_keeps_its_jacobians_while_they_contract(monkeypatch):
    """The chord's steps (:data:`controls.landing.CHORD`): a landing by multiple shooting
    takes the steps' Jacobians afresh only where the kept ones stop dividing the residual by
    20, and goes on to rounding; a landing as good as Newton's, in fewer Jacobians."""
    from motionsketch_cli.controls import landing

    N = 400
    t = np.linspace(0.0, 1.0, N)
    start, goal = np.array([0.3, 0.0]), np.array([-0.2, 0.0])
    # a plan that meets the ends but is no path of the system: defects of order 1e-2
    x = start + (goal - start) * (3 * t**2 - 2 * t**3)[:, None]
    x[:, 1] = np.gradient(x[:, 0], t) / 3.0
    u = (np.gradient(x[:, 1], t) / 3.0 - np.sin(x[:, 0]))[:, None] + 10.0  # far off
    calls = []
    counted = landing.rk4_steps
    monkeypatch.setattr(landing, "rk4_steps", lambda *a: calls.append(1) or counted(*a))

    def land(chord):
        calls.clear()
        monkeypatch.setattr(landing, "CHORD", chord)
        out = landing.correct_controls(Upright(), t, u, start=start, goal=goal, v=x,
                                       extrapolate=True, shooting=True, max_steps=12)
        return out, len(calls)

    chord, jacobians = land(landing.CHORD)
    newton, every = land(0.0)  # every step's Jacobians afresh
    for out in (chord, newton):
        assert out.converged and out.misses[out.iterations] < 1e-13
        assert np.abs(out.x[-1] - goal).max() < 1e-12
    # Newton's one a step to the tolerance; the chord's fewer, but taken afresh once where
    # the first ones stopped contracting (2.3e-3 -> 3.6e-4 on these numbers)
    assert 2 <= jacobians < every and jacobians < chord.iterations
    # as small a change of the controls as Newton's (each step is the least change from its
    # iterate, and the iterates differ: the landings are two of the many that land)
    change = [float(np.linalg.norm(out.u - u)) for out in (chord, newton)]
    assert change[0] < 1.01 * change[1]
