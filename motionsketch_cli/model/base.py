"""The Model: everything the numeric stages see of a robot (numpy only).

The flow, the steady solve, the controls, the landing, Chow's check, the error table and
the checks along a curve see a problem's geometry only through this base class, so that a
new backend is a new subclass, not an edit of the stages.  The symbolic backend's
:class:`backends.symbolic.generated.GeneratedModel` (numpy code generated from sympy) and
the Pinocchio backend's robot models are its implementations; none subclasses another.

Rules for an implementation (checked for every implementation by
``tests/contract/test_model.py``, the contract test):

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
* Metric: ``metric(x, k, order)`` is the jet of G at penalty ``k``, an argument
  (no object holds k).  G must be symmetric positive definite where the frame
  has full rank; its jet must be consistent with its values (finite
  differences, tested).  ``has_barrier`` says whether G carries an obstacle
  barrier factor (G_b = beta G).
* q(x): the holonomic constraints, shape (..., n_holonomic); brackets(x): the
  fields and their Lie brackets as columns (eq. 2) with ``bracket_depths`` (with drift:
  f0 first among the generators, the accessibility algebra).
* Drift (issue 12): ``drift(x, order)`` is the jet of f0 of xdot = f0 + F_d u over its
  active states (the default: f0 = 0 and no active states); ``has_drift`` says whether
  there is one.  With drift the frame's fields are the actuated F_d and F_c spans the
  directions beside them (not necessarily orthogonal: the mechanical form's), and the
  metric is the energy form's.

Optional capabilities are declared here with their defaults, never probed for:

* ``covectors_along(x)`` (default None): where F_c is the gradient of the holonomic
  constraints alone (its second derivatives then symmetric in their three state indices),
  for points x (M, n) it may give ((F_c, dF_c, along), active) with ``along(V)`` =
  sum_s V[:, l, s] ddF_c[:, s] for directions V (M, L, r): the projector form's Newton
  matrix needs ddF_c only along two directions (:func:`projector.geodesic_terms`).
* ``barrier(x)`` (default None): with ``has_barrier``, beta's jet (beta, dbeta, ddbeta)
  over all n states, so that the projector form's Lagrangian can apply the factor to its
  terms instead of to G's jet (:func:`lagrangian.barrier_terms`).
* ``barrier_value(x)`` (default None): beta alone, where the model has it cheaper than the
  jet (a robot's distance form in C): the metric's value (``metric(x, k, 0)``, the
  descent's line search, :mod:`solvers.descent`) takes it.
* ``self_clearance(x)`` (default None): a robot's self-collision, for points x (..., n)
  (least clearance over the pairs of its parts kept apart (...), the worst pair's label
  (...) as text); the error table adds it to the obstacles' clearance.
* ``body_clearance(x)`` (default None): the least clearance over the obstacles and the
  self-collision pairs at points x (B, n), shape (B,), in native code: the error table finds
  the worst point of a dense path with it and measures and names it by the obstacles' own
  distances there (the same number as without it).
* ``body_worst(x)`` (default None): ``body_clearance``'s values and what each is the
  distance of ((the obstacle's index, the frame), a self pair's index, or None): the error
  table names the worst point's nearest pair by it and measures it by that obstacle's own
  distance (or the pairs') alone.
* ``exact_clearance(x)`` (default None): the least clearance along a path x (N, n) from
  the shapes that the barrier knows only by a cover (a robot's world meshes: the obstacles
  whose ``covers`` is set), measured against the shapes themselves, and its pair as text;
  the error table takes it in their covers' stead (``body_worst`` leaves the covers out).
* ``skeleton(x)`` (default None): a robot's joints along a curve x (N, n): (their names,
  each one's parent's index among them (-1: the world's origin), their world positions
  (N, J, 3)), for the result file's ``skeleton/`` and the viewer.
* ``body_spheres(x)`` (default None): a robot's collision spheres in use, at points x
  (N, n): (their world centres (N, B, 3), their radii (B,)), for the result file's ``body/``.
* ``state_limits`` (default None): (lower, upper) of the states (a robot's joint limits),
  checked along the paths.
* ``enforced_limits`` (default None): the limits the plan must keep (a robot's joint limits
  where ``robot.limits`` enforces them): the barrier in the metric holds them, and the
  descent (:mod:`solvers.descent`) keeps its points within them, also where an end sits on
  one and the barrier has no room.
* ``control_limits`` (default None): (lower, upper) of the controls u (p,) (a robot's torque
  limits, :mod:`backends.pinocchio.efforts`; infinite where one is unbounded), checked on
  the delivered controls (:func:`controls.table.control_excess`).
* ``enforced_control_limits`` (default None): the same where the plan must keep them: the
  model's :meth:`action_residuals` then hold the descent's controls within them.
* ``effort_weights`` (default None): weights w (p,) of the effort int sum_i w_i u_i^2 dt
  that the plan minimises (a robot's ``robot.effort_weights``), reported beside int |u|^2 dt.
* :meth:`limits_weighted` (default: the model itself): the model whose action's penalty on
  the controls' excess over ``enforced_control_limits`` weighs ``factor`` times its own (the
  descent's continuation, :data:`solvers.descended.LIMIT_STAGES`).
* ``mass(x)`` (default None): a mechanical system's mass matrix M(q) at states x (..., n),
  shape (..., n_q, n_q); the metric (G = blockdiag(k I, M W M)) cannot tell an indefinite
  M from a definite one, so :mod:`checks` holds it positive definite along the sketch and
  the plan.
* ``workspace(x)`` (default None): {frame: world positions (..., 3)} along a curve, for the
  result file's ``frames/``.
* ``guards`` and :meth:`guard_values`: the domain conditions of the model's expressions
  (``tan`` away from pi/2), checked along the sketch (:mod:`checks`).
* :meth:`native_replay` (default None): the fields' system's velocity and replay in
  compiled code.
* :meth:`forward` (default None): a system with drift's velocity xdot = f0 + F_d u, and its
  Jacobians, in one evaluation a point (a robot's articulated-body algorithm), where
  :class:`systems.Affine` would assemble them from the drift and the frame.
* :meth:`action_residuals` (default None): the Lagrangian of a system with drift as a sum of
  squares, L(x, p) = |r(x, p)|^2, with r's exact Jacobians and the curvature sum_a r_a d2 r_a
  (a robot's inverse dynamics): the descent's action (:mod:`solvers.residual_action`).
* :meth:`native_terms` and :meth:`native_projector` (default None): the geodesic terms and
  the projected system in compiled C (:mod:`native.terms`).
* :meth:`prepare_native` (default: nothing): start building the compiled code a solve will
  ask for, in the background, as the solve begins.
* :meth:`result_attributes` (default {}): what the result file's root attributes add.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from motionsketch_cli.model import connection
from motionsketch_cli.model.residuals import energy_residuals


class Model(ABC):
    """A robot's geometry, as the numeric stages see it (see the module docstring).

    Implementations set the attributes below (a frozen dataclass's fields, typically) and
    implement the abstract methods; everything else has a declared default.
    """

    #: The highest order of the frame's and the metric's jets that is exact.
    max_order: ClassVar[int] = 2

    state_names: tuple[str, ...]
    field_names: tuple[str, ...]
    #: States, inadmissible covectors (columns of F_c), admissible fields (columns of F_f).
    n: int
    m: int
    p: int
    n_holonomic: int
    #: The metric's form: seed (G = F D F^T, eq. 8), energy (G = F^-T D F^-1), projector.
    form: str
    bracket_depths: tuple[int, ...] = ()
    lie_depth: int = 0
    has_barrier: bool = False
    has_drift: bool = False
    #: Whether F_f came from the problem file (errors about the geometry then point there).
    fields_given: bool = False
    #: How long the model took to build, and whether its code came from the compile cache.
    compile_time_s: float = 0.0
    cached: bool = False

    # ---- optional capabilities (see the module docstring) ----------------------------
    covectors_along: Callable[[np.ndarray], tuple] | None = None
    barrier: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
    barrier_value: Callable[[np.ndarray], np.ndarray] | None = None
    self_clearance: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    body_clearance: Callable[[np.ndarray], np.ndarray] | None = None
    body_worst: Callable[[np.ndarray], tuple[np.ndarray, list]] | None = None
    body_spheres: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    exact_clearance: Callable[[np.ndarray], tuple[float, str]] | None = None
    skeleton: Callable[[np.ndarray], tuple[tuple[str, ...], np.ndarray, np.ndarray]] | None = None
    state_limits: tuple[np.ndarray, np.ndarray] | None = None
    enforced_limits: tuple[np.ndarray, np.ndarray] | None = None
    control_limits: tuple[np.ndarray, np.ndarray] | None = None
    enforced_control_limits: tuple[np.ndarray, np.ndarray] | None = None
    effort_weights: np.ndarray | None = None
    workspace: Callable[[np.ndarray], dict[str, np.ndarray]] | None = None
    mass: Callable[[np.ndarray], np.ndarray] | None = None
    #: (field path, kind, what) of every domain guard (:func:`spec.expressions.guards`).
    guards: tuple[tuple[str, str, str], ...] = ()

    # ---- the contract ------------------------------------------------------------------
    @abstractmethod
    def frame(self, x: np.ndarray, order: int = 0) -> tuple[np.ndarray, ...]:
        """The jet of F = [F_c F_f], shape (..., n, m + p), derivative axes over all n."""

    @abstractmethod
    def covectors(self, x: np.ndarray, order: int = 0
                  ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """((F_c, dF_c, ddF_c)[:order + 1], active): the covectors' jet over the states they
        depend on (the projector form's metric and Lagrangian are made of it)."""

    @abstractmethod
    def metric(self, x: np.ndarray, k: float, order: int = 0
               ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """((G, dG, ddG)[:order + 1], active): the metric's jet at penalty ``k``."""

    @abstractmethod
    def q(self, x: np.ndarray) -> np.ndarray:
        """The holonomic constraints, shape (..., n_holonomic)."""

    @abstractmethod
    def brackets(self, x: np.ndarray) -> np.ndarray:
        """The fields and their Lie brackets as columns, shape (..., n, nb) (eq. 2)."""

    def drift(self, x: np.ndarray, order: int = 0
              ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """((f0, df0, ddf0)[:order + 1], active): the drift's jet over the states it depends
        on (``df0[..., a, i] = d f0_i / d x_active[a]``); the default, f0 = 0."""
        x = np.asarray(x, dtype=float)
        zero = (np.zeros(x.shape), np.zeros(x.shape[:-1] + (0, self.n)),
                np.zeros(x.shape[:-1] + (0, 0, self.n)))
        return zero[: order + 1], np.zeros(0, dtype=np.intp)

    def guard_values(self, x: np.ndarray) -> np.ndarray:
        """The guards' expressions at x, shape (..., len(guards)) (none by default)."""
        return np.zeros(np.shape(x)[:-1] + (0,))

    def native_terms(self) -> Any:
        """The metric's geodesic terms in compiled C (:class:`native.terms.NativeTerms`), or
        None (the default: the numpy path)."""
        return None

    def native_projector(self) -> Any:
        """The projector form's terms and projected system in compiled C
        (:class:`native.terms.NativeProjector` or a backend's own), or None (the default)."""
        return None

    def prepare_native(self) -> None:
        """Start building, in the background, the compiled code that :meth:`native_terms`,
        :meth:`native_projector` and :meth:`native_replay` will return (the default:
        nothing; they build it when asked)."""
        return None

    def native_replay(self) -> Any:
        """The velocity xdot = f0 + B u of the system on the model's fields and the replay of
        its controls in compiled code (:class:`native.replay.NativeReplay`, a robot's on
        Pinocchio's ``aba``: at a point, and RK4 at levels of substeps), or None (the default:
        the numpy path)."""
        return None

    def forward(self, x: np.ndarray, u: np.ndarray, order: int = 0
                ) -> tuple[np.ndarray, ...] | None:
        """xdot = f0(x) + F_d(x) u at states x (..., n) and controls u (..., p) in one
        evaluation a point: (xdot,), with ``order`` 1 (xdot, d xdot/dx (..., n, n),
        d xdot/du (..., n, p)); or None (the default: :class:`systems.Affine` assembles them
        from :meth:`drift` and :meth:`frame`)."""
        return None

    def action_residuals(self, x: np.ndarray, p: np.ndarray, k: float, horizon: float,
                         order: int = 0) -> tuple[np.ndarray, ...] | None:
        """The residuals r (..., R) of L(x, p) = |r|^2 (the affine GHF's Lagrangian on t in
        [0, 1] for the horizon T, :class:`lagrangian.Drifted`) at states x (..., n) and
        velocities p (..., n): (r,), with ``order`` 1 (r, r_x, r_p) (each (..., R, n)), with
        2 also the curvature C = sum_a r_a d2 r_a as (C_xx, C_xp) (each (..., n, n); r affine
        in p: no C_pp); or None where the model has no such form.  The default: an
        energy-form model with drift's (:func:`model.residuals.energy_residuals`)."""
        if not (self.has_drift and self.form == "energy"):
            return None
        return energy_residuals(self, x, p, k, horizon, order)

    def limits_weighted(self, factor: float) -> Model:
        """The model with its action's penalty on the controls' excess over their enforced
        limits weighted ``factor`` times its own; the default, a model without that penalty:
        itself."""
        return self

    def result_attributes(self) -> dict[str, str]:
        """Root attributes the result file adds for this model (a robot's name, its URDF)."""
        return {}

    # ---- conveniences, from the contract -----------------------------------------------
    def F(self, x: np.ndarray) -> np.ndarray:
        """F = [F_c F_f], shape (..., n, m + p) (eq. 7)."""
        return self.frame(x)[0]

    def Fc(self, x: np.ndarray) -> np.ndarray:
        """Inadmissible covectors as columns, shape (..., n, m)."""
        return self.F(x)[..., : self.m]

    def Ff(self, x: np.ndarray) -> np.ndarray:
        """Admissible fields as columns, shape (..., n, p)."""
        return self.F(x)[..., self.m :]

    def G(self, x: np.ndarray, k: float) -> np.ndarray:
        """The metric G at penalty ``k``, shape (..., n, n)."""
        return self.metric(x, k)[0][0]

    def full_metric(self, x: np.ndarray, k: float, order: int = 0) -> tuple[np.ndarray, ...]:
        """(G,), (G, dG) or (G, dG, ddG) with derivative axes over all n states (zeros where
        G does not depend on a state); :meth:`metric` leaves those out."""
        jet, active = self.metric(x, k, order)
        if len(active) == self.n:
            return jet
        n, batch = self.n, np.shape(x)[:-1]
        out = [jet[0]]
        if order >= 1:
            dG = np.zeros(batch + (n, n, n))
            dG[..., active, :, :] = jet[1]
            out.append(dG)
        if order >= 2:
            ddG = np.zeros(batch + (n, n, n, n))
            ddG[..., active[:, None], active[None, :], :, :] = jet[2]
            out.append(ddG)
        return tuple(out)

    def acceleration(self, x: np.ndarray, p: np.ndarray, k: float) -> np.ndarray:
        """Gamma(x)(p, p), the Christoffel term of eq. (9), shape (..., n)."""
        G, dG = self.full_metric(x, k, order=1)
        return connection.acceleration(G, dG, p)

    def christoffel(self, x: np.ndarray, k: float) -> np.ndarray:
        """Gamma^i_jk(x) (eq. 10), shape (..., n, n, n), by polarisation of Gamma(p, p)."""
        G, dG = self.full_metric(x, k, order=1)
        return connection.christoffel(G, dG)


def second_by_differences(first: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                          x: np.ndarray, active: np.ndarray, eps: float = 1e-6,
                          central: bool = True) -> np.ndarray:
    """The second derivatives of a quantity from differences of its exact first derivatives,
    symmetrised: central, ``dd[..., a, b] = (d(x + eps e_b) - d(x - eps e_b))[..., a] /
    (2 eps)`` (error O(eps^2) relative), or one-sided (``central`` False: ``(d(x + eps e_b)
    - d(x)) / eps``, error O(eps), half the evaluations).  ``first(x)`` returns (value, d)
    with d's derivative axes over ``active``.

    The fallback for a backend whose second derivatives are not exact (the Model
    protocol's ``max_order`` is 1).
    """
    if len(active) == 0:  # a constant quantity: no second derivatives to fill
        d = first(x)[1]
        return np.zeros(d.shape[: x.ndim - 1] + (0,) + d.shape[x.ndim - 1:])
    at = None if central else first(x)[1]
    columns = []
    for b in active:
        step = np.zeros(x.shape[-1])
        step[b] = eps
        if central:
            columns.append((first(x + step)[1] - first(x - step)[1]) / (2 * eps))
        else:
            columns.append((first(x + step)[1] - at) / eps)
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
