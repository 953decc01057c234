"""Adaptive refinement of a Chebyshev steady solve: more nodes until the plan is resolved.

A plan on Chebyshev nodes is resolved where its trailing Chebyshev coefficients are below
:data:`TAIL_TOL` of its largest (:func:`discretise.chebyshev.tail`); a plan on too few nodes
can converge to another curve, and its tail says so.  :func:`solve_on_nodes` starts on
:data:`NODES_START` nodes and refines as the coefficients' decay asks for
(:func:`next_nodes`), up to :data:`NODES_CAP`; :class:`Spectral` is the plan it keeps.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from motionsketch_cli.discretise import chebyshev
from motionsketch_cli.discretise.chebyshev import ChebyshevGrid
from motionsketch_cli.discretise.residual import CovariantSystem
from motionsketch_cli.lagrangian import Lagrangian, Riemannian
from motionsketch_cli.model.base import Model
from motionsketch_cli.solvers.steady import DS0, SteadyResult, solve_steady

if TYPE_CHECKING:
    from motionsketch_cli.spec.settings import NativeOptions

#: The Chebyshev steady solve: the first nodes, the cap (the dense LU's cost grows like
#: (M n)^3; the car needs 64), and the largest trailing Chebyshev coefficient, relative to
#: the largest, of a resolved plan.
NODES_START, NODES_CAP = 16, 64
TAIL_TOL = 1e-5
#: An adaptive solve abandons its continuation in k as soon as a converged stage's tail
#: exceeds ABANDON * TAIL_TOL (it would not shrink at larger k) and refines from there.
ABANDON = 30.0
#: ... and ends the last stage at Newton's stage tolerance where the curve's tail already
#: exceeds SETTLE * TAIL_TOL (the finer nodes solve it to the end; the step then is ~1e-3
#: of the curve, its error ~1e-6, hence the margin): panda_obstacle refines 32 -> 40 -> 48
#: nodes at its target k, each solve to 1e-11 took 3-4 iterations.
SETTLE = 3.0
#: ... and before its first Newton stage where the warm-up's curve already has a tail over
#: WARM_ABANDON * TAIL_TOL.  That curve is not yet a geodesic and its tail a rougher
#: measure, hence the wider margin: on 16 nodes the shipped problems resolved there end
#: their warm-ups at tails up to 5.4e-4 (two_link_circular), the unicycle at 7.1e-3 (its
#: four Newton iterations at k_w on 16 nodes were thrown away at the first stage's tail,
#: 4.5e-4), the car at 3.3e-2 (its Newton at k_w then fails after 10 iterations).  Too
#: rough to predict from, too: the next nodes are 8 more (the prediction from the
#: unicycle's warm-up asked for 32 where 24 resolve it, from the car's for 40 where it
#: needs 64).
WARM_ABANDON = 200.0


def next_nodes(M: int, v: np.ndarray, tail_tol: float = TAIL_TOL) -> int:
    """How many nodes a plan with nodal values ``v`` (on M nodes) needs next: where the
    geometric decay of its Chebyshev coefficients (fitted from the third on) reaches
    ``tail_tol``, at least 8 more than M, a multiple of 8, at most NODES_CAP."""
    a = np.abs(chebyshev.coefficients(v))
    level = np.log10(np.maximum(a.max(axis=1) / max(a.max(), 1e-300), 1e-300))
    j = np.arange(2, M, dtype=float)
    slope, offset = _line(j, level[2:]) if M > 4 else (0.0, 0.0)
    needed = (np.log10(tail_tol) - offset) / slope + 3 if slope < -1e-3 else 2 * M
    return int(min(NODES_CAP, max(M + 8, 8 * np.ceil(needed / 8))))


def _line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """The least-squares line y ~ slope x + offset, in closed form (np.polyfit's fit, without
    its 70 us of scaled Vandermonde and SVD)."""
    dx = x - x.mean()
    slope = float(dx @ (y - y.mean())) / float(dx @ dx)
    return slope, float(y.mean()) - slope * float(x.mean())


@dataclass(frozen=True)
class Spectral:
    """The plan of a Chebyshev steady solve on its nodes.

    Attributes
    ----------
    t : ndarray, shape (M,)
        The Chebyshev–Gauss–Lobatto nodes on [0, 1].
    v : ndarray, shape (M, n)
        The plan's values at the nodes (the polynomial of degree M - 1 through them).
    tail : float
        Its largest trailing Chebyshev coefficient relative to its largest
        (:func:`chebyshev.tail`): how well M nodes resolve it.
    tried : tuple of int
        The node counts solved on, in order (more than one where the plan was refined).
    resolved : bool
        Whether ``tail`` is below the tolerance (else the node cap was hit, or the
        nodes given were too few).
    adaptive : bool
        Whether the node count was chosen by the tail (else given: ``solver.nodes``).
    """

    t: np.ndarray
    v: np.ndarray
    tail: float
    tried: tuple[int, ...]
    resolved: bool
    adaptive: bool = True

    @property
    def M(self) -> int:
        return len(self.t)

    @property
    def stats(self) -> dict[str, int | float | bool | str]:
        """The discretisation's facts, under the names the result file stores them by."""
        return {"discretisation": "chebyshev", "nodes": self.M,
                "nodes_tried": ",".join(map(str, self.tried)), "nodes_tail": self.tail,
                "nodes_resolved": self.resolved}

    def on(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """The plan and its velocity at ``t``, shapes (len(t), n) (or (n,) at a float),
        from the polynomial."""
        return self.polynomial(t), self.velocity(t)

    @functools.cached_property
    def polynomial(self) -> chebyshev.Polynomial:
        return chebyshev.Polynomial(self.v)

    @functools.cached_property
    def velocity(self) -> chebyshev.Polynomial:
        return self.polynomial.derivative()


def solve_on_nodes(
    model: Model,
    sketch: Callable[[np.ndarray], np.ndarray],
    *,
    k: float,
    k_start: float | None = None,
    warm_s: float = 0.0,
    lagrangian: Lagrangian | None = None,
    nodes: int | None = None,
    tail_tol: float = TAIL_TOL,
    warm_ds_max: float | None = None,
    natural: bool = False,
    warm_ds0: float = DS0,
    native: NativeOptions | None = None,
) -> tuple[SteadyResult, Spectral]:
    """The steady solve on Chebyshev nodes (:class:`discretise.chebyshev.ChebyshevGrid`),
    refined until the plan is resolved; ``native``: whether and where the grids' Jacobian
    assembler may be built in C (None: numpy).

    ``sketch(t)`` gives the initial curve at any t (ends exactly the start and the goal).
    With ``nodes`` the solve uses that many.  Otherwise it starts on NODES_START nodes and,
    while the plan's trailing Chebyshev coefficients exceed ``tail_tol`` (a plan on too few
    nodes can converge to another curve: its tail says so) or Newton fails, solves again
    on as many nodes as the coefficients' decay asks for (:func:`next_nodes`; 8 more where
    Newton failed: an unconverged curve's tail means nothing; 8 more where the warm-up's
    curve already had too large a tail: :data:`WARM_ABANDON`) -- from the
    previous polynomial by Newton at k where it converged, from the sketch with the
    warm-up where it did not -- up to NODES_CAP.  ``Spectral.resolved`` is False where
    the cap was reached first.
    """
    begin = time.perf_counter()  # the whole, grids and refinements included
    M = nodes or NODES_START
    v0 = sketch(chebyshev.nodes(M))
    ends = v0[0].copy(), v0[-1].copy()  # the nodes' first and last: t = 0 and 1

    def too_few(v: np.ndarray, margin: float = ABANDON) -> bool:  # tails keep their size in k
        return nodes is None and len(v) < NODES_CAP and chebyshev.tail(v) > margin * tail_tol

    def from_sketch(M: int, v0: np.ndarray | None = None) -> SteadyResult:
        v0 = sketch(chebyshev.nodes(M)) if v0 is None else v0
        return solve_steady(model, v0, k=k, k_start=k_start,
                            warm_s=warm_s, lagrangian=lagrangian,
                            grid=ChebyshevGrid(M, ends[0], ends[1], native), abandon=too_few,
                            warm_ds_max=warm_ds_max, natural=natural, warm_ds0=warm_ds0,
                            settle=lambda v: too_few(v, SETTLE),  # refined: no last digits
                            abandon_warm=lambda v: too_few(v, WARM_ABANDON), diagnose=False)

    result = first = from_sketch(M, v0)
    tried, iterations = [M], result.iterations
    tail = chebyshev.tail(result.v)
    while nodes is None and (not result.converged or tail > tail_tol) and M < NODES_CAP \
            and not result.interrupted:
        # the tail of a curve Newton did not converge on says nothing, a warm-up's too
        # little (WARM_ABANDON): then 8 more nodes
        finer = (next_nodes(M, result.v, tail_tol)
                 if result.converged or (result.abandoned and result.k_reached > 0)
                 else min(NODES_CAP, M + 8))
        if result.converged or result.abandoned:  # from the coarse plan, at its k
            v1 = chebyshev.resampling(M, finer) @ result.v
            again = solve_steady(model, v1, k=k, k_start=result.k_reached or result.warm_k,
                                 lagrangian=lagrangian, abandon=too_few, natural=natural,
                                 grid=ChebyshevGrid(finer, ends[0], ends[1], native),
                                 settle=lambda v: too_few(v, SETTLE), diagnose=False)
            if not (again.converged or again.abandoned):  # no way on from there
                again = from_sketch(finer)
        else:
            again = from_sketch(finer)
        iterations += again.iterations
        M, result = finer, again
        tried.append(M)
        tail = chebyshev.tail(result.v)
    resolved = tail <= tail_tol
    message = result.message
    if len(tried) > 1:
        message += f" on {M} Chebyshev nodes (tried {', '.join(map(str, tried))})"
    if result.converged and not resolved:
        message += (f"; the plan is under-resolved on {M} nodes (trailing Chebyshev "
                    f"coefficients {tail:.1e} of its largest, tolerance {tail_tol:g}"
                    + (f"; at most {NODES_CAP} nodes" if nodes is None else "") + ")")
    # the history of the first solve's warm-up, every iteration and the time of all tries:
    # the whole call's but the first warm-up's (its own entry)
    wall = time.perf_counter() - begin - first.warm_wall_time_s
    # the flow's speed at the plan kept (solve_steady's diagnostic, not timed), at its k
    kept = CovariantSystem(ChebyshevGrid(M, ends[0], ends[1], native),
                           lagrangian or Riemannian(model))
    residual = kept.flow_speed(result.v[1:-1].ravel(), result.k_reached or result.warm_k)
    result = dataclasses.replace(
        result, message=message, iterations=iterations, wall_time_s=wall, residual=residual,
        warm_steps=first.warm_steps, warm_s=first.warm_s, warm_v=first.warm_v,
        warm_k=first.warm_k, warm_wall_time_s=first.warm_wall_time_s, warm_ok=first.warm_ok)
    return result, Spectral(t=chebyshev.nodes(M), v=result.v, tail=tail, tried=tuple(tried),
                            resolved=resolved, adaptive=nodes is None)
