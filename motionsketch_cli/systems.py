"""What moves the robot: the control system xdot = f(x, u), its controls and Jacobians.

One object serves the controls of a plan (eq. 13), the followed path (the
controls integrated from the start) and the exact landing (Newton on the
end-point map), so that a new kind of system is one new class:

* :class:`Driftless`: xdot = F_f(x) u (eq. 1), the given or derived fields; the
  controls of a curve are u = F_f^+ v_t (eq. 13).
* :class:`Projected`: xdot = P(x) u with P = I - Q the projector on the
  admissible directions (:mod:`projector`), for the basis-free metric without
  fields; the control is the admissible velocity u = P(v) v_t itself, named after
  the states.  The followed path stays on the holonomic constraints by
  construction (P q_x^T = 0).

A system with drift (xdot = f0(x) + F_d(x) u) is the next member.
Model: diffrax's ``ControlTerm``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .model import Model
from .projector import projected_velocity


class ControlSystem(Protocol):
    """xdot = f(x, u) with its controls' names."""

    names: tuple[str, ...]
    n: int
    p: int

    def controls(self, x: np.ndarray, v_t: np.ndarray) -> np.ndarray:
        """The controls u (..., p) that move along v_t (..., n) at x (eq. 13)."""
        ...

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """xdot = f(x, u), shape (..., n)."""
        ...

    def linearised(self, x: np.ndarray, u: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f, f_x, f_u): xdot and its Jacobians in x (..., n, n) and u (..., n, p)."""
        ...


def pseudo_inverse_apply(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A^T A)^-1 A^T b at every point: A shape (..., n, p), b (..., n) -> (..., p)."""
    AT = np.swapaxes(A, -1, -2)
    return np.linalg.solve(AT @ A, (AT @ b[..., None]))[..., 0]


class Driftless:
    """xdot = F_f(x) u (eq. 1): the fields of a :class:`model.Model`."""

    def __init__(self, model: Model) -> None:
        self.model = model
        self.names = tuple(model.field_names)
        self.n, self.p, self.m = model.n, model.p, model.m

    def controls(self, x: np.ndarray, v_t: np.ndarray) -> np.ndarray:
        """u = F_f^+(x) v_t (eq. 13)."""
        return pseudo_inverse_apply(self.model.frame(x)[0][..., self.m:], v_t)

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        B = self.model.frame(x)[0][..., self.m:]
        return B @ u if np.ndim(u) == 1 else np.einsum("...ak,...k->...a", B, u)

    def linearised(self, x: np.ndarray, u: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        F, dF = self.model.frame(x, order=1)
        B = F[..., self.m:]
        f = np.einsum("...ak,...k->...a", B, u)
        f_x = np.einsum("...mak,...k->...am", dF[..., self.m:], u)
        return f, f_x, B


class Projected:
    """xdot = P(x) u, u = P(v) v_t: the admissible velocity is the control."""

    def __init__(self, model: Model) -> None:
        self.model = model
        self.names = tuple(model.state_names)
        self.n = self.p = model.n
        self.m = model.m

    def _apply(self, x: np.ndarray, u: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """(P, P u[, d(P u)/dx]) from the covectors' jet (:func:`projector.projected_velocity`)."""
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        single = x.ndim == 1
        if single:
            x, u = x[None], u[None]
        jet, active = self.model.covectors(x, order)
        last = [np.ascontiguousarray(np.moveaxis(J, 0, -1)) for J in jet]
        out = projected_velocity(last[0], last[1] if order else None, active, u.T)
        out = tuple(np.moveaxis(o, -1, 0) for o in out)
        return tuple(o[0] for o in out) if single else out

    def controls(self, x: np.ndarray, v_t: np.ndarray) -> np.ndarray:
        return self._apply(x, v_t, 0)[1]

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._apply(x, u, 0)[1]

    def linearised(self, x: np.ndarray, u: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        P, f, f_x = self._apply(x, u, 1)
        return f, f_x, P


def control_system(model: Model) -> ControlSystem:
    """The system a model's fields define: :class:`Driftless` with fields, else
    :class:`Projected`."""
    return Driftless(model) if model.p else Projected(model)
