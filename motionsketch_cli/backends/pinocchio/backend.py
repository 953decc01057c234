"""The Pinocchio backend behind the registry: a robot from example-robot-data or a URDF, with
task constraints on its frames (:mod:`kinematic`) or its dynamics (:mod:`dynamic`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from motionsketch_cli.backends.base import Backend
from motionsketch_cli.backends.pinocchio.describe import describe
from motionsketch_cli.backends.pinocchio.dynamic import dynamics_model
from motionsketch_cli.backends.pinocchio.kinematic import robot_model
from motionsketch_cli.backends.pinocchio.spec import robot_problem
from motionsketch_cli.spec.remembered import remembering
from motionsketch_cli.spec.settings import cache_dir, reading_native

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
        """The robot problem of the file, read afresh each time (a robot's model loads in
        milliseconds); its values written as text (``-3*pi/4``) remembered across runs in
        the cache folder (:mod:`spec.remembered`: no sympy the next time), none with
        ``--no-cache``."""
        folder = cache_dir() / "values" if reading_native().folder is not None else None
        with remembering(folder):
            return robot_problem(fields, text, source)

    def build(self, problem: Problem, *, native: NativeOptions | None = None,
              lie_depth: int | None = None) -> Model:
        spec = problem.system
        if spec.dynamics:  # the state is (q, v): the dynamics' model
            places = (robot_model(spec, spec.kinematics.joint_names, spec.obstacles,
                                  problem.barrier, native)
                      if spec.obstacles or spec.self_pairs is not None else None)
            return dynamics_model(spec, problem.state_names, places, native)
        return robot_model(spec, problem.state_names, problem.obstacles, problem.barrier,
                           native, (problem.start, problem.goal))

    def describe(self, problem: Problem, model: Model) -> list[str]:
        return describe(problem)
