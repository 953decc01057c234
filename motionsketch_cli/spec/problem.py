"""The problem as asked: :class:`Problem`, a validated problem file's numbers (numbers only).

A backend reads its own sections of the file into a spec of its own (the symbolic
backend's expressions, a robot's model and tasks: ``Problem.system``, opaque here) and the
sections every backend shares into this value: the states, the start and the goal, k, the
metric's form, the sketch (as numpy code, :class:`sketch.Sketch`), the obstacles and their
barrier, the horizon, the solver settings, and where every field sits in the file.
:meth:`Problem.to_dict` and :meth:`Problem.from_dict` are the one serialisation of those
numbers (the compile cache's).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from motionsketch_cli.spec.obstacles import FrameObstacle, Obstacle
from motionsketch_cli.spec.sections import BARRIER_C, BARRIER_P
from motionsketch_cli.spec.sketch import Sketch
from motionsketch_cli.spec.solver import SolverSettings
from motionsketch_cli.spec.timing import Timing

#: The metric's forms: seed G = F D F^T (eq. 8), energy G = F^-T D F^-1, projector G = k Q + P.
METRIC_FORMS = ("seed", "energy", "projector")
#: Why a system with drift takes no other metric form.
DRIFT_FORM = ("a system with drift uses the energy form G = F^-T D F^-1 (its action is "
              "k |a_c|^2 + |u|^2): give `form: energy` or none")


@dataclass(frozen=True)
class Problem:
    """A validated motion-planning problem (its numbers; see the module docstring).

    Attributes
    ----------
    name, description : str
    state_names : tuple of str, length n
    k : float
        Penalty on inadmissible directions, D = diag(k..k, 1..1) (eq. 8): the file's
        (the one solved at is :attr:`settings.Settings.k`).
    form : str
        The metric's form (:data:`METRIC_FORMS`).
    start, goal : ndarray, shape (n,)
    solver : SolverSettings
        The file's ``solver:`` block over its kind's defaults.
    sketch : Sketch
        The initial curve v(t, 0) with any ``perturb`` applied, in t in [0, 1]: the
        fraction of the ``horizon`` (the file's sketch is in the time t in [0, T]).
    obstacles : tuple of Obstacle or FrameObstacle
    barrier : (float, float)
        (c, p) of the barrier b_j = c / g_j^p.
    horizon : float
        The final time T.
    drifting : bool
        Whether the system has drift (xdot = f0 + F_d u).
    backend : str
        The backend whose sections the file has (:mod:`backends`).
    system : object or None
        That backend's spec of the file's own sections (None for a problem restored from
        the compile cache: its compiled code stands in for them).
    source, text, lines
        The file, its text and the 1-based line of every field (``lines["metric.k"]``).
    """

    name: str
    description: str
    state_names: tuple[str, ...]
    k: float
    form: str
    start: np.ndarray
    goal: np.ndarray
    solver: SolverSettings
    sketch: Sketch
    obstacles: tuple[Obstacle | FrameObstacle, ...] = ()
    barrier: tuple[float, float] = (BARRIER_C, BARRIER_P)
    horizon: float = 1.0
    drifting: bool = False
    backend: str = "symbolic"
    system: Any = field(default=None, compare=False, repr=False)
    source: str = "<string>"
    text: str = ""
    lines: Mapping[str, int] = field(default_factory=dict, repr=False)
    #: The limits the plan is timed under (:mod:`spec.timing`), or None: no timing.
    timing: Timing | None = field(default=None, compare=False)

    @property
    def n(self) -> int:
        return len(self.state_names)

    def line_of(self, field_path: str) -> int | None:
        """The YAML line of ``field_path`` (e.g. ``vector_fields.w1``), if known."""
        return self.lines.get(field_path)

    def to_dict(self) -> dict[str, Any]:
        """The problem's numbers as plain data (the compile cache's entry); not its system
        spec, and only obstacles in the state's coordinates."""
        if any(isinstance(o, FrameObstacle) for o in self.obstacles):
            raise ValueError("a robot's obstacles are kept from its frames: not serialised")
        return {
            "name": self.name, "description": self.description,
            "state_names": list(self.state_names), "k": self.k, "form": self.form,
            "start": [float(v) for v in self.start], "goal": [float(v) for v in self.goal],
            "solver": dataclasses.asdict(self.solver), "sketch": self.sketch.to_dict(),
            "obstacles": [_plain(o.to_dict()) for o in self.obstacles],
            "barrier": list(self.barrier), "horizon": self.horizon, "drifting": self.drifting,
            "backend": self.backend, "lines": dict(self.lines),
            "timing": None if self.timing is None else self.timing.to_dict(),
        }

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], *, text: str, source: str) -> Problem:
        """The problem of :meth:`to_dict`'s ``values`` (from the file ``source`` of ``text``);
        raises ValueError (or KeyError, TypeError) for values that do not describe one."""
        names = tuple(str(name) for name in values["state_names"])
        start = np.array(values["start"], dtype=float)
        goal = np.array(values["goal"], dtype=float)
        if start.shape != (len(names),) or goal.shape != (len(names),):
            raise ValueError("its start or goal does not match its state")
        return cls(
            name=str(values["name"]), description=str(values["description"]),
            state_names=names, k=float(values["k"]), form=str(values["form"]), start=start,
            goal=goal, solver=SolverSettings(**values["solver"]),
            sketch=Sketch.from_dict(values["sketch"]),
            obstacles=tuple(Obstacle.from_dict(o, names) for o in values["obstacles"]),
            barrier=tuple(map(float, values["barrier"])), horizon=float(values["horizon"]),
            drifting=bool(values["drifting"]), backend=str(values["backend"]),
            source=source, text=text, lines={str(k): int(v) for k, v in values["lines"].items()},
            timing=Timing.from_dict(values.get("timing")),
        )


def _plain(values: dict[str, Any]) -> dict[str, Any]:
    """Arrays as lists (JSON)."""
    return {key: value.tolist() if isinstance(value, np.ndarray) else value
            for key, value in values.items()}
