"""The Model protocol: everything the numeric stages see of a robot (numpy only).

The flow, the steady solve, the controls, the landing, Chow's check, the
error table and the checks along a curve see a problem's geometry only through
this protocol, so that a new backend (a URDF robot through Pinocchio) is a new
class, not an edit of the stages.  :class:`compiled.CompiledProblem` (numpy
code generated from sympy) is one implementation.

Rules for an implementation (checked for every implementation by
``tests/test_model.py``, the contract test):

* Batches: every method takes ``x`` of shape (..., n) and returns arrays with
  the same leading axes.
* Jets: ``order`` 0, 1, 2 returns (value,), (value, d), (value, d, dd) with the
  derivative axes first after the batch axes: ``d[..., a, i, j] = d value_ij /
  d x_{active[a]}``.  ``active`` lists the states the quantity depends on (all
  others are structural zeros and are left out).  Orders up to
  :attr:`max_order` are exact; :func:`second_by_differences` is the one
  documented fallback for a backend with exact first derivatives only.
* Frame: ``frame`` is F = [F_c F_f] (eq. 7): the m inadmissible covectors
  (gradients of the holonomic constraints first, then the non-holonomic
  covectors) and the p admissible fields (none where the metric needs no basis,
  the projector form).
* Covectors: ``covectors(x, order)`` is the jet of F_c alone, over its active states.
  Optional: where F_c is the gradient of the holonomic constraints alone (its second
  derivatives then symmetric in their three state indices), ``covectors_along(x)`` for
  points x (M, n) may give ((F_c, dF_c, along), active) with ``along(V)`` = sum_s V[:, l, s]
  ddF_c[:, s] for directions V (M, L, r): the projector form's Newton matrix needs ddF_c
  only along two directions (:func:`projector.geodesic_terms`; the robots' kinematics).
* Metric: ``metric(x, k, order)`` is the jet of G at penalty ``k``, an argument
  (no object holds k).  G must be symmetric positive definite where the frame
  has full rank; its jet must be consistent with its values (finite
  differences, tested).  ``has_barrier`` says whether G carries an obstacle
  barrier factor (G_b = beta G).  Optional: with it, ``barrier(x)`` gives beta's jet
  (beta, dbeta, ddbeta) over all n states, so that the projector form's Lagrangian can
  apply the factor to its terms instead of to G's jet (:func:`lagrangian.barrier_terms`).
* q(x): the holonomic constraints, shape (..., n_holonomic); brackets(x): the
  fields and their Lie brackets as columns (eq. 2) with ``bracket_depths`` (with drift:
  f0 first among the generators, the accessibility algebra).
* Drift (issue 12): ``drift(x, order)`` is the jet of f0 of xdot = f0 + F_d u over its
  active states (f0 = 0 and no active states for a driftless model); ``has_drift`` says
  whether there is one and ``horizon`` is the final time T.  With drift the frame's
  fields are the actuated F_d and F_c spans the directions beside them (not necessarily
  orthogonal: the mechanical form's), and the metric is the energy form's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Model(Protocol):
    """A robot's geometry, as the numeric stages see it (see the module docstring)."""

    state_names: tuple[str, ...]
    field_names: tuple[str, ...]
    n: int
    m: int
    p: int
    n_holonomic: int
    form: str
    max_order: int
    bracket_depths: tuple[int, ...]
    lie_depth: int
    has_barrier: bool
    has_drift: bool
    horizon: float

    def frame(self, x: np.ndarray, order: int = 0) -> tuple[np.ndarray, ...]:
        """The jet of F = [F_c F_f], shape (..., n, m + p), derivative axes over all n."""
        ...

    def covectors(self, x: np.ndarray, order: int = 0
                  ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """((F_c, dF_c, ddF_c)[:order + 1], active): the covectors' jet over the states they
        depend on (the projector form's metric and Lagrangian are made of it)."""
        ...

    def metric(self, x: np.ndarray, k: float, order: int = 0
               ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """((G, dG, ddG)[:order + 1], active): the metric's jet at penalty ``k``."""
        ...

    def drift(self, x: np.ndarray, order: int = 0
              ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """((f0, df0, ddf0)[:order + 1], active): the drift's jet (zeros without drift)."""
        ...

    def q(self, x: np.ndarray) -> np.ndarray:
        """The holonomic constraints, shape (..., n_holonomic)."""
        ...

    def brackets(self, x: np.ndarray) -> np.ndarray:
        """The fields and their Lie brackets as columns, shape (..., n, nb) (eq. 2)."""
        ...


def second_by_differences(first: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                          x: np.ndarray, active: np.ndarray, eps: float = 1e-6
                          ) -> np.ndarray:
    """The second derivatives of a quantity from central differences of its exact first
    derivatives: ``dd[..., a, b] = (d(x + eps e_b) - d(x - eps e_b))[..., a] / (2 eps)``,
    symmetrised.  ``first(x)`` returns (value, d) with d's derivative axes over ``active``.

    The fallback for a backend whose second derivatives are not exact (the Model
    protocol's ``max_order`` is 1); its error is O(eps^2) relative.
    """
    if len(active) == 0:  # a constant quantity: no second derivatives to fill
        d = first(x)[1]
        return np.zeros(d.shape[: x.ndim - 1] + (0,) + d.shape[x.ndim - 1:])
    columns = []
    for b in active:
        step = np.zeros(x.shape[-1])
        step[b] = eps
        columns.append((first(x + step)[1] - first(x - step)[1]) / (2 * eps))
    dd = np.stack(columns, axis=x.ndim)  # (..., a, b, ...)
    return 0.5 * (dd + np.swapaxes(dd, x.ndim - 1, x.ndim))


def active_index(active: np.ndarray) -> tuple[slice | np.ndarray, slice | np.ndarray]:
    """(columns, rows) indexing a jet's ``active`` states in the last two axes of an (..., n,
    n) array: slices where the states are contiguous (a slice indexes several times faster
    than a list of integers), else the array and the same as a column."""
    act = np.asarray(active)
    if len(act) and int(act[-1]) - int(act[0]) == len(act) - 1:
        s = slice(int(act[0]), int(act[-1]) + 1)
        return s, s
    return act, act[:, None]
