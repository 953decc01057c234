"""A robot from Pinocchio as a :class:`model.Model`: the tasks are its holonomic constraints.

The state is the unlocked joints' values q; the constraints are the task equations
c(q) = 0 (:mod:`robots.tasks`), so F_c = dc/dq^T and the metric is the basis-free
G = k Q + P (:mod:`projector`), which needs F_c's jet alone.  Where the jets come from:

* F_c, dF_c and ddF_c (orders 0, 1 and 2: the Newton matrix needs the third derivatives of
  the tasks) exact, from the frames' Jacobians alone through the joints' twists
  (:mod:`robots.twists`, :func:`robots.tasks.evaluate`): one Pinocchio Jacobian per
  configuration, no kinematic Hessian and no differences.

The controls are the joint velocities u = P(q) v_t (:class:`systems.Projected`), the
followed path integrates qdot = P(q) u(t) and stays on the tasks by construction.
Everything downstream (flow, steady solve, landing, error table, HDF5) is that of the
symbolic problems: :class:`RobotModel` is a :class:`compiled.CompiledProblem` whose
geometry is computed here instead of by generated code.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from motionsketch_cli.backends.pinocchio.tasks import Equation, TaskGroup, evaluate, task_groups
from motionsketch_cli.backends.symbolic.generated import CompiledProblem


@dataclass(frozen=True)
class RobotModel(CompiledProblem):
    """A Pinocchio robot with task constraints (see the module docstring)."""

    max_order: ClassVar[int] = 2

    kinematics: Any = field(default=None, repr=False, compare=False)
    equations: tuple[Equation, ...] = ()
    frame_names: tuple[str, ...] = ()
    sketch_values: Any = field(default=None, repr=False, compare=False)
    robot_name: str = ""
    barrier_parameters: tuple[float, float] = (0.0, 0.0)  # (c, power) of metric.barrier
    robot_urdf: str | None = field(default=None, repr=False)

    # ---- the Model protocol -----------------------------------------------------------
    def _jet(self, x: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """(c, F_c[, dF_c[, ddF_c]]) at x (..., n): shapes (..., m), (..., n, m), ..."""
        x = np.asarray(x, dtype=float)
        batch = x.shape[:-1]
        kin = self.kinematics.frames(x.reshape(-1, self.n), self.frame_names)
        out = evaluate(self.equations, kin, order, self.task_groups)
        return tuple(a.reshape(batch + a.shape[1:]) for a in out)

    @functools.cached_property
    def task_groups(self) -> list[TaskGroup]:
        """The task equations stacked per frame, once (:func:`robots.tasks.task_groups`)."""
        return task_groups(self.equations)

    def covectors(self, x: np.ndarray, order: int = 0
                  ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        return self._jet(x, order)[1:], np.arange(self.n)

    def covectors_along(self, x: np.ndarray) -> tuple[tuple, np.ndarray]:
        """((F_c, dF_c, along), active) at points x (M, n): the covectors are the tasks'
        gradients, and ``along(V)`` (V (M, L, n)) their second derivatives contracted with
        directions, ``sum_s V[:, l, s] ddF_c[:, s]`` (:class:`robots.tasks.TasksAlong`),
        without the (M, n, n, n, m) tensor (the Model protocol's optional capability)."""
        kin = self.kinematics.frames(np.asarray(x, dtype=float), self.frame_names)
        return evaluate(self.equations, kin, 2, self.task_groups, along=True)[1:], \
            np.arange(self.n)

    @functools.cached_property
    def native(self) -> Any:
        """The tasks' and the barrier's C code (:mod:`robots.native`), or None; one per
        model, so that its placements serve the terms and the barrier at the same points."""
        from motionsketch_cli.backends.pinocchio.native import native_robot

        return native_robot(self)

    def native_projector(self) -> Any:
        """The projector form's terms and projected system in C (:mod:`robots.native`), or
        None (the Model protocol's optional capability, :func:`native.native_projector`)."""
        return self.native

    def barrier(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(beta, dbeta, ddbeta): in C at (points, joints) arrays where the model has it,
        else :func:`robots.obstacles.barrier`'s numpy."""
        from motionsketch_cli.native import lib as native

        code = self.native if native.enabled() and np.ndim(x) == 2 else None
        if code is not None and code.has_barrier:
            return code.barrier(x)
        return self.functions["barrier"](x)

    def frame(self, x: np.ndarray, order: int = 0) -> tuple[np.ndarray, ...]:
        return self.covectors(x, order)[0]  # p = 0: F is F_c

    def q(self, x: np.ndarray) -> np.ndarray:
        return self._jet(x, 0)[0]

    def brackets(self, x: np.ndarray) -> np.ndarray:  # no fields: Chow's check uses P
        return np.zeros(np.shape(x)[:-1] + (self.n, 0))

    def F(self, x: np.ndarray) -> np.ndarray:
        return self.frame(x)[0]

    def sketch(self, t: np.ndarray) -> np.ndarray:
        return self.sketch_values(np.asarray(t, dtype=float))

    # ---- what the result file adds for a robot ------------------------------------------
    def workspace(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """{frame: world positions (N, 3)} of the task frames along the joint curve ``x``
        (NaN where x is not finite: a failed integration)."""
        x = np.asarray(x, dtype=float)
        ok = np.isfinite(x).all(axis=-1)
        out = {name: np.full(x.shape[:-1] + (3,), np.nan) for name in self.frame_names}
        if ok.any():
            kin = self.kinematics.frames(x[ok], self.frame_names)
            for name in self.frame_names:
                out[name][ok] = kin[name][0]
        return out

    @property
    def state_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The joints' position limits (lower, upper), checked along the paths."""
        return self.kinematics.lower, self.kinematics.upper

    def attributes(self) -> dict[str, str]:
        """The model's name (and URDF text, for a file) for the result file's attrs."""
        return {"robot_model": self.robot_name, **({"robot_urdf": self.robot_urdf}
                                                   if self.robot_urdf else {})}


def robot_model(problem: Any) -> RobotModel:
    """The :class:`RobotModel` of a robot problem (:mod:`robots.problem`)."""
    import time

    begin = time.perf_counter()
    import sympy as sp

    from motionsketch_cli.backends.pinocchio.obstacles import barrier

    # the sketch as numpy functions of t, once (problem.sketch_at lambdifies at every call)
    t = sp.Symbol("t", real=True)
    parts = [sp.lambdify(t, e, "numpy") for e in problem.sketch]

    def sketch_values(tt: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):  # non-finite values are verify's to report
            return np.stack([np.broadcast_to(np.asarray(f(tt), dtype=float), tt.shape)
                             for f in parts], axis=-1)

    spec = problem.robot
    if spec.dynamics:  # the state is (q, v): the dynamics' model (:mod:`robots.dynamics`)
        from motionsketch_cli.backends.pinocchio.dynamic import dynamics_model

        return dynamics_model(problem, sketch_values)
    c, power = problem.barrier
    has_barrier = bool(problem.obstacles) and c > 0
    functions = ({"barrier": barrier(problem.obstacles, c, power, spec.kinematics)}
                 if has_barrier else {})
    return RobotModel(
        name=problem.name, state_names=problem.state_names, field_names=(), n=problem.n,
        m=len(spec.equations), p=0, n_holonomic=len(spec.equations), form="projector",
        start=problem.start, goal=problem.goal, source="", functions=functions,
        obstacles=problem.obstacles, has_barrier=has_barrier,
        compile_time_s=time.perf_counter() - begin, kinematics=spec.kinematics,
        equations=spec.equations, frame_names=spec.frames, sketch_values=sketch_values,
        robot_name=spec.model, robot_urdf=spec.urdf, barrier_parameters=(c, power))
