"""Solution: the value one solve returns -- its plan, its flow (or warm-up), its steady solve,
its controls and their landing, its status, message and stats.  No orchestration here
(:mod:`pipeline` makes it); the store writes it (:mod:`io.store`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from motionsketch_cli.controls.follow import Controls
from motionsketch_cli.controls.landing import Correction
from motionsketch_cli.controls.timing import Trajectory
from motionsketch_cli.model.base import Model
from motionsketch_cli.solvers.adaptive import Spectral
from motionsketch_cli.solvers.flow import FlowResult
from motionsketch_cli.solvers.steady import SteadyResult
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.spec.settings import Settings
from motionsketch_cli.status import Status, combine
from motionsketch_cli.systems import ControlSystem


@dataclass(frozen=True)
class Solution:
    """Everything one solve produced.

    Attributes
    ----------
    problem : Problem
    model : Model
        The problem's geometry as the stages saw it (generated code, a robot).
    settings : Settings
        What the solve was asked for, resolved (k, the grid, the method, options).
    flow : FlowResult
        The GHF history (for ``steady``, the warm-up flow); ``flow.status`` says
        whether it reached its s_max.
    controls : Controls
        Controls of the plan, the followed path and the error table.
    steady : SteadyResult or None
        The Newton solve of ``steady`` and ``auto``.
    correction : Correction or None
        Controls landed exactly on the goal (``solver.correct``).
    corrected : Controls or None
        The corrected controls, their followed path and error table.
    system : ControlSystem
        What the controls drive (fields, or the projector).
    terms : str
        How the geodesic terms were evaluated: ``native`` (compiled C, :mod:`native`) or
        ``numpy``.
    """

    problem: Problem
    model: Model
    settings: Settings
    flow: FlowResult
    controls: Controls
    system: ControlSystem
    steady: SteadyResult | None = None
    correction: Correction | None = None
    corrected: Controls | None = None
    spectral: Spectral | None = None
    terms: str = "numpy"
    #: The delivered path timed under the problem's ``timing`` (:mod:`controls.timing`),
    #: or None; and why it could not be timed ("" where it was, or was not asked).
    trajectory: Trajectory | None = None
    untimed: str = ""
    #: Why the solve stopped after its plan ("" where it did not): Ctrl-C or SIGTERM while
    #: the controls were followed or landed, what it had computed kept (:func:`pipeline.solve`).
    interrupted: str = ""
    #: Where the descent's solve did not finish and the warm-up route's was solved after it
    #: (``solver.fallback``): what the descent's ended with, and its time.
    fallback: str = ""
    fallback_time_s: float = 0.0

    @property
    def compiled(self) -> Model:
        """The model (its name before the families of issue 29; kept for one release)."""
        return self.model

    @property
    def method(self) -> str:
        return self.settings.method

    @property
    def path(self) -> np.ndarray:
        """The plan on the grid t: the Newton solution where it converged (a Chebyshev
        solve's polynomial evaluated there), else the flow's last curve."""
        if self.steady is not None and self.steady.converged:
            if self.spectral is not None:
                return self.spectral.on(self.flow.t)[0]
            return self.steady.v
        return self.flow.path

    @property
    def status(self) -> Status:
        """The solve's status from its stages' (the table of :mod:`status`)."""
        if self.interrupted:
            return Status.INTERRUPTED
        return combine(self.method, self.flow.status,
                       None if self.steady is None else self.steady.status,
                       # under-resolved where the adaptive nodes reached their cap; nodes
                       # given by the user are their choice (the message gives the tail)
                       self.spectral is None or self.spectral.resolved
                       or not self.spectral.adaptive,
                       collides=self.clearance < 0,
                       missed=not self.final_state_error <= self.settings.tolerance
                       or self.unvouched,
                       out_of_limits=(self.limit_excess > self.settings.tolerance
                                      or self.control_excess > self.settings.tolerance),
                       untimed=bool(self.untimed))

    @property
    def delivered(self) -> Controls | None:
        """The controls the robot is given: the landed ones, else the GHF controls (None
        before the controls are integrated)."""
        return self.corrected or self.controls

    @property
    def clearance(self) -> float:
        """The least clearance to the obstacles of the :attr:`delivered` path (+inf without
        obstacles, or before the controls are integrated)."""
        delivered = self.delivered
        return float(delivered.errors.min_clearance) if delivered is not None else np.inf

    @property
    def limit_excess(self) -> float:
        """How far the :attr:`delivered` path leaves the states' limits (0 within them, or
        for a model without limits, or before the controls are integrated)."""
        delivered = self.delivered
        return _measured(None if delivered is None else delivered.errors.max_limit_excess)

    @property
    def control_excess(self) -> float:
        """How far the :attr:`delivered` controls leave their limits (a robot's torque
        limits; 0 within them, without limits, or before the controls are integrated)."""
        delivered = self.delivered
        return _measured(None if delivered is None else delivered.errors.max_control_excess)

    @property
    def final_state_error(self) -> float:
        """|x(T) - goal| of the :attr:`delivered` path; +inf before the controls are
        integrated, or where their path is not finite."""
        delivered = self.delivered
        error = np.inf if delivered is None else float(delivered.errors.final_state_error)
        return error if np.isfinite(error) else np.inf

    @property
    def unvouched(self) -> bool:
        """Whether the :attr:`delivered` path's replay cannot vouch for its end within the
        tolerance: its estimated error (at least what rounding, amplified along an unstable
        open-loop path, does to it: :func:`controls.follow.rounding_floor`) is beyond it."""
        delivered = self.delivered
        error = None if delivered is None else delivered.errors.integration_error
        return error is not None and float(error) > self.settings.tolerance

    @property
    def message(self) -> str:
        text = self._stages_message
        if self.fallback:
            text = f"{self.fallback}; {text}"
        if self.interrupted:
            return f"{text}; {self.interrupted}"
        which = "landed" if self.corrected is not None else "GHF"
        if self.clearance < 0:
            text += (f"; the {which} controls drive the path {-self.clearance:.3g} into an "
                     "obstacle (min_clearance < 0)")
        elif self.limit_excess > self.settings.tolerance:
            text += (f"; the {which} controls drive the path {self.limit_excess:.3g} beyond a "
                     f"joint's limits (tolerance {self.settings.tolerance:.3g})")
        elif self.control_excess > self.settings.tolerance:
            text += (f"; the {which} controls exceed a joint's torque limit by "
                     f"{self.control_excess:.3g} (tolerance {self.settings.tolerance:.3g})")
        elif not self.final_state_error <= self.settings.tolerance and self.controls is not None:
            text += (f"; the {which} controls' path ends {self.final_state_error:.3g} from the "
                     f"goal, beyond the tolerance {self.settings.tolerance:.3g} "
                     "(solver.tolerance)")
        elif self.unvouched and self.controls is not None:
            text += (f"; the {which} controls' path ends {self.final_state_error:.3g} from the "
                     f"goal, but its replay's estimated error "
                     f"{float(self.delivered.errors.integration_error):.3g} is beyond the "
                     f"tolerance {self.settings.tolerance:.3g} (solver.tolerance): no replay "
                     "in float64 vouches for it (see the correction's message)")
        elif self.untimed:
            text += f"; not timed: {self.untimed}"
        return text

    @property
    def _stages_message(self) -> str:
        if self.steady is None:
            return self.flow.message
        warm = "descent's" if self.steady.descent else "warm-up flow's"
        if self.method != "auto" and not self.steady.converged:
            return f"{self.steady.message}; the plan is the {warm} last curve"
        if self.steady.descent:  # its message tells the descent's steps already
            return self.steady.message
        return f"{self.flow.message}; {self.steady.message}"

    @property
    def wall_time_s(self) -> float:
        """The solve alone: the flow, the Newton iterations and the correction (and a
        fallback's first route's)."""
        return (self.flow.wall_time_s + (self.steady.wall_time_s if self.steady else 0.0)
                + (self.correction.wall_time_s if self.correction else 0.0)
                + self.fallback_time_s)

    @property
    def stats(self) -> dict[str, Any]:
        """Every stage's counts and times, under the names the result file stores."""
        out: dict[str, Any] = dict(self.flow.stats)
        for stage in (self.steady, self.correction, self.spectral):
            if stage is not None:
                out.update(stage.stats)
        if self.steady is not None and self.spectral is None:
            out["discretisation"] = "differences"
        out["geodesic_terms"] = self.terms
        return out


def _measured(excess: float | None) -> float:
    """An excess over limits as the status reads it: 0 where it was not measured (no limits,
    no controls yet) or is not finite (a path that left the numbers, reported as such)."""
    return 0.0 if excess is None or not np.isfinite(excess) else float(excess)
