"""A robot's controls replayed through Pinocchio's articulated-body algorithm (issue 33).

The followed path of torque controls integrates xdot = T (v, aba(q, v, B u)) from the start
(T the horizon, t its fraction): at one point for DOP853's every stage, and by RK4 on the
controls' knots at several levels of substeps (:func:`controls.follow.replay`).  Assembled
from the drift and the frame, each stage costs the mass matrix, its inverse, the drift's
``aba`` and numpy's broadcasting (about 0.1 ms a call: 2.1 s of a two-link pendulum's 6.4 s
solve); here one ``aba`` on the point's own vectors (2 us) and a few small sums.  The same
quantity as :meth:`DynamicsModel.forward`, to rounding (the acceleration is aba's under the
torques B u instead of aba(q, v, 0) + M^-1 B u).

:class:`ABAReplay` has the interface of :class:`native.replay.NativeReplay` (``velocity``,
``scaled``, ``replay``), so that :class:`systems.Affine` and :func:`controls.follow.replay`
take it where a symbolic system takes its compiled table.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class ABAReplay:
    """xdot = scale (v, aba(q, v, B u)) at a point (:meth:`velocity`) and its RK4 at levels
    of substeps (:meth:`replay`), for a Pinocchio model with the input matrix B (nv, p)."""

    def __init__(self, model: Any, input_matrix: np.ndarray, scale: float = 1.0) -> None:
        import pinocchio as pin

        self.model, self.data = model, model.createData()
        self.B = np.asarray(input_matrix, dtype=float)
        self.nv = int(model.nv)
        self.n, self.p, self.scale = 2 * self.nv, self.B.shape[1], float(scale)
        self._aba = pin.aba

    def velocity(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """xdot at one point x (n,) under the controls u (p,)."""
        x = np.asarray(x, dtype=float)
        nv = self.nv
        acc = self._aba(self.model, self.data, x[:nv], x[nv:], self.B @ np.asarray(u, float))
        return self.scale * np.concatenate([x[nv:], acc])

    def scaled(self, factor: float) -> ABAReplay:
        """The same system with its velocity times ``factor`` (a horizon's)."""
        replay = ABAReplay.__new__(ABAReplay)
        replay.__dict__.update(self.__dict__, scale=self.scale * factor)
        replay.data = self.model.createData()
        return replay

    def replay(self, h: np.ndarray, U: np.ndarray, S: int, stride: np.ndarray,
               start: np.ndarray) -> tuple[np.ndarray, bool]:
        """(x (L, J + 1, n), whether the finest level stayed finite): RK4 over the knot
        intervals ``h`` (J,) with the controls ``U`` at the stage times (2 S J + 1, p) --
        level l steps ``stride[l]`` finest substeps (of h_j / S) at a time, its stages at
        U[o], U[o + stride], U[o + 2 stride] --, as :func:`controls.follow.replay`'s loop."""
        h = np.asarray(h, dtype=float)
        tau = np.asarray(U, dtype=float).reshape(2 * S * len(h) + 1, self.p) @ self.B.T
        J, nv, L = len(h), self.nv, len(stride)
        x = np.full((L, J + 1, self.n), np.nan)
        x[:, 0] = start
        aba, model, data, c = self._aba, self.model, self.data, self.scale
        finite = True
        with np.errstate(all="ignore"):
            for level, w in enumerate(int(s) for s in stride):
                q, v = x[level, 0, :nv].copy(), x[level, 0, nv:].copy()
                for j in range(J):
                    H = c * h[j] / S * w  # the step in t, the horizon's factor in it
                    for o in range(2 * S * j, 2 * S * (j + 1), 2 * w):
                        a1 = aba(model, data, q, v, tau[o])
                        q2, v2 = q + 0.5 * H * v, v + 0.5 * H * a1
                        a2 = aba(model, data, q2, v2, tau[o + w])
                        q3, v3 = q + 0.5 * H * v2, v + 0.5 * H * a2
                        a3 = aba(model, data, q3, v3, tau[o + w])
                        q4, v4 = q + H * v3, v + H * a3
                        a4 = aba(model, data, q4, v4, tau[o + 2 * w])
                        q = q + H / 6 * (v + 2 * v2 + 2 * v3 + v4)
                        v = v + H / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
                    x[level, j + 1, :nv], x[level, j + 1, nv:] = q, v
                    if not (np.isfinite(q).all() and np.isfinite(v).all()):
                        if level == L - 1:  # the finest: nothing more to learn, as there
                            finite = False
                            x[:, j + 2:] = np.nan
                        break  # the rest of this level stays NaN
        return x, finite
