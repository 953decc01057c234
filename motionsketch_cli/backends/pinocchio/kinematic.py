"""A robot from Pinocchio as a :class:`model.base.Model`: the tasks are its holonomic
constraints.

The state is the unlocked joints' values q; the constraints are the task equations
c(q) = 0 (:mod:`tasks`), so F_c = dc/dq^T and the metric is the basis-free
G = k Q + P (:mod:`model.projector`), which needs F_c's jet alone.  Where the jets come from:

* F_c, dF_c and ddF_c (orders 0, 1 and 2: the Newton matrix needs the third derivatives of
  the tasks) exact, from the frames' Jacobians alone through the joints' twists
  (:mod:`twists`, :func:`tasks.evaluate`): one Pinocchio Jacobian per configuration, no
  kinematic Hessian and no differences.

The controls are the joint velocities u = P(q) v_t (:class:`systems.Projected`), the
followed path integrates qdot = P(q) u(t) and stays on the tasks by construction.
Everything downstream (flow, steady solve, landing, error table, HDF5) is that of the
symbolic problems.  Obstacles are kept from frames (:class:`spec.obstacles.FrameObstacle`);
their barrier factor is :func:`barrier` (numpy) or the robot's C code (:mod:`native`).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from motionsketch_cli.backends.pinocchio import reach as cutoff
from motionsketch_cli.backends.pinocchio.checker import Checker, checker_source, shared
from motionsketch_cli.backends.pinocchio.distance_barrier import distance_barrier
from motionsketch_cli.backends.pinocchio.distance_native import NativeDistanceBarrier
from motionsketch_cli.backends.pinocchio.joint_limits import LimitBarrier, limit_barrier
from motionsketch_cli.backends.pinocchio.meshclearance import exact_clearance
from motionsketch_cli.backends.pinocchio.native import NativeRobot, native_robot, robot_source
from motionsketch_cli.backends.pinocchio.selfcollision import SelfPairs, pair_barrier
from motionsketch_cli.backends.pinocchio.spec import RobotSpec
from motionsketch_cli.backends.pinocchio.tasks import Equation, TaskGroup, evaluate, task_groups
from motionsketch_cli.model.base import Model
from motionsketch_cli.model.projector import covector_metric
from motionsketch_cli.native.lib import build_in_background
from motionsketch_cli.spec.obstacles import FrameObstacle


@dataclass(frozen=True)
class RobotModel(Model):
    """A Pinocchio robot with task constraints (see the module docstring)."""

    max_order: ClassVar[int] = 2

    state_names: tuple[str, ...]
    n: int
    m: int
    field_names: tuple[str, ...] = ()
    p: int = 0
    n_holonomic: int = 0
    form: str = "projector"
    has_barrier: bool = False
    compile_time_s: float = 0.0
    kinematics: Any = field(default=None, repr=False, compare=False)
    equations: tuple[Equation, ...] = ()
    frame_names: tuple[str, ...] = ()
    obstacles: tuple[FrameObstacle, ...] = field(default=(), repr=False, compare=False)
    barrier_parameters: tuple[float, float] = (0.0, 0.0)  # (c, power) of metric.barrier
    #: The world shapes' barrier function: ``superellipse`` or ``distance`` (:mod:`spec.distance`).
    barrier_form: str = "superellipse"
    #: The barrier's reach (``metric.barrier.reach``, :mod:`reach`), or None.
    barrier_reach: float | None = None
    robot_name: str = ""
    robot_urdf: str | None = field(default=None, repr=False)
    #: Whether its C code may be built, and where (None: never).
    native: Any = field(default=None, repr=False, compare=False)
    #: The self-collision pairs (:mod:`selfcollision`), None where they are not checked.
    self_pairs: SelfPairs | None = field(default=None, repr=False, compare=False)
    #: x -> (least self-clearance, worst pair) (the Model's optional capability).
    self_clearance: Callable | None = field(default=None, repr=False, compare=False)
    #: x -> (the collision spheres' centres, radii) (the Model's optional capability).
    body_spheres: Callable | None = field(default=None, repr=False, compare=False)
    #: x -> the least clearance in C (:class:`LazyChecker`; the Model's optional capability).
    body_clearance: Callable | None = field(default=None, repr=False, compare=False)
    #: x -> (the least clearance, what it is of) in C (the Model's optional capability).
    body_worst: Callable | None = field(default=None, repr=False, compare=False)
    #: x -> (the least clearance from the world's meshes, its pair): exact
    #: (:mod:`meshclearance`; the Model's optional capability), None without a mesh.
    exact_clearance: Callable | None = field(default=None, repr=False, compare=False)
    #: x -> the joints' names, parents and world positions (the Model's optional capability).
    skeleton: Callable | None = field(default=None, repr=False, compare=False)
    #: The joints' limits enforced in the barrier (:mod:`joint_limits`), or None.
    limit_barrier: LimitBarrier | None = field(default=None, repr=False, compare=False)
    enforced_limits: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False,
                                                                 compare=False)

    # ---- the Model contract -----------------------------------------------------------
    def _jet(self, x: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """(c, F_c[, dF_c[, ddF_c]]) at x (..., n): shapes (..., m), (..., n, m), ..."""
        x = np.asarray(x, dtype=float)
        batch = x.shape[:-1]
        if not self.equations:  # a joint-space motion: no constraint, F_c is (n, 0)
            return tuple(np.zeros(batch + (self.n,) * d + (0,)) for d in range(order + 2))
        kin = self.kinematics.frames(x.reshape(-1, self.n), self.frame_names)
        out = evaluate(self.equations, kin, order, self.task_groups)
        return tuple(a.reshape(batch + a.shape[1:]) for a in out)

    @functools.cached_property
    def task_groups(self) -> list[TaskGroup]:
        """The task equations stacked per frame, once (:func:`tasks.task_groups`)."""
        return task_groups(self.equations)

    def covectors(self, x: np.ndarray, order: int = 0
                  ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        return self._jet(x, order)[1:], np.arange(self.n)

    def covectors_along(self, x: np.ndarray) -> tuple[tuple, np.ndarray]:
        """((F_c, dF_c, along), active) at points x (M, n): the covectors are the tasks'
        gradients, and ``along(V)`` (V (M, L, n)) their second derivatives contracted with
        directions, ``sum_s V[:, l, s] ddF_c[:, s]`` (:class:`tasks.TasksAlong`), without
        the (M, n, n, n, m) tensor (the Model's optional capability)."""
        if not self.equations:
            return self.covectors(x, 2)
        kin = self.kinematics.frames(np.asarray(x, dtype=float), self.frame_names)
        return evaluate(self.equations, kin, 2, self.task_groups, along=True)[1:], \
            np.arange(self.n)

    @functools.cached_property
    def native_code(self) -> NativeRobot | None:
        """The tasks' and the barrier's C code (:mod:`native`), or None; one per model, so
        that its placements serve the terms and the barrier at the same points."""
        options = self.native
        if options is None or not options.enabled:
            return None
        return native_robot(self, options.folder)

    def native_projector(self) -> NativeRobot | None:
        """The projector form's terms and projected system in C (:mod:`native`), or None."""
        return self.native_code if self.m else None

    def prepare_native(self) -> None:
        """The robot's library (its tasks and barrier: :func:`native.robot_source`) and the
        collision checker's started in the background where the solve will ask for them
        (0.75 s of a first solve's compile for the robot's, beside its imports and set-up)."""
        options = self.native
        if options is None or not options.enabled:
            return
        if self.equations:
            build_in_background(robot_source(), options.folder)
        if self.body_clearance is not None:
            build_in_background(checker_source(), options.folder)

    @property
    def _barrier_terms(self) -> bool:
        """Whether the barrier has terms: obstacles or self pairs to keep apart."""
        return self.has_barrier and bool(self.obstacles or self.self_pairs is not None)

    @functools.cached_property
    def _numpy_barrier(self) -> Callable | None:
        """The barrier's numpy function (:func:`barrier`), built where it serves (its shapes'
        batches and point jets: 11 ms on a MotionBenchMaker box scene)."""
        c, power = self.barrier_parameters
        return (barrier(self.obstacles, c, power, self.kinematics, self.self_pairs,
                        self.barrier_form, self.barrier_reach)
                if self._barrier_terms else None)

    @functools.cached_property
    def _distance_code(self) -> NativeDistanceBarrier | None:
        """The distance form's barrier in C (:mod:`distance_native`), or None (numpy): built
        where native code is allowed, in its folder (None with ``--no-cache``), as the
        collision check's (:class:`LazyChecker`); also for the superellipse form where every
        shape is a sphere (whose barrier is the same in both), as a joint-space robot's
        among PHLAME's spheres (the tasks' C code has the superellipses, but needs tasks)."""
        options = self.native
        # a sphere's barrier function is the same in both forms (spec.distance)
        exact = self.barrier_form == "distance" or all(o.shape.kind == "sphere"
                                                       for o in self.obstacles)
        if not exact or not self._barrier_terms or options is None or not options.enabled:
            return None
        c, power = self.barrier_parameters
        code = NativeDistanceBarrier(self.obstacles, c, power, self.kinematics,
                                     self.self_pairs, options.folder,
                                     reach=self.barrier_reach,
                                     meshes=self.barrier_form == "distance")
        return code if code.native else None

    def barrier(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(beta, dbeta, ddbeta): the obstacles' and the self pairs' in C where the model
        has it (the superellipse form at (points, joints) arrays, the distance form at any),
        else :func:`barrier`'s numpy; the joint limits' terms added (:mod:`joint_limits`)."""
        x = np.asarray(x, dtype=float)
        code = self.native_code if np.ndim(x) == 2 else None
        if code is not None and code.has_barrier and self.barrier_form == "superellipse":
            terms = code.barrier(x)
        elif self._distance_code is not None:
            terms = self._distance_code(x)
        elif self._numpy_barrier is not None:
            terms = self._numpy_barrier(x)
        else:
            n = x.shape[-1]
            terms = (np.ones(x.shape[:-1]), np.zeros(x.shape), np.zeros(x.shape + (n,)))
        return terms if self.limit_barrier is None else self.limit_barrier.add(terms, x)

    def barrier_value(self, x: np.ndarray) -> np.ndarray:
        """beta (...) alone at x (..., n), as ``barrier(x)[0]`` (a line search's): the distance
        form's C value without the jets where the model has it, the joint limits' term
        added near a limit (:meth:`joint_limits.LimitBarrier.add`)."""
        code = self._distance_code
        if code is None:
            return self.barrier(x)[0]
        x = np.asarray(x, dtype=float)
        value = code.value(x)
        return value if self.limit_barrier is None else self.limit_barrier.add(
            (value, 0.0, 0.0), x)[0]

    def metric(self, x: np.ndarray, k: float, order: int = 0
               ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """G = k Q + P from the tasks' covectors (:func:`model.projector.covector_metric`),
        with the obstacles' barrier factor."""
        return covector_metric(self, x, k, order)

    def frame(self, x: np.ndarray, order: int = 0) -> tuple[np.ndarray, ...]:
        return self.covectors(x, order)[0]  # p = 0: F is F_c

    def q(self, x: np.ndarray) -> np.ndarray:
        return self._jet(x, 0)[0]

    def brackets(self, x: np.ndarray) -> np.ndarray:  # no fields: Chow's check uses P
        return np.zeros(np.shape(x)[:-1] + (self.n, 0))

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

    def result_attributes(self) -> dict[str, str]:
        """The model's name (and URDF text, for a file) for the result file's attrs."""
        return {"robot_model": self.robot_name, **({"robot_urdf": self.robot_urdf}
                                                   if self.robot_urdf else {})}


def robot_model(spec: RobotSpec, state_names: tuple[str, ...],
                obstacles: tuple[FrameObstacle, ...], barrier_parameters: tuple[float, float],
                native: Any = None, ends: tuple[np.ndarray, np.ndarray] | None = None
                ) -> RobotModel:
    """The :class:`RobotModel` of a robot problem (:mod:`spec`); its self-collision pairs
    (``spec.self_pairs``) enter the barrier and the clearance, and so do its joint limits
    (:func:`joint_limits.limit_barrier`, zones from the ``ends`` (start, goal))."""
    begin = time.perf_counter()
    c, _ = barrier_parameters
    pairs = spec.self_pairs if spec.self_pairs is not None and len(spec.self_pairs) else None
    kin = spec.kinematics
    body = spec.body
    in_use = body is not None and (pairs is not None or any(
        set(o.frames) <= set(body.frames) for o in obstacles))
    checker = (LazyChecker(spec.kinematics, obstacles, pairs, native.folder)
               if (obstacles or pairs is not None) and native is not None and native.enabled
               else None)
    limits = None
    if ends is not None and spec.enforce_limits:
        limits = limit_barrier(kin.lower, kin.upper, ends[0], ends[1], c) or None
    return RobotModel(
        state_names=state_names, n=len(state_names), m=len(spec.equations),
        n_holonomic=len(spec.equations), limit_barrier=limits,
        enforced_limits=(kin.lower, kin.upper) if spec.enforce_limits else None,
        has_barrier=(bool(obstacles) or pairs is not None or limits is not None) and c > 0,
        self_pairs=pairs,
        self_clearance=None if pairs is None else functools.partial(pairs.clearance,
                                                                    spec.kinematics),
        body_spheres=functools.partial(_spheres, kin, body.frames,
                                       np.array([b.radius for b in body.spheres]))
        if in_use else None,
        body_clearance=checker, body_worst=None if checker is None else checker.worst,
        exact_clearance=functools.partial(exact_clearance, obstacles)
        if any(o.covers is not None for o in obstacles) else None,
        skeleton=kin.skeleton,
        kinematics=spec.kinematics, equations=spec.equations, frame_names=spec.frames,
        obstacles=obstacles, barrier_parameters=barrier_parameters,
        barrier_form=spec.barrier_form, barrier_reach=spec.barrier_reach,
        robot_name=spec.model,
        robot_urdf=spec.urdf, native=native, compile_time_s=time.perf_counter() - begin)


def _spheres(kinematics: Any, frames: tuple[str, ...], radii: np.ndarray, x: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """The spheres' world centres (N, B, 3) along the joint curve x (N, n) and their radii
    (NaN where x is not finite: a failed integration)."""
    x = np.asarray(x, dtype=float)
    out = np.full((len(x), len(frames), 3), np.nan)
    ok = np.isfinite(x).all(axis=-1)
    if ok.any():
        out[ok] = kinematics.positions(x[ok], frames).transpose(1, 0, 2)
    return out, radii


class LazyChecker:
    """x (B, n) -> the least clearance (B,) by the native checker (:class:`checker.Checker`),
    built at its first call (its library compiled once, in the compile cache's folder), of
    the obstacles but the spheres of a mesh's cover (measured by ``exact_clearance``)."""

    def __init__(self, kinematics: Any, obstacles: tuple, pairs: Any, folder: Any) -> None:
        keep = [j for j, o in enumerate(obstacles) if o.covers is None]
        self._keep = keep if len(keep) < len(obstacles) else None  # None: all of them
        self._args = (kinematics, tuple(obstacles[j] for j in keep), pairs, folder)

    @functools.cached_property
    def checker(self) -> Checker:
        return shared(*self._args)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.checker.clearance(x)

    def worst(self, x: np.ndarray) -> tuple[np.ndarray, list]:
        """(the least clearance (B,), what each is of: :meth:`checker.Checker.worst`, an
        obstacle by its index among all)."""
        values, owners = self.checker.worst(x)
        if self._keep is None:
            return values, owners
        return values, [(self._keep[o[0]], o[1]) if isinstance(o, tuple) else o
                        for o in owners]


def barrier(obstacles: tuple[FrameObstacle, ...], c: float, power: float, kinematics: Any,
            pairs: SelfPairs | None = None, form: str = "superellipse",
            reach: float | None = None
            ) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """beta(x) -> (beta, dbeta, ddbeta) at joint values x (..., n), over all n joints: the
    conformal factor beta(q) = 1 + sum c / g(p_f(q))^p over obstacles and frames, g the
    shape's barrier function (:meth:`spec.obstacles.Obstacle.jet`) at the frame's world position,
    by the chain rule through the frames' Jacobians J_v and Hessians H_v:

        dg/dq_a = grad g . J_v,a,
        d^2 g / dq_a dq_b = J_v,a^T (hess g) J_v,b + grad g . H_v[:, a, b].

    With ``pairs`` (:class:`selfcollision.SelfPairs`) the self-collision pairs add theirs
    (:func:`selfcollision.pair_barrier`), from the same evaluation of the frames.  With
    ``form`` ``distance`` g is the exact-distance barrier function, all shapes and frames
    at once (:func:`distance_barrier.distance_barrier`), each term within its ``reach``
    (:mod:`reach`; the parser takes one with the distance form alone).
    """
    if form == "distance":
        return distance_barrier(obstacles, c, power, kinematics, pairs, reach)
    pairs = pairs if pairs is not None and len(pairs) else None
    frames = tuple(dict.fromkeys((*(f for o in obstacles for f in o.frames),
                                  *(pairs.frames if pairs is not None else ()))))

    def beta(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        batch, n = x.shape[:-1], x.shape[-1]
        kin = kinematics.frames(x.reshape(-1, n), frames, order=1)
        b = np.ones(len(x.reshape(-1, n)))
        db = np.zeros((len(b), n))
        ddb = np.zeros((len(b), n, n))
        for o in obstacles:
            for f in o.frames:
                p, _, J, H = kin[f]
                Jv, Hv = J[:, :3], H[:, :3]
                g, grad, hess = o.shape.jet(p)
                dg = np.einsum("bk,bka->ba", grad, Jv)
                ddg = (np.einsum("bka,bkl,blc->bac", Jv, hess, Jv)
                       + np.einsum("bk,bkac->bac", grad, Hv))
                v, w1, w2 = cutoff.weights(g, c, power)  # NaN inside: no barrier value
                b += v
                db += w1[:, None] * dg
                ddb += w2[:, None, None] * dg[:, :, None] * dg[:, None, :] \
                    + w1[:, None, None] * ddg
        if pairs is not None:
            terms = pair_barrier(pairs, kin, c, power)
            b, db, ddb = b + terms[0], db + terms[1], ddb + terms[2]
        return (b.reshape(batch), db.reshape(batch + (n,)), ddb.reshape(batch + (n, n)))

    return beta

