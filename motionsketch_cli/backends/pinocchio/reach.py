"""A barrier of finite reach (``metric.barrier.reach: R``, metres): each term of the exact
distance barrier faded out between the gaps R / 2 and R, and nothing beyond.

Every term of beta = 1 + sum c / g^p (:mod:`distance_barrier`: a frame and a world shape, a
self pair) has g = (1 + d / l)^2 - 1, d the gap (to the shape grown by its margin; between
two spheres less their reach) and l its length (the shape's least half-extent, a sphere's
radius, a pair's reach).  With a reach the term is

    c / g^p S(x),   x = (g - g_a) / (g_R - g_a),   S = 1 - x^3 (10 - 15 x + 6 x^2),

S = 1 for x <= 0 and 0 for x >= 1 (the smootherstep: S', S'' vanish at both ends, so beta
stays twice continuously differentiable), g_a = (1 + R / (2 l))^2 - 1 and g_R = (1 + R /
l)^2 - 1 the term's g at the gaps R / 2 and R.  Within R / 2 of anything the barrier is the
one without a reach, to the bit; beyond R from everything it is 1 (the metric Euclidean:
the path is straight in the joints there).  Its weights in g, with v0 = c / g^p and its
derivatives v0', v0'' (w1, w2 of :mod:`distance_barrier`),

    v = v0 S,   v' = v0' S + v0 S',   v'' = v0'' S + 2 v0' S' + v0 S''.

What it buys is speed: the C code (``distance_native.c``) skips a shape whose bounding ball
grown by R holds no frame, a pair beyond its g_R, and a frame with no term left, where
without a reach every term of every frame is evaluated at every point (1/g^2 decays as
l^2 / (4 d^2): no term is ever negligible).
"""

from __future__ import annotations

import numpy as np

from motionsketch_cli.spec.yaml import Fields

#: The longest reach a file may give (m): beyond it the barrier is the one without a reach
#: everywhere a robot goes.
MAX_REACH = 100.0


def cut(ell: np.ndarray, reach: float | None) -> np.ndarray:
    """(g_a, g_R) of terms of length ``ell`` (E,), shape (E, 2); +inf without a reach."""
    ell = np.asarray(ell, dtype=float)
    if reach is None:
        return np.full(ell.shape + (2,), np.inf)
    return np.stack([(1.0 + 0.5 * reach / ell) ** 2 - 1.0, (1.0 + reach / ell) ** 2 - 1.0],
                    axis=-1)


def weights(g: np.ndarray, c: float, power: float, cuts: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(v, dv/dg, d2v/dg2) of the terms c / g^p at g (E, B), with the cuts (E, 2) of
    :func:`cut` (None: no reach, and g of any shape); NaN where g <= 0 (inside: no barrier
    value)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        gp = np.where(g > 0, g, np.nan)
        v = c / gp**power
        w1 = -power * c / gp ** (power + 1)
        w2 = power * (power + 1) * c / gp ** (power + 2)
    if cuts is None or not np.isfinite(cuts).any():
        return v, w1, w2
    ga, gR = cuts[:, 0, None], cuts[:, 1, None]
    width = gR - ga
    x = np.clip((gp - ga) / width, 0.0, 1.0)
    y = 1.0 - x
    S = 1.0 - x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
    S1 = -30.0 * x * x * y * y / width
    S2 = -60.0 * x * y * (y - x) / width**2
    beyond = gp >= gR  # exactly nothing there (also where v0 overflows nothing)
    out = (v * S, w1 * S + v * S1, w2 * S + 2.0 * w1 * S1 + v * S2)
    return tuple(np.where(beyond, 0.0, w) for w in out)


def parse_reach(fields: Fields, barrier: dict, form: str) -> float | None:
    """``metric.barrier.reach`` (metres, at most :data:`MAX_REACH`), or None where it is not
    given; located errors otherwise, and where the form is not ``distance`` (the
    superellipses' C code, the tasks', has no reach)."""
    if "reach" not in barrier:
        return None
    reach = fields.number(barrier["reach"], "metric.barrier.reach", positive=True)
    if not reach <= MAX_REACH:
        raise fields.error("metric.barrier.reach", f"expected a reach of at most {MAX_REACH:g} "
                           f"m, got {reach:g}")
    if form != "distance":
        raise fields.error("metric.barrier.reach", "a reach needs the exact distances: add "
                           "`form: distance` to `metric.barrier`")
    return reach
