"""A reduced model's joint tree as numbers, and its forward kinematics batched in numpy.

Every joint j (0 the world) sits at its local placement (R_j, t_j) in its parent's frame and
moves by a rotation by q about its unit axis e_j (type 0, revolute) or a translation by q
along it (type 1, prismatic):

    oMi[j] = oMi[parent[j]] (R_j, t_j) M_j(q[idx_q[j]]),
    M_j = (exp(q [e_j]x), 0)   or   (I, q e_j),

with exp(v [e]x) = cos v I + sin v [e]x + (1 - cos v) e e^T (Rodrigues).  The same numbers
feed the C code (``placements.c``: the checker's and the distance barrier's kinematics);
:func:`place` evaluates them for a whole batch of configurations at once, one step per
joint and none per configuration (Pinocchio's ``forwardKinematics`` is one call per
configuration: 0.13 ms each for the Panda from Python).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The joints placed here and in C, by Pinocchio's short name: (type, fixed axis or None for
#: the joint's own ``axis``); type 0 revolute, 1 prismatic.
JOINTS: dict[str, tuple[int, tuple[float, float, float] | None]] = {
    "JointModelRX": (0, (1.0, 0.0, 0.0)), "JointModelRY": (0, (0.0, 1.0, 0.0)),
    "JointModelRZ": (0, (0.0, 0.0, 1.0)), "JointModelRevoluteUnaligned": (0, None),
    "JointModelPX": (1, (1.0, 0.0, 0.0)), "JointModelPY": (1, (0.0, 1.0, 0.0)),
    "JointModelPZ": (1, (0.0, 0.0, 1.0)), "JointModelPrismaticUnaligned": (1, None),
}


def joint_numbers(model: Any) -> tuple[np.ndarray, ...]:
    """(parent, idx_q, type, axis, R, t) of the reduced model's joints (``checker.c``'s
    header).  Raises ValueError for a joint of a kind not in :data:`JOINTS`."""
    J = int(model.njoints)
    parent, idx_q, kind = np.zeros(J, np.int64), np.zeros(J, np.int64), np.zeros(J, np.int64)
    axis, R, t = np.zeros((J, 3)), np.zeros((J, 3, 3)), np.zeros((J, 3))
    R[0] = np.eye(3)
    for j in range(1, J):
        joint = model.joints[j]
        found = JOINTS.get(joint.shortname())
        if found is None:
            raise ValueError(f"the checker knows no joint {joint.shortname()}")
        kind[j], fixed = found
        axis[j] = fixed if fixed is not None else np.asarray(joint.extract().axis)
        parent[j], idx_q[j] = int(model.parents[j]), int(joint.idx_q)
        R[j], t[j] = model.jointPlacements[j].rotation, model.jointPlacements[j].translation
    return parent, idx_q, kind, axis, R, t


@dataclass(frozen=True)
class JointTree:
    """The numbers of :func:`joint_numbers`, ready for :func:`place`."""

    parent: np.ndarray
    idx_q: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    R: np.ndarray
    t: np.ndarray

    @classmethod
    def of(cls, model: Any) -> JointTree | None:
        """The tree of a reduced model, or None where a joint is of another kind."""
        try:
            return cls(*joint_numbers(model))
        except ValueError:
            return None

    @functools.cached_property
    def _rodrigues(self) -> tuple[np.ndarray, np.ndarray]:
        """Each joint's [e]x and e e^T (J, 3, 3), for exp(q [e]x), once per tree."""
        e = self.axis
        zero = np.zeros(len(e))
        cross = np.stack([np.stack([zero, -e[:, 2], e[:, 1]], axis=-1),
                          np.stack([e[:, 2], zero, -e[:, 0]], axis=-1),
                          np.stack([-e[:, 1], e[:, 0], zero], axis=-1)], axis=1)
        return cross, e[:, :, None] * e[:, None, :]

    def place(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every joint's world rotation and translation at the B configurations ``X`` (B, nq):
        (B, J, 3, 3), (B, J, 3), the world's (joint 0) the identity."""
        B, J = len(X), len(self.parent)
        oR, ot = np.empty((B, J, 3, 3)), np.zeros((B, J, 3))
        oR[:, 0] = np.eye(3)
        for j in range(1, J):
            v = X[:, self.idx_q[j]]
            e, pR, pt = self.axis[j], oR[:, self.parent[j]], ot[:, self.parent[j]]
            if self.kind[j] == 0:
                with np.errstate(invalid="ignore"):  # NaN where q is not finite
                    c, s = np.cos(v)[:, None, None], np.sin(v)[:, None, None]
                cross, outer = self._rodrigues[0][j], self._rodrigues[1][j]
                M = c * np.eye(3) + s * cross + (1 - c) * outer
                oR[:, j] = pR @ (self.R[j] @ M)
                ot[:, j] = pt + pR @ self.t[j]
            else:
                oR[:, j] = pR @ self.R[j]
                local = self.t[j] + (self.R[j] @ e) * v[:, None]
                ot[:, j] = pt + np.einsum("bij,bj->bi", pR, local)
        return oR, ot
