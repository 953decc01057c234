"""Self-collision between the robot's link spheres (issue 31, deliverable 3).

Every pair of spheres on different links is kept apart, except the pairs of links that

* the robot's SRDF disables (``<disable_collisions link1=.. link2=.. reason=../>``: the one
  example-robot-data ships, ``robot.srdf: FILE``, or the ``.srdf`` of the URDF's stem
  beside it), read with expat, no DTD and no entity (:func:`srdf_disabled`);
* are *adjacent*: their bodies carried by the same joint, or by a joint and its parent, in
  the model as it moves (locked joints removed: links they join are rigidly attached);
* a MoveIt scene's ``allowed_collision_matrix`` allows (:func:`spec.scene.allowed_pairs`);
* are *always* in collision: their spheres overlap (within the margin) in every one of
  :data:`SAMPLES` configurations drawn uniformly within the joint limits with a fixed seed
  (locked joints at their values), as MoveIt's setup assistant marks "always in collision"
  (a sphere model often overlaps two links a joint apart on its axis).

A checked pair (a, b) of radii r_a, r_b adds c / g^p to the conformal barrier, with

    g = |p_a - p_b|^2 / (r_a + r_b + margin)^2 - 1,

and its clearance is |p_a - p_b| - r_a - r_b.  The pairs are index arrays over the spheres'
frames (:class:`SelfPairs`), so that the barrier and the clearance are a few array
operations over all pairs at once (:func:`pair_barrier`).
"""

from __future__ import annotations

import itertools
import xml.parsers.expat
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio import reach as cutoff

#: Configurations sampled to find the link pairs always in collision, and their seed.
SAMPLES, SEED = 1000, 0
#: The samples that try every candidate link pair first (:func:`self_pairs`).
FIRST = 50
#: The largest SRDF read (the Panda's is 4 KiB).
SRDF_BYTES = 1024 * 1024
#: The reasons a link pair is not checked, in the order ``msketch check`` names them.
REASONS = ("srdf", "adjacent", "always", "scene")
#: Where a joint has no limits (continuous), the samples' range.
UNLIMITED = np.pi


class SrdfError(ValueError):
    """An SRDF that cannot be read (one line)."""


def srdf_disabled(text: str) -> set[frozenset[str]]:
    """The link pairs an SRDF's ``<disable_collisions>`` elements disable; expat only, a
    DTD or an entity refused (as for a URDF, :mod:`urdf`)."""
    pairs: set[frozenset[str]] = set()

    def refuse(*_: object) -> None:
        raise SrdfError("a <!DOCTYPE> or an entity is not read: remove it")

    def start(tag: str, attrs: dict[str, str]) -> None:
        if tag == "disable_collisions":
            a, b = attrs.get("link1"), attrs.get("link2")
            if not a or not b:
                raise SrdfError("<disable_collisions> needs link1 and link2")
            pairs.add(frozenset((a, b)))

    parser = xml.parsers.expat.ParserCreate()
    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    parser.StartElementHandler = start
    try:
        parser.Parse(text, True)
    except xml.parsers.expat.ExpatError as exc:
        raise SrdfError(f"is not well-formed XML ({xml.parsers.expat.errors.messages[exc.code]}"
                        f" at line {exc.lineno})") from None
    except RecursionError:
        raise SrdfError("elements nested too deep") from None
    return pairs


