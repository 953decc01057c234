"""The torque limits of a robot with its dynamics (issue 33): its URDF's effort limits, or
the file's own; and the weights of its effort per joint.

::

    robot: {urdf: arm.urdf, dynamics: true,
            torque_limits: {shoulder: 20.0, elbow: 8.0}}   # N m (N for a prismatic joint)

Each actuated joint's control u_i (the torque on it) is bounded by |u_i| <= limit: the
file's value where it gives one, else the URDF's ``<limit effort=...>``; a joint whose
URDF gives none, or gives 0 (PHLAME's Digit writes ``effort="0"`` on its passive joints,
the tarsi and shins), is unbounded.  The limits are checked on the delivered controls
(:func:`controls.table.control_excess`: ``out_of_limits`` beyond them) and, where
``robot.limits`` are enforced (the default), kept by the descent's plan
(:meth:`dynamic.DynamicsModel.action_residuals`) where they bind along the sketch
(:func:`bind_on`).

``robot.effort_weights: {JOINT: w}`` (default 1 each) weighs the torques in the action, the
plan's cost int sum_i w_i u_i^2 dt (:func:`model.mechanical.input_weights`); the result reports
it as ``errors/weighted_energy`` beside the plain int |u|^2 dt.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from motionsketch_cli.errors import shorten
from motionsketch_cli.model.limits import drawn_inside
from motionsketch_cli.spec.yaml import Fields

#: The torque limits' penalty (:meth:`dynamic.DynamicsModel.action_residuals`): the weight of the
#: squared excess beside the torques' own (W = I), and the share of each limit kept free of
#: it, so that the descent's controls end inside the limits (the landing changes them by
#: O(1/k), and the check is on the delivered ones: :func:`controls.table.control_excess`).
LIMIT_WEIGHT, LIMIT_MARGIN = 100.0, 0.02


def torque_limits(fields: Fields, raw: dict, effort: np.ndarray, joints: list[str],
                  actuated: list[str]) -> np.ndarray | None:
    """The limits |u_i| <= l_i of the controls of the ``actuated`` joints (p,) from
    ``robot.torque_limits`` and the URDF's ``effort`` (per joint of ``joints``; inf where
    neither bounds a joint), or None where no control is bounded."""
    limit = np.array([effort[joints.index(j)] for j in actuated], dtype=float)
    limit[~(limit > 0.0)] = np.inf
    _per_joint(fields, raw, "torque_limits", actuated, limit)
    return limit if np.isfinite(limit).any() else None


def effort_weights(fields: Fields, raw: dict, actuated: list[str]) -> np.ndarray | None:
    """The weights w_i of the effort int sum_i w_i u_i^2 dt per actuated joint
    (``robot.effort_weights``, default 1), or None where the file gives none."""
    weights = np.ones(len(actuated))
    return weights if _per_joint(fields, raw, "effort_weights", actuated, weights) else None


def _per_joint(fields: Fields, raw: dict, key: str, actuated: list[str], values: np.ndarray
               ) -> bool:
    """``robot.<key>: {JOINT: positive number}`` over the ``actuated`` joints written into
    ``values`` (p,); whether the file gives any."""
    given = fields.mapping(raw.get(key), f"robot.{key}", None)
    for joint, value in given.items():
        path = f"robot.{key}.{joint}"
        if joint not in actuated:
            raise fields.error(path, f"`{shorten(joint)}` is not an actuated joint; those "
                               f"are {actuated}")
        values[actuated.index(joint)] = fields.number(value, path, positive=True)
    return bool(given)


def beyond(u: np.ndarray, limits: tuple[np.ndarray, np.ndarray]
           ) -> tuple[np.ndarray, np.ndarray]:
    """(max(u - c_hi, c_lo - u, 0), its sign: +1 above, -1 below, 0 within) of controls u
    (..., p) against ``limits`` drawn :data:`LIMIT_MARGIN` of their half-width inside (an
    unbounded side: never beyond)."""
    lo, hi = drawn_inside(limits, LIMIT_MARGIN)
    above, below = u - hi, lo - u
    excess = np.maximum(np.maximum(above, below), 0.0)
    sigma = np.where(above > 0.0, 1.0, np.where(below > 0.0, -1.0, 0.0))
    return excess, sigma


#: The sketch's torques are measured on this many points (:func:`bind_on`).
SKETCH_POINTS = 201


def bind_on(kin: Any, B: np.ndarray, limit: np.ndarray | None, sketch: Any, horizon: float
            ) -> bool:
    """Whether the torques u = B^T rnea(q, v, v_t / T) along the ``sketch`` (states (q, v)
    in t in [0, 1]) reach within :data:`LIMIT_MARGIN` of a ``limit`` (p,): where they do,
    the limits shape the plan, and the solver's defaults are those that keep them
    (:func:`defaults.dynamics_solver`); where they do not (PHLAME's pendulums' 99999 N m),
    the limits are checked only, and the defaults stay."""
    if limit is None:
        return False
    t = np.linspace(0.0, 1.0, SKETCH_POINTS)
    x = np.asarray(sketch(t), dtype=float)
    nv = x.shape[1] // 2
    a = np.gradient(x[:, nv:], t, axis=0, edge_order=2) / horizon
    u = kin.inverse(x, a, 0)[0] @ B
    lo, hi = drawn_inside((-limit, limit), LIMIT_MARGIN)
    return bool(((u >= hi) | (u <= lo)).any())
