"""Workspace obstacles of a robot: spheres and boxes kept from the listed frames.

An obstacle of a robot problem lives in world coordinates (x, y, z) and is kept from the
origins of its ``frames``.  :class:`FrameObstacle` is an :class:`obstacles.Obstacle`
whose clearance takes joint configurations: the smallest signed distance of those frames
to the inflated obstacle (``errors/min_clearance`` along the followed path).  The metric's
barrier is the conformal factor of the symbolic problems, beta(q) = 1 + sum c / g(p_f(q))^p
over obstacles and frames, with g the same smooth functions of the position
(:mod:`obstacles`) and its jet by the chain rule through the frames' Jacobians J_v and
Hessians H_v:

    dg/dq_a = grad g . J_v,a,   d^2 g / dq_a dq_b = J_v,a^T (hess g) J_v,b + grad g . H_v[:, a, b].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from motionsketch_cli.spec.obstacles import BOX_POWER, Obstacle


@dataclass(frozen=True)
class FrameObstacle(Obstacle):
    """A sphere or box in the world, kept from the origins of ``frames``."""

    frames: tuple[str, ...] = ()
    kinematics: Any = field(default=None, repr=False, compare=False)

    @property
    def label(self) -> str:
        return f"{super().label} from {', '.join(self.frames)}"

    def positions(self, q: np.ndarray) -> np.ndarray:
        """The frames' world positions, shape (len(frames), ..., 3)."""
        q = np.asarray(q, dtype=float)
        kin = self.kinematics.frames(q.reshape(-1, q.shape[-1]), self.frames)
        return np.stack([kin[f][0].reshape(q.shape[:-1] + (3,)) for f in self.frames])

    def clearance(self, x: np.ndarray) -> np.ndarray:
        """The smallest signed distance of the frames at joint values x (..., n), (...)."""
        return Obstacle.clearance(self, self.positions(x)).min(axis=0)

    def barrier_function(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(g, grad g, hess g) at world positions p (..., 3)."""
        if self.type == "box":
            mid = (self.lower + self.upper) / 2
            half = (self.upper - self.lower) / 2 + self.margin
            d = len(mid)
            z = (p - mid) / half
            g = (z**BOX_POWER).sum(axis=-1) / d - 1
            grad = BOX_POWER * z ** (BOX_POWER - 1) / half / d
            hess = np.zeros(p.shape + (3,))
            idx = np.arange(3)
            hess[..., idx, idx] = BOX_POWER * (BOX_POWER - 1) * z ** (BOX_POWER - 2) / half**2 / d
            return g, grad, hess
        rho2 = (self.radius + self.margin) ** 2
        r = p - self.center
        g = (r * r).sum(axis=-1) / rho2 - 1
        hess = np.broadcast_to(2 * np.eye(3) / rho2, p.shape + (3,))
        return g, 2 * r / rho2, hess


def barrier(obstacles: tuple[FrameObstacle, ...], c: float, power: float, kinematics: Any
            ) -> Any:
    """beta(x) -> (beta, dbeta, ddbeta) at joint values x (..., n), over all n joints: the
    ``barrier`` function a compiled problem's metric applies (:meth:`CompiledProblem.metric`)."""
    frames = tuple(dict.fromkeys(f for o in obstacles for f in o.frames))

    def beta(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        batch, n = x.shape[:-1], x.shape[-1]
        kin = kinematics.frames(x.reshape(-1, n), frames, order=1)
        b = np.ones(len(x.reshape(-1, n)))
        db = np.zeros((len(b), n))
        ddb = np.zeros((len(b), n, n))
        for o in obstacles:
            for f in o.frames:
                p, _, J, H = kin[f]
                Jv, Hv = J[:, :3], H[:, :3]
                g, grad, hess = o.barrier_function(p)
                dg = np.einsum("bk,bka->ba", grad, Jv)
                ddg = (np.einsum("bka,bkl,blc->bac", Jv, hess, Jv)
                       + np.einsum("bk,bkac->bac", grad, Hv))
                with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                    gp = np.where(g > 0, g, np.nan)  # inside: no barrier value (NaN)
                    b += c / gp**power
                    db += (-power * c / gp ** (power + 1))[:, None] * dg
                    ddb += ((power * (power + 1) * c / gp ** (power + 2))[:, None, None]
                            * dg[:, :, None] * dg[:, None, :]
                            - (power * c / gp ** (power + 1))[:, None, None] * ddg)
        return (b.reshape(batch), db.reshape(batch + (n,)), ddb.reshape(batch + (n, n)))

    return beta
