"""One status vocabulary for every stage, how stage results combine, and the exit codes.

Every stage result (:class:`solvers.flow.FlowResult`, :class:`solvers.steady.SteadyResult`,
:class:`controls.landing.Correction`, :class:`pipeline.Solution`) carries a
:class:`Status`, a one-line ``message`` and a ``stats`` mapping of counts and
wall times that :mod:`io.store` writes under ``solver/`` as they are named.
Model: diffrax's ``RESULTS``, scipy's ``OdeResult.status``.

How a solve's status follows from its stages (:func:`combine`)::

    method  flow / warm-up         Newton (steady solve)        solve's status
    ------  ---------------------  ---------------------------  -----------------------
    flow    S                      (none)                       S
    steady  (any)                  interrupted                  interrupted
    steady  stationary             (any but interrupted)        stationary
    steady  finished or stalled    finished                     finished
    steady  finished or stalled    newton_failed                newton_failed
    auto    S != finished          (not run)                    S
    auto    finished               finished                     finished (the polished curve)
    auto    finished               newton_failed                finished (the flow's curve;
                                                                the message says the polish
                                                                failed)
    auto    finished               interrupted                  interrupted
    (any)   interrupted after the plan, while its controls were  interrupted (the plan and
            followed or landed                                   the GHF controls kept)
    (any)   finished, but the delivered path enters an obstacle  collides
    (any)   finished, but the delivered path leaves a joint's     out_of_limits
            limits by more than ``solver.tolerance``
    (any)   finished, but the delivered path ends farther from   missed
            the goal than ``solver.tolerance``
    (any)   finished, but the delivered path cannot be timed     untimed
            under the file's ``timing`` limits

The delivered path is the followed one of the landed controls (of the GHF controls where
no landing ran): a plan that keeps clear can still be followed into an obstacle.
A steady solve's warm-up may stop short of ``warm_s`` (``stalled``) and Newton
still converge from where it got: the solve is then finished.  On Chebyshev nodes a
finished steady solve whose plan stays under-resolved on the most nodes the adaptive
choice allows is ``under_resolved`` (:func:`solvers.adaptive.solve_on_nodes`); with the nodes given
(``solver.nodes``) the message gives the tail instead.  The exit code of
``msketch solve`` follows from the solve's status (:func:`exit_code`).
"""

from __future__ import annotations

from enum import Enum


class Status(str, Enum):
    """What became of a stage; the value is the name stored in result files."""

    FINISHED = "finished"
    STATIONARY = "stationary"
    DIVERGED = "diverged"
    RANK_LOST = "rank_lost"
    INTEGRATOR_FAILED = "integrator_failed"
    STALLED = "stalled"
    NEWTON_FAILED = "newton_failed"
    UNDER_RESOLVED = "under_resolved"
    COLLIDES = "collides"
    MISSED = "missed"
    OUT_OF_LIMITS = "out_of_limits"
    UNTIMED = "untimed"
    INTERRUPTED = "interrupted"

    def __str__(self) -> str:
        return self.value

    @property
    def meaning(self) -> str:
        """One line: what the status means."""
        return MEANINGS[self]

    @property
    def ok(self) -> bool:
        return self is Status.FINISHED


MEANINGS = {
    Status.FINISHED: "the stage reached its end (s_max for the flow, convergence at k for "
                     "Newton, the goal for the landing)",
    Status.STATIONARY: "the flow does not move the sketch, which is not admissible: a "
                       "stationary point of the GHF",
    Status.DIVERGED: "the curve grew without bound or became non-finite",
    Status.RANK_LOST: "F (or F_c) lost rank along the curve: the metric became singular",
    Status.INTEGRATOR_FAILED: "the implicit integrator in s could not take a step",
    Status.STALLED: "the stage ran out of steps (max_steps, or a warm-up short of warm_s)",
    Status.NEWTON_FAILED: "Newton (with continuation in k) did not converge at the target k",
    Status.UNDER_RESOLVED: "the plan converged, but on the most Chebyshev nodes allowed its "
                           "trailing coefficients are still above the tolerance",
    Status.COLLIDES: "the solve finished, but the path its controls drive passes through "
                     "an obstacle (min_clearance < 0): no safe plan",
    Status.MISSED: "the solve finished, but the path its controls drive ends farther from "
                   "the goal than solver.tolerance: no plan that reaches it",
    Status.OUT_OF_LIMITS: "the solve finished, but the path its controls drive leaves a "
                          "state's limits (a robot's joint limits), or the controls their "
                          "own (its torque limits), by more than solver.tolerance: no plan "
                          "within them",
    Status.UNTIMED: "the solve delivered, but its path could not be timed under the file's "
                    "`timing` limits (no trajectory/ is written)",
    Status.INTERRUPTED: "Ctrl-C or SIGTERM stopped the stage; what was computed is kept",
}


def combine(method: str, flow: Status, newton: Status | None,
            resolved: bool = True, collides: bool = False, missed: bool = False,
            out_of_limits: bool = False, untimed: bool = False) -> Status:
    """The status of a solve by ``method`` from its flow's (or warm-up's) and its Newton
    solve's statuses, whether a Chebyshev plan is ``resolved``, whether the delivered
    path ``collides`` with an obstacle, leaves its limits (``out_of_limits``) and whether it
    ``missed`` the goal, and whether a path that delivered could not be timed (``untimed``):
    the table of the module docstring (an obstacle entered first: it is the graver, then the
    limits)."""
    status = _combine(method, flow, newton, resolved)
    if status is not Status.FINISHED:
        return status
    if collides:
        return Status.COLLIDES
    if out_of_limits:
        return Status.OUT_OF_LIMITS
    if missed:
        return Status.MISSED
    return Status.UNTIMED if untimed else status


def _combine(method: str, flow: Status, newton: Status | None, resolved: bool) -> Status:
    if method == "flow" or newton is None:
        return flow
    if newton is Status.INTERRUPTED:
        return Status.INTERRUPTED
    if method == "steady":
        if flow is Status.STATIONARY:
            return Status.STATIONARY
        if newton is not Status.FINISHED:
            return Status.NEWTON_FAILED
        return Status.FINISHED if resolved else Status.UNDER_RESOLVED
    return flow  # auto: the polish only refines a finished flow


def exit_code(status: Status, interrupted_code: int = 130) -> int:
    """``msketch solve``'s exit code: 0 finished, 1 did not deliver (the result is written),
    ``interrupted_code`` (128 + the signal: 130, 143) interrupted."""
    if status is Status.FINISHED:
        return 0
    return interrupted_code if status is Status.INTERRUPTED else 1
