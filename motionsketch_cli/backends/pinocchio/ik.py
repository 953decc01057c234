"""Inverse kinematics: joint values that meet equations r(q) = 0 within the joint limits
(numpy only; the kinematics come from :mod:`kinematics`).

One solver serves ``goal: move`` (the frame's start position moved by ``by``, every task
kept) and the pose ends (``start``/``goal: {frame, position, orientation}``): damped least
squares, q <- q + A^T (A A^T + lambda I)^-1 (-r) with A = dr/dq^T, from a seed, until |r| <=
:data:`TOL`.  The joint limits are kept by an active set: where a step would take joints
past their limits, those joints stop on their limits and the step of the others is solved
again with their columns removed (the residual corrected by the part those joints moved).
A joint on its limit rejoins as soon as the free step would move it inwards; without a
limit in the way the step is the plain damped one.

A pose's residual is the frame's position error p(q) - p* (metres) and its orientation
error log(R(q) R*^T) (a rotation vector in the world, radians), with the exact Jacobian
J_l^-1(e) J_w of the latter (the left Jacobian of SO(3), so the iteration converges
quadratically near the target); quaternions are [qx, qy, qz, qw] (ROS and MoveIt's order).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Stop at |r| <= TOL (metres and radians); the pose ends accept at most ACCEPT.
TOL, MAX_ITER, DAMPING = 1e-12, 200, 1e-6
#: Steps tried, each with ten times the last one's damping, before the IK gives up.
RETRIES = 16
ACCEPT = 1e-10
#: How far from 1 a quaternion's norm may be (then normalised): about the digits written.
UNIT_TOL = 1e-6


@dataclass(frozen=True)
class Solved:
    """An IK's outcome: the joints, |r| there, the iterations taken, and whether |r| met
    the tolerance asked for."""

    q: np.ndarray
    residual: float
    iterations: int
    converged: bool


def quaternion_matrix(quaternion: np.ndarray) -> np.ndarray:
    """The rotation of a unit quaternion [x, y, z, w]."""
    x, y, z, w = quaternion
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def rotation_log(R: np.ndarray) -> np.ndarray:
    """The rotation vector e (|e| = the angle in [0, pi]) with exp([e]x) = R."""
    cos = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    angle = float(np.arccos(cos))
    vee = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:  # sin(angle) / angle = 1 - angle^2 / 6
        return vee * (1 + angle * angle / 6)
    if np.pi - angle > 1e-4:
        return vee * (angle / np.sin(angle))
    # near pi: the axis from the symmetric part (R + I) / 2 = a a^T (1 - cos) / 2 + ...
    S = (R + np.eye(3)) / 2
    i = int(np.argmax(np.diag(S)))
    axis = S[:, i] / np.sqrt(max(S[i, i], 1e-300))
    axis /= np.linalg.norm(axis)
    if axis @ vee < 0:
        axis = -axis
    return axis * angle


def log_jacobian_inverse(e: np.ndarray) -> np.ndarray:
    """J_l^-1(e): de = J_l^-1(e) w for R = exp([e]x) moving as dR = [w]x R dt."""
    angle = float(np.linalg.norm(e))
    E = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    if angle < 1e-6:
        return np.eye(3) - 0.5 * E + E @ E / 12
    c = 1 / angle**2 - (1 + np.cos(angle)) / (2 * angle * np.sin(angle))
    return np.eye(3) - 0.5 * E + c * E @ E


def pose_residual(p: np.ndarray, R: np.ndarray, J: np.ndarray, position: np.ndarray,
                  rotation: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(r, A) of a frame's pose at one configuration: p - p* and, with a ``rotation``,
    log(R R*^T), over the frame's placement (p, R) and LOCAL_WORLD_ALIGNED Jacobian J (6, n)."""
    if rotation is None:
        return p - position, J[:3]
    e = rotation_log(R @ rotation.T)
    return (np.concatenate([p - position, e]),
            np.vstack([J[:3], log_jacobian_inverse(e) @ J[3:]]))


def pose_errors(p: np.ndarray, R: np.ndarray, position: np.ndarray,
                rotation: np.ndarray | None) -> tuple[float, float]:
    """(|p - p*| in metres, the angle of R R*^T in radians; 0 without a rotation)."""
    angle = 0.0 if rotation is None else float(np.linalg.norm(rotation_log(R @ rotation.T)))
    return float(np.linalg.norm(p - position)), angle


def _step(A: np.ndarray, r: np.ndarray, damping: float = DAMPING) -> np.ndarray:
    return A.T @ np.linalg.solve(A @ A.T + damping * np.eye(len(r)), -r)


def limited_step(A: np.ndarray, r: np.ndarray, q: np.ndarray, lower: np.ndarray,
                 upper: np.ndarray, damping: float = DAMPING) -> np.ndarray:
    """The damped step from q, the joints that it would take past their limits stopped on
    them and the others' step solved again without them (the module docstring)."""
    step = _step(A, r, damping)
    held = np.zeros(len(q), dtype=bool)
    while True:
        new = q + step
        out = ~held & ((new < lower) | (new > upper))
        if not out.any():
            return step
        held |= out
        step[held] = np.clip(new, lower, upper)[held] - q[held]
        free = ~held
        if not free.any():
            return step
        step[free] = _step(A[:, free], r + A[:, held] @ step[held], damping)


def solve(residual: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], seed: np.ndarray,
          lower: np.ndarray, upper: np.ndarray, tol: float = ACCEPT) -> Solved:
    """Damped least squares on ``residual(q) -> (r, A)`` from ``seed`` (clipped into the
    limits) within [lower, upper], until |r| <= :data:`TOL`, :data:`MAX_ITER` steps or no
    step decreasing |r| within :data:`RETRIES` (a local minimum, or out of reach);
    ``converged`` says whether |r| <= ``tol``.  Levenberg-Marquardt's rule keeps the steps
    useful far from the target, where the Gauss-Newton model fails (a full step from a
    stretched arm overshoots): a step that does not decrease |r| is solved again with ten
    times the damping, and each accepted one divides it by ten, down to :data:`DAMPING`
    (near the target every step is accepted: the plain damped iteration)."""
    q = np.clip(np.asarray(seed, dtype=float), lower, upper)
    r, A = residual(q)
    norm = float(np.linalg.norm(r))
    iterations, damping = 1, DAMPING
    while norm > TOL and iterations < MAX_ITER and np.isfinite(norm):
        for _ in range(RETRIES):
            trial = q + limited_step(A, r, q, lower, upper, damping)
            r_trial, A_trial = residual(trial)
            trial_norm = float(np.linalg.norm(r_trial))
            if trial_norm < norm:
                damping = max(damping / 10, DAMPING)
                break
            damping *= 10
        else:
            break
        q, r, A, norm = trial, r_trial, A_trial, trial_norm
        iterations += 1
    return Solved(q=q, residual=norm, iterations=iterations, converged=bool(norm <= tol))
