"""What moves the robot: the control system xdot = f(x, u), its controls and Jacobians.

One object serves the controls of a plan (eq. 13), the followed path (the
controls integrated from the start) and the exact landing (Newton on the
end-point map), so that a new kind of system is one new class:

* :class:`Driftless`: xdot = F_f(x) u (eq. 1), the given or derived fields; the
  controls of a curve are u = F_f^+ v_t (eq. 13).
* :class:`Projected`: xdot = P(x) u with P = I - Q the projector on the
  admissible directions (:mod:`model.projector`), for the basis-free metric without
  fields; the control is the admissible velocity u = P(v) v_t itself, named after
  the states.  The followed path stays on the holonomic constraints by
  construction (P q_x^T = 0).

* :class:`Affine`: xdot = f0(x) + F_d(x) u, a system with drift (issue 12); the
  controls of a curve are u = [0 I] F^-1 (xdot - f0) with F = [F_c F_d].
* :class:`OverHorizon` runs any of them over [0, T] in the fraction t/T in [0, 1], the
  variable every stage works in: d/d(t/T) = T d/dt.

Model: diffrax's ``MultiTerm(ODETerm(drift), ControlTerm(...))``.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from motionsketch_cli.model.base import Model
from motionsketch_cli.model.projector import projected_velocity


class ControlSystem(ABC):
    """xdot = f(x, u) with its controls' names.

    Implementers set ``names`` (the controls'), ``n`` (states) and ``p`` (controls) and give
    the three methods; its contract test (``tests/contract/test_system.py``) checks
    :meth:`linearised` against differences of :meth:`velocity` and that :meth:`controls`
    inverts :meth:`velocity` on admissible velocities.
    """

    names: tuple[str, ...]
    n: int
    p: int
    #: Whether the control is the admissible velocity itself (u = P(x) v_t: the projector
    #: form without fields), which Chow's check reads off P instead of from brackets.
    projected: bool = False
    #: Whether xdot = u exactly, whatever x (a robot in joint space, no tasks): its followed
    #: path is the control's integral (:func:`controls.follow.follow`).
    state_free: bool = False

    @property
    def native_replay(self) -> Any:
        """The replay of its controls in C (:class:`native.replay.NativeReplay`), or None
        (the default: :func:`controls.follow.replay`'s numpy loop)."""
        return None

    @abstractmethod
    def controls(self, x: np.ndarray, v_t: np.ndarray) -> np.ndarray:
        """The controls u (..., p) that move along v_t (..., n) at x (eq. 13)."""

    @abstractmethod
    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """xdot = f(x, u), shape (..., n)."""

    @abstractmethod
    def linearised(self, x: np.ndarray, u: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f, f_x, f_u): xdot and its Jacobians in x (..., n, n) and u (..., n, p)."""


def pseudo_inverse_apply(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A^T A)^-1 A^T b at every point: A shape (..., n, p), b (..., n) -> (..., p)."""
    AT = np.swapaxes(A, -1, -2)
    return np.linalg.solve(AT @ A, (AT @ b[..., None]))[..., 0]


class _OnFields(ControlSystem):
    """A system moved by a model's fields, the columns of F after its m inadmissible
    directions (named after them), with the model's velocity and replay in C where it has
    them (:meth:`model.base.Model.native_replay`)."""

    def __init__(self, model: Model) -> None:
        self.model = model
        self.names = tuple(model.field_names)
        self.n, self.p, self.m = model.n, model.p, model.m

    @functools.cached_property
    def native_replay(self) -> Any:
        return self.model.native_replay()


class Driftless(_OnFields):
    """xdot = F_f(x) u (eq. 1): the fields of a :class:`model.base.Model`."""

    def controls(self, x: np.ndarray, v_t: np.ndarray) -> np.ndarray:
        """u = F_f^+(x) v_t (eq. 13)."""
        return pseudo_inverse_apply(self.model.frame(x)[0][..., self.m:], v_t)

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if np.ndim(x) == 1 and np.ndim(u) == 1 and self.native_replay is not None:
            return self.native_replay.velocity(x, u)  # (a followed path's every stage)
        B = self.model.frame(x)[0][..., self.m:]
        return B @ u if np.ndim(u) == 1 else np.einsum("...ak,...k->...a", B, u)

    def linearised(self, x: np.ndarray, u: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        F, dF = self.model.frame(x, order=1)
        B = F[..., self.m:]
        f = np.einsum("...ak,...k->...a", B, u)
        f_x = np.einsum("...mak,...k->...am", dF[..., self.m:], u)
        return f, f_x, B


class Projected(ControlSystem):
    """xdot = P(x) u, u = P(v) v_t: the admissible velocity is the control."""

    projected = True

    def __init__(self, model: Model) -> None:
        self.model = model
        self.names = tuple(model.state_names)
        self.n = self.p = model.n
        self.m = model.m
        self.state_free = not model.m  # P = I

    @functools.cached_property
    def native(self) -> Any:
        """The model's native projector code (:meth:`model.base.Model.native_projector`), or
        None."""
        return self.model.native_projector()

    def _apply(self, x: np.ndarray, u: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """(P, P u[, d(P u)/dx]) from the covectors' jet
        (:func:`model.projector.projected_velocity`; one native call where the model has the
        code)."""
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        single = x.ndim == 1
        if single:
            x, u = x[None], u[None]
        if self.native is not None and x.ndim == 2:
            out = self.native.projected(x, u, order == 1)
            return tuple(o[0] for o in out) if single else out
        jet, active = self.model.covectors(x, order)
        last = [np.ascontiguousarray(np.moveaxis(J, 0, -1)) for J in jet]
        out = projected_velocity(last[0], last[1] if order else None, active, u.T)
        out = tuple(np.moveaxis(o, -1, 0) for o in out)
        return tuple(o[0] for o in out) if single else out

    def controls(self, x: np.ndarray, v_t: np.ndarray) -> np.ndarray:
        return self._apply(x, v_t, 0)[1]

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if not self.m:  # no constraint: P = I, the velocity is the control (exactly)
            return np.array(u, dtype=float)
        if np.ndim(x) == 1 and self.native is None:  # one point (every stage of
            # the followed path's integration), without native code: P u = u - A (A^T A)^-1
            # A^T u by four small LAPACK-backed calls
            A = self.model.covectors(np.asarray(x, dtype=float)[None], 0)[0][0][0]
            u = np.asarray(u, dtype=float)
            try:
                return u - A @ np.linalg.solve(A.T @ A, A.T @ u)
            except np.linalg.LinAlgError:  # F_c lost rank: no velocity (the path fails)
                return np.full(u.shape, np.nan)
        return self._apply(x, u, 0)[1]

    def linearised(self, x: np.ndarray, u: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        P, f, f_x = self._apply(x, u, 1)
        return f, f_x, P


class Affine(_OnFields):
    """xdot = f0(x) + F_d(x) u: the drift of a :class:`model.base.Model` (``drift``) and its
    fields, the columns of F after the m inadmissible directions; in one pass a point where
    the model computes them directly (:meth:`model.base.Model.forward`)."""

    def controls(self, x: np.ndarray, v_t: np.ndarray) -> np.ndarray:
        """u = [0 I] F^-1 (v_t - f0): the actuated coordinates of the velocity beside the
        drift (the inadmissible ones, k-penalised, vanish on an admissible curve)."""
        F = self.model.frame(x)[0]
        w = v_t - self.model.drift(x)[0][0]
        return np.linalg.solve(F, w[..., None])[..., self.m:, 0]

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if np.ndim(x) == 1 and np.ndim(u) == 1 and self.native_replay is not None:
            return self.native_replay.velocity(x, u)  # (a followed path's every stage)
        direct = self.model.forward(x, u)  # (a robot's forward dynamics: one pass a point)
        if direct is not None:
            return direct[0]
        B = self.model.frame(x)[0][..., self.m:]
        Bu = B @ u if np.ndim(u) == 1 else np.einsum("...ak,...k->...a", B, u)
        return self.model.drift(x)[0][0] + Bu

    def linearised(self, x: np.ndarray, u: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        direct = self.model.forward(x, u, 1)
        if direct is not None:
            return direct  # type: ignore[return-value]
        F, dF = self.model.frame(x, order=1)
        (f0, df0), moving = self.model.drift(x, order=1)
        B = F[..., self.m:]
        f = f0 + np.einsum("...ak,...k->...a", B, u)
        f_x = np.einsum("...mak,...k->...am", dF[..., self.m:], u)
        f_x[..., moving] += np.swapaxes(df0, -1, -2)
        return f, f_x, B


class OverHorizon(ControlSystem):
    """A system over [0, T] in s = t/T in [0, 1]: dx/ds = T f(x, u); the controls of a
    curve are those of the physical velocity v_s / T."""

    def __init__(self, system: ControlSystem, horizon: float) -> None:
        self.system, self.horizon = system, float(horizon)
        self.names, self.n, self.p = system.names, system.n, system.p
        self.projected = system.projected

    @functools.cached_property
    def native_replay(self) -> Any:
        """The system's replay in C with its velocity times T, or None."""
        inner = self.system.native_replay
        return None if inner is None else inner.scaled(self.horizon)

    def controls(self, x: np.ndarray, v_t: np.ndarray) -> np.ndarray:
        return self.system.controls(x, np.asarray(v_t) / self.horizon)

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.horizon * self.system.velocity(x, u)

    def linearised(self, x: np.ndarray, u: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(self.horizon * J for J in self.system.linearised(x, u))


def control_system(model: Model, horizon: float = 1.0) -> ControlSystem:
    """The system a model defines: :class:`Affine` with drift, :class:`Driftless` with
    fields, else :class:`Projected`; over the horizon T where T != 1 (:class:`OverHorizon`)."""
    if model.has_drift:
        system: ControlSystem = Affine(model)
    else:
        system = Driftless(model) if model.p else Projected(model)
    return system if horizon == 1.0 else OverHorizon(system, horizon)
