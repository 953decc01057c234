"""A robot's dynamics through Pinocchio as a :class:`model.base.Model` with drift (issue 12).

``robot: {model: double_pendulum, dynamics: true}``: the state is (q, v), the joints and
their velocities (named ``<joint>_dot``); the system is

    xdot = f0(x) + F_d(x) u,   f0 = (v, aba(q, v, 0)) = (v, -M^-1 (C v + g)),
    F_d = (0, M^-1 B),

with M from ``crba`` and the forward dynamics from ``aba``, and the frame and metric of
the mechanical form (:mod:`model.mechanical`): F_c = [(I, 0), (0, M^-1 B_perp)], G =
blockdiag(k I, M W M), so that the action is k |qdot - v|^2 + tau^T W tau.  Where the jets
come from:

* f0's first derivatives: ``computeABADerivatives`` (exact), its value the acceleration that
  pass computes;
* M's first derivatives: dM/dq_a = C(q, e_a) + C(q, e_a)^T from ``computeCoriolisMatrix``
  (Christoffel's C, for which Mdot = C + C^T: exact); so dG and d(M^-1) = -M^-1 dM M^-1 are
  exact;
* every second derivative by :func:`model.base.second_by_differences` of the exact first ones,
  one-sided (:data:`SECOND`; the documented fallback: Pinocchio gives no second derivatives
  of the dynamics), so ``max_order`` is 1.

The brackets of the accessibility check are formed numerically from these jets, to depth 1
([f0, g_i] and [g_i, g_j]): enough for a fully actuated arm; an underactuated one needs more
(not implemented: ``lie_depth`` is 1, and ``check`` says so when the rank falls short).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from motionsketch_cli.backends.pinocchio.abareplay import ABAReplay, NativeABA, aba_source
from motionsketch_cli.backends.pinocchio.efforts import LIMIT_WEIGHT, beyond
from motionsketch_cli.backends.pinocchio.spec import JointsOf, RobotSpec
from motionsketch_cli.model.base import Model, second_by_differences
from motionsketch_cli.model.mechanical import input_weights
from motionsketch_cli.native.lib import build_in_background

#: Batches of points whose mass jets or accelerations :class:`DynamicsModel` remembers: a
#: linearisation's second derivatives by differences ask for nv + 1 of the first and 2 nv + 1
#: of the second (:data:`SECOND`).
MEMO = 64
#: The second derivatives by one-sided differences of the exact first ones, at a step of
#: 1e-7 (their error ~1e-7 relative, from the step; rounding's ~1e-9): they enter only the
#: Newton and warm-up matrices, never the residual whose zero is the plan, and half the
#: evaluations of central ones (2 nv + 1 of the mass jets and 4 nv + 1 of the accelerations
#: become nv + 1 and 2 nv + 1).
SECOND = {"eps": 1e-7, "central": False}


def _inverse(M: np.ndarray) -> np.ndarray:
    """M^-1 point by point, NaN where M is singular (numpy's batched inverse raises for the
    whole batch): the stages then see a non-finite frame, which they report as a lost rank,
    and :func:`checks.verify_mass` names the URDF."""
    try:
        return np.linalg.inv(M)
    except np.linalg.LinAlgError:
        out = np.full(M.shape, np.nan)
        flat, into = M.reshape(-1, *M.shape[-2:]), out.reshape(-1, *M.shape[-2:])
        for i, Mi in enumerate(flat):  # only after a singular point was met
            try:
                into[i] = np.linalg.inv(Mi)
            except np.linalg.LinAlgError:
                pass
        return out


@dataclass(frozen=True)
class DynamicsModel(Model):
    """A Pinocchio robot with its dynamics (see the module docstring)."""

    max_order: ClassVar[int] = 1

    state_names: tuple[str, ...]
    field_names: tuple[str, ...]
    n: int
    m: int
    p: int
    n_holonomic: int = 0
    form: str = "energy"
    has_drift: bool = True
    bracket_labels: tuple[str, ...] = ()
    bracket_depths: tuple[int, ...] = ()
    lie_depth: int = 1
    fields_given: bool = True
    compile_time_s: float = 0.0
    kinematics: Any = field(default=None, repr=False, compare=False)
    input_matrix: Any = field(default=None, repr=False, compare=False)  # B (nv, p)
    basis: Any = field(default=None, repr=False, compare=False)  # S = [B_perp B] (nv, nv)
    weights: Any = field(default=None, repr=False, compare=False)  # (W_k, W_1)
    robot_name: str = ""
    robot_urdf: str | None = field(default=None, repr=False)
    #: x -> the joints' names, parents and world positions (the Model's optional capability).
    skeleton: Any = field(default=None, repr=False, compare=False)
    #: The states' limits (lower, upper): the joints' positions and, from the URDF's
    #: velocity limits (unbounded where it gives none), their velocities; checked along the
    #: paths, and kept by the descent's points where ``enforced_limits`` (issue 33).
    state_limits: Any = field(default=None, repr=False, compare=False)
    enforced_limits: Any = field(default=None, repr=False, compare=False)
    #: The controls' (the actuated joints' torques') limits (lower, upper), from
    #: :mod:`efforts`, or None; kept by the descent where ``enforced_control_limits``.
    control_limits: Any = field(default=None, repr=False, compare=False)
    enforced_control_limits: Any = field(default=None, repr=False, compare=False)
    #: The weights w_i of the effort per control (``robot.effort_weights``), or None.
    effort_weights: Any = field(default=None, repr=False, compare=False)
    #: The weight rho of the penalty on the controls' excess (:meth:`limits_weighted`).
    limit_weight: float = field(default=LIMIT_WEIGHT, compare=False)
    #: The obstacles' and the self pairs' measures at joint values: a joint-space
    #: :class:`kinematic.RobotModel` of the same robot (its barrier beta(q) scales the
    #: Lagrangian, its clearances are the model's at states), or None.
    places: Any = field(default=None, repr=False, compare=False)
    self_clearance: Any = field(default=None, repr=False, compare=False)
    body_clearance: Any = field(default=None, repr=False, compare=False)
    body_worst: Any = field(default=None, repr=False, compare=False)
    body_spheres: Any = field(default=None, repr=False, compare=False)
    exact_clearance: Any = field(default=None, repr=False, compare=False)
    #: The last evaluations of :meth:`_mass` and :meth:`_acceleration`, by their points: one
    #: linearisation asks for the metric's and the drift's jets at the same (and the same
    #: shifted) points.
    native: Any = field(default=None, repr=False, compare=False)  # NativeOptions, or None
    _memo: dict = field(default_factory=dict, repr=False, compare=False)
    _built: dict = field(default_factory=dict, repr=False, compare=False)  # the C replay

    @property
    def nv(self) -> int:
        return self.n // 2

    def mass(self, x: np.ndarray) -> np.ndarray:
        """M(q) by the composite rigid-body algorithm, shape (..., nv, nv)."""
        return self._mass(np.asarray(x, dtype=float), 0)[0]

    def _mass(self, x: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """(M, and with ``order`` dM) at the configurations of the states x
        (:meth:`kinematics.Kinematics.mass_jets`), remembered by the configurations: the
        second derivatives' shifts in the velocities meet the same ones again."""
        return self._remembered("mass", x[..., : self.nv], order,
                                self.kinematics.mass_jets)

    def _acceleration(self, x: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """(aba(q, v, 0), and with ``order`` its derivatives in q and v) at the states x
        (:meth:`kinematics.Kinematics.forward` without torques), remembered by the points."""
        return self._remembered("acceleration", x, order, lambda y, o: (
            self.kinematics.forward(y, np.zeros(y.shape[:-1] + (self.nv,)), o)[:3]))

    def _remembered(self, what: str, y: np.ndarray, order: int, evaluate: Any
                    ) -> tuple[np.ndarray, ...]:
        """``evaluate(y, order)`` (``what`` it evaluates), or its value the last MEMO
        evaluations left (a higher order's serves a lower one)."""
        key = (what, y.shape, y.tobytes())
        hit = self._memo.get(key)
        if hit is not None and hit[0] >= order:
            return hit[1]
        out = evaluate(y, order)
        if len(self._memo) >= MEMO:
            self._memo.pop(next(iter(self._memo)))
        self._memo[key] = (order, out)
        return out

    # ---- the Model protocol ----------------------------------------------------------------
    def frame(self, x: np.ndarray, order: int = 0) -> tuple[np.ndarray, ...]:
        """F = [F_c F_d] (mechanical form), derivative axes over all 2 nv states."""
        x = np.asarray(x, dtype=float)
        if order == 2:
            F, dF = self.frame(x, 1)
            return F, dF, second_by_differences(lambda y: self.frame(y, 1), x,
                                                np.arange(self.n), **SECOND)
        nv, n = self.nv, self.n
        mass = self._mass(x, order)
        Minv = _inverse(mass[0])
        S = self.basis
        F = np.zeros(x.shape[:-1] + (n, n))
        F[..., :nv, :nv] = np.eye(nv)
        F[..., nv:, nv:] = Minv @ S
        if not order:
            return (F,)
        dMinv = -np.einsum("...ij,...ajk,...kl->...ail", Minv, mass[1], Minv)
        dF = np.zeros(x.shape[:-1] + (n, n, n))
        dF[..., :nv, nv:, nv:] = dMinv @ S
        return F, dF

    def covectors(self, x: np.ndarray, order: int = 0
                  ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        return tuple(J[..., : self.m] for J in self.frame(x, order)), np.arange(self.n)

    def metric(self, x: np.ndarray, k: float, order: int = 0
               ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """G = blockdiag(k I, M W M), W = k W_k + W_1; it depends on q alone."""
        x = np.asarray(x, dtype=float)
        nv, n = self.nv, self.n
        active = np.arange(nv)
        if order == 2:
            (G, dG), _ = self.metric(x, k, 1)
            ddG = second_by_differences(lambda y: self.metric(y, k, 1)[0], x, active,
                                        **SECOND)
            return (G, dG, ddG), active
        mass = self._mass(x, order)
        W = k * self.weights[0] + self.weights[1]
        M = mass[0]
        G = np.zeros(x.shape[:-1] + (n, n))
        G[..., :nv, :nv] = k * np.eye(nv)
        G[..., nv:, nv:] = M @ W @ M
        beta = self._beta(x, order)
        if not order:
            return (G if beta is None else beta[0][..., None, None] * G,), active
        dM = mass[1]
        MW = np.einsum("...ij,jk->...ik", M, W)[..., None, :, :]
        dG = np.zeros(x.shape[:-1] + (nv, n, n))
        dG[..., nv:, nv:] = dM @ (W @ M[..., None, :, :]) + MW @ dM
        if beta is not None:  # G_b = beta G (the obstacles' barrier)
            b, db = beta[0][..., None, None], beta[1][..., :, None, None]
            dG = db * G[..., None, :, :] + b[..., None] * dG
            G = b * G
        return (G, dG), active

    def _beta(self, x: np.ndarray, order: int) -> tuple[np.ndarray, ...] | None:
        """The barrier at the joint values of the states x: (beta,), or with ``order`` its
        jet (beta, dbeta, ddbeta) (derivatives over the joints); None without obstacles or
        self pairs."""
        if self.places is None or not self.places.has_barrier:
            return None
        q = np.asarray(x, dtype=float)[..., : self.nv]
        flat = q.reshape(-1, self.nv)
        jet = self.places.barrier(flat) if order else (self.places.barrier_value(flat),)
        return tuple(a.reshape(q.shape[:-1] + a.shape[1:]) for a in jet)

    def drift(self, x: np.ndarray, order: int = 0
              ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """f0 = (v, aba(q, v, 0)), derivative axes over all 2 nv states."""
        x = np.asarray(x, dtype=float)
        nv, n = self.nv, self.n
        active = np.arange(n)
        if order == 2:
            (f, df), _ = self.drift(x, 1)
            return (f, df, second_by_differences(lambda y: self.drift(y, 1)[0], x, active,
                                                 **SECOND)), active
        acc = self._acceleration(x, order)
        f = np.concatenate([x[..., nv:], acc[0]], axis=-1)
        if not order:
            return (f,), active
        df = np.zeros(x.shape[:-1] + (n, n))
        df[..., :nv, nv:] = np.swapaxes(acc[1], -1, -2)
        df[..., nv:, :nv] = np.eye(nv)
        df[..., nv:, nv:] = np.swapaxes(acc[2], -1, -2)
        return (f, df), active

    def forward(self, x: np.ndarray, u: np.ndarray, order: int = 0) -> tuple[np.ndarray, ...]:
        """xdot = (v, aba(q, v, B u)) -- f0 + F_d u in one pass a point, the articulated-body
        algorithm under the torques B u --, and with ``order`` 1 its Jacobians from
        ``computeABADerivatives``: d xdot/dx = [[0, I], [d acc/dq, d acc/dv]] and
        d xdot/du = (0, M^-1 B) (exact; :class:`systems.Affine` would assemble the same from
        :meth:`drift` and :meth:`frame`, the mass matrix's derivatives included, in 2 + nv
        calls a point)."""
        x = np.asarray(x, dtype=float)
        nv, n = self.nv, self.n
        tau = np.asarray(u, dtype=float) @ self.input_matrix.T
        batch = np.broadcast_shapes(x.shape[:-1], tau.shape[:-1])
        x = np.broadcast_to(x, batch + (n,))
        out = self.kinematics.forward(x, tau, order)
        f = np.concatenate([x[..., nv:], out[0]], axis=-1)
        if not order:
            return (f,)
        _, dq, dv, Minv = out
        f_x = np.zeros(batch + (n, n))
        f_x[..., :nv, nv:] = np.eye(nv)
        f_x[..., nv:, :nv] = dq
        f_x[..., nv:, nv:] = dv
        f_u = np.zeros(batch + (n, self.p))
        f_u[..., nv:, :] = Minv @ self.input_matrix
        return f, f_x, f_u

    def action_residuals(self, x: np.ndarray, p: np.ndarray, k: float, horizon: float,
                         order: int = 0) -> tuple[np.ndarray, ...]:
        """The Lagrangian as a sum of squares, L = |r|^2 (:meth:`model.base.Model.
        action_residuals`): with p = x_t = (q_t, v_t) on t in [0, 1] and the horizon T,

            L = (p - T f0)^T G (p - T f0) = k |q_t - T v|^2 + T^2 tau^T W tau,
            r = (sqrt(k) (q_t - T v), T L_W^T tau),   tau = rnea(q, v, v_t / T),

        for M (v_t / T - aba(q, v, 0)) is the torque that the acceleration v_t / T asks for,
        the inverse dynamics (W = k W_k + W_1 = L_W L_W^T).  Its first derivatives are exact
        (``computeRNEADerivatives``: d tau/dq, d tau/dv and M = d tau/da, one call a
        point); the curvature C = sum_a r_a d2 r_a by one-sided differences of them along
        the 2 nv states (:data:`SECOND`'s step; tau is affine in a: no C_pp).

        With ``enforced_control_limits`` (lower, upper), p rows follow, the controls'
        excess over limits drawn :data:`efforts.LIMIT_MARGIN` inside them, u = B^T tau (B's columns
        pick the actuated joints):

            r_lim = sqrt(rho) T max(u - c_hi, c_lo - u, 0),   rho = ``limit_weight``,

        a penalty whose square is C^1, with its Jacobians sqrt(rho) T sigma B^T (d tau) where
        a control is beyond (sigma = +-1) and its curvature through tau's (the kink's own
        second derivative, on a set of measure zero, left out)."""
        x, p = np.asarray(x, dtype=float), np.asarray(p, dtype=float)
        out = self._squares(x, p, k, float(horizon), order)
        beta = self._beta(x, order)
        return out if beta is None else scaled(out, beta, self.nv)

    def _squares(self, x: np.ndarray, p: np.ndarray, k: float, T: float, order: int
                 ) -> tuple[np.ndarray, ...]:
        """:meth:`action_residuals` without the barrier."""
        nv, n = self.nv, self.n
        root_k = math.sqrt(k)
        L = np.linalg.cholesky(k * self.weights[0] + self.weights[1])
        jets = self.kinematics.inverse(x, p[..., nv:] / T, min(order, 1))
        parts = [root_k * (p[..., :nv] - T * x[..., nv:]), T * jets[0] @ L]
        limits, B = self.enforced_control_limits, self.input_matrix
        weight = math.sqrt(self.limit_weight) * T
        if limits is not None:
            excess, sigma = beyond(jets[0] @ B, limits)
            parts.append(weight * excess)
        r = np.concatenate(parts, axis=-1)
        if not order:
            return (r,)
        tau_q, tau_v, M = jets[1:]
        batch = x.shape[:-1]
        rows = r.shape[-1]
        r_x, r_p = np.zeros(batch + (rows, n)), np.zeros(batch + (rows, n))
        r_x[..., :nv, nv:] = -T * root_k * np.eye(nv)
        r_x[..., nv:n, :nv] = T * L.T @ tau_q
        r_x[..., nv:n, nv:] = T * L.T @ tau_v
        r_p[..., :nv, :nv] = root_k * np.eye(nv)
        r_p[..., nv:n, nv:] = L.T @ M
        if limits is not None:
            picked = weight * sigma[..., :, None] * B.T  # d r_lim / d tau, (..., p, nv)
            r_x[..., n:, :nv] = picked @ tau_q
            r_x[..., n:, nv:] = picked @ tau_v
            r_p[..., n:, nv:] = picked @ M / T
        if order == 1:
            return r, r_x, r_p
        # C = mu . d2 tau with mu = sum_a r_a d r_a / d tau (T L_W r_tau, and the limits'
        # sqrt(rho) T B (sigma r_lim)): the differences of g = (tau_q^T mu, tau_v^T mu,
        # M^T mu) along each state give C_xx's column and (over T) C_xp's row
        mu = T * r[..., nv:n] @ L.T
        if limits is not None:
            mu = mu + weight * (sigma * r[..., n:]) @ B.T
        eps = SECOND["eps"] * (1.0 + np.abs(x))
        shifted = x[..., None, :] + eps[..., None] * np.eye(n)
        _, dq, dv, dM = self.kinematics.inverse(shifted, p[..., None, nv:] / T, 1)
        g = np.concatenate([np.einsum("...ia,...i->...a", D, mu) for D in (tau_q, tau_v, M)],
                           axis=-1)
        g_shifted = np.concatenate([np.einsum("...jia,...i->...ja", D, mu)
                                    for D in (dq, dv, dM)], axis=-1)
        dg = (g_shifted - g[..., None, :]) / eps[..., None]  # dg[..., j, :] along state j
        C_xx = 0.5 * (dg[..., :n] + np.swapaxes(dg[..., :n], -1, -2))
        C_xp = np.zeros(batch + (n, n))
        C_xp[..., nv:] = dg[..., n:] / T
        return r, r_x, r_p, C_xx, C_xp

    def limits_weighted(self, factor: float) -> DynamicsModel:
        """The model with ``limit_weight`` ``factor`` times :data:`efforts.LIMIT_WEIGHT`
        (the same mass and acceleration memo: they do not depend on it)."""
        return dataclasses.replace(self, limit_weight=LIMIT_WEIGHT * factor)

    def prepare_native(self) -> None:
        """The C replay's library (:func:`abareplay.aba_source`) started in the background
        where native code is allowed."""
        options = self.native
        if options is not None and options.enabled:
            build_in_background(aba_source(), options.folder)

    def native_replay(self) -> ABAReplay:
        """The followed path's velocity and RK4 replay on the articulated-body algorithm
        (:mod:`abareplay`: its loop in C where native code is allowed and the joints are
        its kinds, else on Pinocchio's ``aba``)."""
        options = self.native
        if "aba" not in self._built:
            self._built["aba"] = (NativeABA.of(self.kinematics.model, options.folder)
                                  if options is not None and options.enabled else None)
        return ABAReplay(self.kinematics.model, self.input_matrix, native=self._built["aba"])

    def q(self, x: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(x)[:-1] + (0,))

    def brackets(self, x: np.ndarray) -> np.ndarray:
        """f0, the fields g_i, and [f0, g_i], [g_i, g_j] (i < j) as columns (depth 1)."""
        F, dF = self.frame(x, 1)
        (f, df), _ = self.drift(x, 1)
        g, dg = F[..., self.m:], dF[..., self.m:]  # dg[..., a, :, i]
        Dg_f = np.einsum("...ali,...a->...li", dg, f)
        Df_g = np.einsum("...al,...ai->...li", df, g)
        columns = [f[..., None], g, Dg_f - Df_g]
        p = self.p
        for i in range(p):
            for j in range(i + 1, p):
                Dgj_gi = np.einsum("...al,...a->...l", dg[..., j], g[..., i])
                Dgi_gj = np.einsum("...al,...a->...l", dg[..., i], g[..., j])
                columns.append((Dgj_gi - Dgi_gj)[..., None])
        return np.concatenate(columns, axis=-1)

    def result_attributes(self) -> dict[str, str]:
        """The model's name (and URDF text, for a file) for the result file's attrs."""
        return {"robot_model": self.robot_name, **({"robot_urdf": self.robot_urdf}
                                                   if self.robot_urdf else {})}


def scaled(out: tuple[np.ndarray, ...], beta: tuple[np.ndarray, ...], nv: int
           ) -> tuple[np.ndarray, ...]:
    """The residuals ``out`` = (r, r_x, r_p[, C_xx, C_xp]) of L scaled to those of beta L,
    s r with s = sqrt(beta(q)) (beta's jet over the first ``nv`` states):

        (s r)_x = s r_x + r ds^T,   (s r)_p = s r_p,
        C_xx -> s^2 C_xx + s (ds g^T + g ds^T) + s |r|^2 dds,   g = r_x^T r,
        C_xp -> s^2 C_xp + s ds (r_p^T r)^T,

    with ds = dbeta / (2 s) and dds = ddbeta / (2 s) - dbeta dbeta^T / (4 s^3); ``beta`` is
    (beta,) alone for r alone."""
    r = out[0]
    s = np.sqrt(beta[0])
    if len(out) == 1:
        return (s[..., None] * r,)
    _, db, ddb = beta
    r_x, r_p = out[1], out[2]
    n = r_x.shape[-1]  # the states (r may have more rows: the torque limits')
    batch = r.shape[:-1]
    ds = np.zeros(batch + (n,))
    ds[..., :nv] = db / (2.0 * s[..., None])
    scaled_r = (s[..., None] * r, s[..., None, None] * r_x + r[..., :, None] * ds[..., None, :],
                s[..., None, None] * r_p)
    if len(out) == 3:
        return scaled_r
    C_xx, C_xp = out[3], out[4]
    dds = np.zeros(batch + (n, n))
    dds[..., :nv, :nv] = (ddb / (2.0 * s[..., None, None])
                          - db[..., :, None] * db[..., None, :] / (4.0 * s[..., None, None]**3))
    g = np.einsum("...ra,...r->...a", r_x, r)
    s1, s2 = s[..., None, None], (s**2)[..., None, None]
    outer = ds[..., :, None] * g[..., None, :]
    C_xx = (s2 * C_xx + s1 * (outer + np.swapaxes(outer, -1, -2))
            + (s * np.einsum("...r,...r->...", r, r))[..., None, None] * dds)
    C_xp = s2 * C_xp + s1 * ds[..., :, None] * np.einsum("...rb,...r->...b", r_p, r)[..., None, :]
    return (*scaled_r, C_xx, C_xp)


def dynamics_model(spec: RobotSpec, state_names: tuple[str, ...], places: Any = None,
                   native: Any = None) -> DynamicsModel:
    """The :class:`DynamicsModel` of a robot problem with ``dynamics: true``; ``places``:
    the joint-space model of its obstacles and self pairs (:attr:`DynamicsModel.places`);
    ``native``: where native code is allowed, its options (:class:`native.NativeOptions`:
    the replay's loop in C, :mod:`abareplay`)."""
    begin = time.perf_counter()
    B = spec.input_matrix
    _, S, Wk, W1 = input_weights(B, spec.effort_weights)
    nv, p = B.shape
    labels = ("f0", *spec.input_names,
              *(f"[f0,{name}]" for name in spec.input_names),
              *(f"[{a},{b}]" for i, a in enumerate(spec.input_names)
                for b in spec.input_names[i + 1:]))
    depths = (0,) * (1 + p) + (1,) * (len(labels) - 1 - p)
    kin = spec.kinematics
    speed = np.where(kin.velocity > 0.0, kin.velocity, np.inf)
    limits = (np.concatenate([kin.lower, -speed]), np.concatenate([kin.upper, speed]))
    torques = None if spec.torque_limits is None else (-spec.torque_limits, spec.torque_limits)
    nv = len(kin.joint_names)

    measures = {} if places is None else {
        name: JointsOf(measure, nv) for name, measure in (
            ("self_clearance", places.self_clearance), ("body_clearance", places.body_clearance),
            ("body_worst", places.body_worst), ("body_spheres", places.body_spheres),
            ("exact_clearance", places.exact_clearance)) if measure is not None}
    return DynamicsModel(
        places=places, **measures,
        state_limits=limits, enforced_limits=limits if spec.enforce_limits else None,
        control_limits=torques, enforced_control_limits=torques if spec.enforce_limits else None,
        effort_weights=spec.effort_weights,
        state_names=state_names, field_names=spec.input_names, n=2 * nv, m=2 * nv - p, p=p,
        bracket_labels=labels, bracket_depths=depths,
        compile_time_s=time.perf_counter() - begin, kinematics=spec.kinematics,
        input_matrix=B, basis=S, weights=(Wk, W1), robot_name=spec.model,
        robot_urdf=spec.urdf, skeleton=spec.kinematics.skeleton, native=native)
