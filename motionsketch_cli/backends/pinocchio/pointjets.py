"""The positions of points fixed on a robot's links (its collision spheres' centres) and their
first and second derivatives in the joints, from the joints' world placements alone
(numpy; one ``forwardKinematics`` per configuration, no Jacobian and no kinematic Hessian).

For a point p on the body of joint j, a joint i that supports j (j itself or one of its
ancestors) with world axis w_i and origin o_i moves it as

    J_i = w_i x (p - o_i)   (revolute),     J_i = w_i   (prismatic),

and the others not at all.  A joint moves the axes after it, so for i, k both supporting
j, i an ancestor of k or k itself,

    d J_k / d q_i = d J_i / d q_k = w_i x J_k   (i revolute),   0   (i prismatic)

(for revolute i and k, (w_i x w_k) x (p - o_k) + w_k x (w_i x (p - o_k)) = w_i x J_k by
Jacobi's identity; a prismatic i translates p and o_k alike).  The same numbers as
Pinocchio's ``getFrameJacobian`` and ``getFrameKinematicHessian`` (LOCAL_WORLD_ALIGNED, the
linear rows) to rounding (``tests/test_point_jets.py``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio.jointtree import joint_numbers
from motionsketch_cli.backends.pinocchio.twists import cross


@dataclass(frozen=True, eq=False)
class PointJets:
    """Points fixed on the links of a reduced model: their joints (F,) and local positions
    (F, 3), with what the derivatives need of the model (see the module docstring)."""

    kinematics: Any
    joint: np.ndarray
    local: np.ndarray

    @functools.cached_property
    def _model(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(the joints' local axes (J, 3), revolute (J,) bool, idx_q (J,), support (F, J)
        bool: joint i moves point f, and order (J, J) bool: i supports k)."""
        parent, idx_q, kind, axis, _, _ = joint_numbers(self.kinematics.model)
        J = len(parent)
        supports = np.zeros((J, J), dtype=bool)  # [i, k]: i is k or an ancestor of k
        for k in range(1, J):
            i = k
            while i > 0:
                supports[i, k] = True
                i = int(parent[i])
        return axis, kind == 0, idx_q, supports

    def jets(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p (F, B, 3), J (F, B, 3, n), H (F, B, 3, n, n)) at the configurations X (B, n)."""
        X = np.asarray(X, dtype=float).reshape(-1, self.kinematics.model.nq)
        axis, revolute, idx_q, supports = self._model
        R, t = self.kinematics.joint_placements(X)  # (B, J, 3, 3), (B, J, 3)
        n, F, B = X.shape[1], len(self.joint), len(X)
        p = (np.einsum("bfij,fj->fbi", R[:, self.joint], self.local)
             + t[:, self.joint].transpose(1, 0, 2))  # (F, B, 3)
        w = np.einsum("bjik,jk->bji", R, axis)  # world axes (B, J, 3)
        # the joints as columns: joint j >= 1 moves coordinate idx_q[j]
        columns = np.zeros((F, B, 3, n))
        ws = np.zeros((B, 3, n))  # w_i by coordinate, 0 for prismatic (no rotation)
        for j in range(1, len(idx_q)):
            c = int(idx_q[j])
            moved = supports[j, self.joint]  # (F,)
            if revolute[j]:
                column = cross(w[:, j][None], p - t[:, j][None])
                ws[:, :, c] = w[:, j]
            else:
                column = np.broadcast_to(w[:, j][None], (F, B, 3))
            columns[moved, :, :, c] = column[moved]
        # H[:, a, b] = w_a x J_b where coordinate a's joint supports b's, mirrored
        order = np.zeros((n, n), dtype=bool)
        for i in range(1, len(idx_q)):
            for k in range(1, len(idx_q)):
                order[idx_q[i], idx_q[k]] = supports[i, k]
        H = cross(ws.transpose(0, 2, 1)[None, :, :, None, :],  # (1, B, n, 1, 3): w_a
                  columns.transpose(0, 1, 3, 2)[:, :, None, :, :])  # (F, B, 1, n, 3): J_b
        H = np.where(order[None, None, :, :, None], H, 0.0)  # a supports b
        H = H + np.swapaxes(H, 2, 3) * ~np.eye(n, dtype=bool)[None, None, :, :, None]
        return p, columns, H.transpose(0, 1, 4, 2, 3)


def point_jets(kinematics: Any, frames: tuple[str, ...]) -> PointJets:
    """The :class:`PointJets` of the model's ``frames`` (their origins)."""
    model = kinematics.model
    ids = kinematics.frame_ids(tuple(frames))
    joint = np.array([int(model.frames[i].parentJoint) for i in ids], dtype=np.intp)
    local = np.array([model.frames[i].placement.translation for i in ids]).reshape(-1, 3)
    return PointJets(kinematics, joint, local)
