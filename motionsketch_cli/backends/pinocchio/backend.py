"""The Pinocchio backend behind the registry: a robot from example-robot-data or a URDF, with
task constraints on its frames (:mod:`kinematic`) or its dynamics (:mod:`dynamic`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from motionsketch_cli.backends.base import Backend
from motionsketch_cli.backends.pinocchio.describe import describe
from motionsketch_cli.backends.pinocchio.dynamic import dynamics_model
from motionsketch_cli.backends.pinocchio.kinematic import robot_model
from motionsketch_cli.backends.pinocchio.spec import robot_problem

if TYPE_CHECKING:
    from motionsketch_cli.model.base import Model
    from motionsketch_cli.spec.problem import Problem
    from motionsketch_cli.spec.settings import NativeOptions
    from motionsketch_cli.spec.yaml import Fields


class PinocchioBackend(Backend):
    """Robots through Pinocchio (the ``robots`` extra); a model loads in milliseconds, so
    none is cached."""

    name = "pinocchio"
    sections = ("robot",)
    requires = ("pinocchio", "example_robot_data")
    extra = "robots"

    def parse(self, fields: Fields, text: str, source: str) -> Problem:
        return robot_problem(fields, text, source)

    def build(self, problem: Problem, *, native: NativeOptions | None = None,
              lie_depth: int | None = None) -> Model:
        spec = problem.system
        if spec.dynamics:  # the state is (q, v): the dynamics' model
            return dynamics_model(spec, problem.state_names)
        return robot_model(spec, problem.state_names, problem.obstacles, problem.barrier,
                           native, (problem.start, problem.goal))

    def describe(self, problem: Problem, model: Model) -> list[str]:
        return describe(problem)
