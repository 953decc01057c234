"""The conformal barrier of a robot among world shapes by their exact distance
(``metric.barrier.form: distance``, :mod:`spec.distance`), evaluated for every shape and every
frame at once.

beta(q) = 1 + sum_(o, f) c / g_o(p_f(q))^p depends on the joints only through the frames'
positions p_f, so the shapes' terms are summed per frame first,

    phi'_f = sum_o w1 grad g_o,    phi''_f = sum_o (w2 grad g_o grad g_o^T + w1 hess g_o),
    w1 = -p c / g^(p+1),  w2 = p (p + 1) c / g^(p+2),

and then carried to the joints once per frame by the chain rule through its Jacobian J_f
and its second derivatives H_f (:mod:`pointjets`: from the joints' placements, no
Pinocchio Jacobian):

    dbeta = sum_f J_f^T phi'_f,    ddbeta = sum_f (J_f^T phi''_f J_f + phi'_f . H_f).

The self-collision pairs add theirs (:func:`selfcollision.pair_barrier`) from the same jets.
NaN where a frame is inside a shape (g <= 0), as for every barrier.  With a ``reach`` each
term fades out between the gaps reach / 2 and reach (:mod:`reach`).  With ``meshes`` a
world mesh enters by its own distance (:mod:`meshdistance`) in its cover's stead.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio import meshdistance
from motionsketch_cli.backends.pinocchio import reach as cutoff
from motionsketch_cli.backends.pinocchio.pointjets import point_jets
from motionsketch_cli.backends.pinocchio.selfcollision import SelfPairs, pair_barrier
from motionsketch_cli.spec.distance import batches
from motionsketch_cli.spec.obstacles import FrameObstacle


def distance_barrier(obstacles: tuple[FrameObstacle, ...], c: float, power: float,
                     kinematics: Any, pairs: SelfPairs | None = None,
                     reach: float | None = None, meshes: bool = True
                     ) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """beta(x) -> (beta, dbeta, ddbeta) at joint values x (..., n) (the module docstring)."""
    pairs = pairs if pairs is not None and len(pairs) else None
    obstacles, entries = meshdistance.split_meshes(obstacles, meshes)
    frames = tuple(dict.fromkeys((*(f for o in (*obstacles, *entries) for f in o.frames),
                                  *(pairs.frames if pairs is not None else ()))))
    at = {name: i for i, name in enumerate(frames)}
    shapes = batches([(o.shape, at[f]) for o in obstacles for f in o.frames])
    jets = point_jets(kinematics, frames)
    cuts = [cutoff.cut(shape.ell, reach) for shape in shapes]
    held = [(entry, np.array([at[f] for f in entry.frames], dtype=np.intp),
             cutoff.cut(np.full(len(entry.frames), entry.length), reach)) for entry in entries]

    def beta(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        batch, n = x.shape[:-1], x.shape[-1]
        X = x.reshape(-1, n)
        p, J, H = jets.jets(X)  # (F, B, 3), (F, B, 3, n), (F, B, 3, n, n)
        F, B = p.shape[:2]
        value = np.ones(B)
        d1 = np.zeros((F, B, 3))
        d2 = np.zeros((F, B, 3, 3))
        terms = [(shape.frame, *shape.barrier_jet(p[shape.frame]), cuts_)
                 for shape, cuts_ in zip(shapes, cuts, strict=True)]
        terms += [(frame, *meshdistance.barrier_jet(entry, p[frame]), cuts_)
                  for entry, frame, cuts_ in held]
        for frame, g, grad, hess, cuts_ in terms:
            v, w1, w2 = cutoff.weights(g, c, power, cuts_)  # NaN inside: no barrier value
            value += v.sum(axis=0)
            np.add.at(d1, frame, w1[..., None] * grad)
            np.add.at(d2, frame, w2[..., None, None] * grad[..., :, None]
                      * grad[..., None, :] + w1[..., None, None] * hess)
        db = np.einsum("fbk,fbka->ba", d1, J)
        Jt = np.swapaxes(J, -1, -2)  # (F, B, n, 3)
        ddb = (Jt @ d2 @ J).sum(axis=0) + np.einsum("fbk,fbkac->bac", d1, H)
        if pairs is not None:
            kin = {name: (p[i], None, J[i], H[i]) for i, name in enumerate(frames)}
            terms = pair_barrier(pairs, kin, c, power, reach)
            value, db, ddb = value + terms[0], db + terms[1], ddb + terms[2]
        return value.reshape(batch), db.reshape(batch + (n,)), ddb.reshape(batch + (n, n))

    return beta