@dataclass(frozen=True, eq=False)
class SelfPairs:
    """The sphere pairs checked against each other.

    ``frames`` are the spheres' frames involved, ``a`` and ``b`` (K,) index them per pair,
    ``reach`` (K,) is r_a + r_b + margin (the barrier's), ``radii`` (K,) r_a + r_b (the
    clearance's); ``checked`` the link pairs checked and ``excluded`` those not, each with
    its reasons (:data:`REASONS`)."""

    frames: tuple[str, ...]
    a: np.ndarray
    b: np.ndarray
    reach: np.ndarray
    radii: np.ndarray
    margin: float
    checked: tuple[tuple[str, str], ...]
    excluded: tuple[tuple[str, str, tuple[str, ...]], ...]
    srdf: str | None = None
    labels: np.ndarray = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.a)

    def gaps(self, positions: np.ndarray) -> np.ndarray:
        """Each pair's clearance |p_a - p_b| - r_a - r_b from the frames' ``positions``
        (len(frames), ..., 3), shape (K, ...)."""
        d = positions[self.a] - positions[self.b]
        return np.linalg.norm(d, axis=-1) - self.radii.reshape((-1,) + (1,) * (d.ndim - 2))

    def clearance(self, kinematics: Any, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the least clearance over the pairs (...), the worst pair's label (...)) at joint
        values x (..., n); the spheres placed by :meth:`Kinematics.origins`."""
        x = np.asarray(x, dtype=float)
        batch = x.shape[:-1]
        if not np.isfinite(x).all() or not len(self):
            return np.full(batch, np.nan if len(self) else np.inf), np.full(batch, "")
        gaps = self.gaps(kinematics.origins(x.reshape(-1, x.shape[-1]), self.frames))
        worst = np.argmin(gaps, axis=0)
        return (gaps[worst, np.arange(gaps.shape[1])].reshape(batch),
                self.labels[worst].reshape(batch))

    def describe(self) -> list[str]:
        """``msketch check``'s lines: the counts, then every excluded link pair with why."""
        count = {r: sum(r in why for *_, why in self.excluded) for r in REASONS}
        source = f" (SRDF {self.srdf})" if self.srdf else " (no SRDF)"
        lines = [f"self-collision: {len(self)} sphere pairs on {len(self.checked)} link pairs "
                 f"checked, margin {self.margin:g}; {len(self.excluded)} link pairs excluded"
                 f"{source}: " + ", ".join(f"{count[r]} {r}" for r in REASONS)]
        lines += [f"  not checked: {a} – {b} ({', '.join(why)})" for a, b, why in self.excluded]
        return lines


def self_pairs(body: Any, kinematics: Any, disabled: set[frozenset[str]], margin: float = 0.0,
               srdf: str | None = None, allowed: frozenset[frozenset[str]] = frozenset()
               ) -> SelfPairs:
    """The :class:`SelfPairs` of the collision ``body`` (:class:`collision.Body`) on the
    (reduced) ``kinematics``, the SRDF's ``disabled`` link pairs left out, the adjacent and
    the always-colliding ones too (the module docstring)."""
    by_link: dict[str, list[int]] = {}
    for i, sphere in enumerate(body.spheres):
        by_link.setdefault(sphere.link, []).append(i)
    joint = {link: kinematics.link_joint(link) for link in by_link}
    excluded: dict[tuple[str, str], list[str]] = {}
    candidates = []
    for la, lb in itertools.combinations(by_link, 2):
        why = []
        if frozenset((la, lb)) in disabled:
            why.append("srdf")
        if frozenset((la, lb)) in allowed:
            why.append("scene")
        ja, jb = joint[la], joint[lb]
        if ja == jb or kinematics.parent_joint(ja) == jb or kinematics.parent_joint(jb) == ja:
            why.append("adjacent")
        if why:
            excluded[(la, lb)] = why
        else:
            candidates.append((la, lb))
    radius = np.array([s.radius for s in body.spheres])
    if candidates:  # always in collision: every sample has a pair of theirs within reach
        samples = _samples(kinematics)
        always = candidates
        # the first FIRST samples rule out most link pairs; the rest see all (the same answer)
        for X in (samples[:FIRST], samples):
            always = [pair for pair, inside in zip(always, _overlap(
                always, by_link, body, kinematics, X, radius, margin), strict=True)
                if inside]
        excluded.update({pair: ["always"] for pair in always})
        candidates = [pair for pair in candidates if pair not in excluded]
    a, b = _sphere_pairs(candidates, by_link)
    used = sorted(set(a) | set(b))
    at = {s: k for k, s in enumerate(used)}
    frames = tuple(body.frames[s] for s in used)
    labels = np.array([f"{body.frames[i]} – {body.frames[j]}" for i, j in zip(a, b, strict=True)]
                      or [""])
    return SelfPairs(
        frames=frames, a=np.array([at[s] for s in a], dtype=np.intp),
        b=np.array([at[s] for s in b], dtype=np.intp), reach=radius[a] + radius[b] + margin,
        radii=radius[a] + radius[b], margin=margin, checked=tuple(candidates),
        excluded=tuple((la, lb, tuple(why)) for (la, lb), why in excluded.items()),
        srdf=srdf, labels=labels)


def _overlap(links: list[tuple[str, str]], by_link: dict[str, list[int]], body: Any,
             kinematics: Any, X: np.ndarray, radius: np.ndarray, margin: float) -> list[bool]:
    """For each link pair, whether at every configuration of ``X`` some pair of their
    spheres lies within r_a + r_b + margin of each other."""
    if not links:
        return []
    a, b = _sphere_pairs(links, by_link)
    used = sorted(set(a.tolist()) | set(b.tolist()))
    at = np.zeros(len(body.frames), dtype=np.intp)
    at[used] = np.arange(len(used))
    positions = kinematics.origins(X, tuple(body.frames[s] for s in used))
    d = np.linalg.norm(positions[at[a]] - positions[at[b]], axis=-1)
    inside = d <= (radius[a] + radius[b] + margin)[:, None]  # (K, samples)
    sizes = [len(by_link[la]) * len(by_link[lb]) for la, lb in links]
    return [bool(block.any(axis=0).all())
            for block in np.split(inside, np.cumsum(sizes)[:-1])]


def _sphere_pairs(links: list[tuple[str, str]], by_link: dict[str, list[int]]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(a, b): every pair of spheres of each link pair, link pair after link pair."""
    found = [(i, j) for la, lb in links for i in by_link[la] for j in by_link[lb]]
    if not found:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    a, b = (np.array(v, dtype=np.intp) for v in zip(*found, strict=True))
    return a, b


def _samples(kinematics: Any) -> np.ndarray:
    """:data:`SAMPLES` configurations uniform within the joint limits (a continuous joint's:
    [-pi, pi]), seed :data:`SEED`."""
    lower = np.where(np.isfinite(kinematics.lower), kinematics.lower, -UNLIMITED)
    upper = np.where(np.isfinite(kinematics.upper), kinematics.upper, UNLIMITED)
    rng = np.random.default_rng(SEED)
    return lower + (upper - lower) * rng.random((SAMPLES, len(lower)))


def pair_barrier(pairs: SelfPairs, kin: dict[str, tuple[np.ndarray, ...]], c: float,
                 power: float, reach: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pairs' share of beta = 1 + sum c / g^p and its first and second derivatives at
    B points, from the frames' jets ``kin`` ({frame: (p (B, 3), R, J (B, 6, n), H (B, 6, n,
    n))}, :meth:`Kinematics.frames` at order 1), by the chain rule through both frames:

        d = p_a - p_b,  g = s |d|^2 - 1,  s = 1 / (r_a + r_b + margin)^2,
        dg = 2 s d . (J_a - J_b),
        ddg = 2 s ((J_a - J_b)^T (J_a - J_b) + d . (H_a - H_b)).

    Shapes (B,), (B, n), (B, n, n); NaN where a pair is inside (g <= 0).  With a ``reach``
    each term fades out between the gaps reach / 2 and reach (:mod:`reach`)."""
    P = np.stack([kin[f][0] for f in pairs.frames])  # (F, B, 3)
    J = np.stack([kin[f][2][:, :3] for f in pairs.frames])  # (F, B, 3, n)
    H = np.stack([kin[f][3][:, :3] for f in pairs.frames])  # (F, B, 3, n, n)
    s = 1.0 / pairs.reach**2
    d = P[pairs.a] - P[pairs.b]  # (K, B, 3)
    dJ = J[pairs.a] - J[pairs.b]  # (K, B, 3, n)
    g = s[:, None] * np.einsum("kbi,kbi->kb", d, d) - 1.0
    dg = 2 * s[:, None, None] * np.einsum("kbi,kbia->kba", d, dJ)
    v, w1, w2 = cutoff.weights(g, c, power, cutoff.cut(pairs.reach, reach))  # (K, B)
    b = v.sum(axis=0)
    db = np.einsum("kb,kba->ba", w1, dg)
    # the sums over pairs as batched products over the points (einsum's loops: 5x slower)
    dgT = dg.transpose(1, 0, 2)  # (B, K, n)
    ddb = np.swapaxes(w2.T[:, :, None] * dgT, 1, 2) @ dgT
    M = dJ.transpose(1, 0, 2, 3).reshape(len(g[0]), -1, dJ.shape[-1])  # (B, 3K, n)
    weight = np.repeat((2 * s[:, None] * w1).T, 3, axis=1)  # (B, 3K)
    ddb += np.swapaxes(weight[:, :, None] * M, 1, 2) @ M
    # the Hessians' term, sum_k w1 2 s d_k . (H_a - H_b), gathered per frame first
    incidence = np.zeros((len(pairs), len(pairs.frames)))
    incidence[np.arange(len(pairs)), pairs.a] += 1.0
    incidence[np.arange(len(pairs)), pairs.b] -= 1.0
    W = np.einsum("kf,kbi->fbi", incidence, (2 * s[:, None] * w1)[:, :, None] * d)
    ddb += np.einsum("fbi,fbiac->bac", W, H)
    return b, db, ddb
