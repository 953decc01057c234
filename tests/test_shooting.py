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
