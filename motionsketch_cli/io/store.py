"""HDF5 results (h5py only): :func:`write_result` and :func:`read_result`.

The layout is a contract read by users' scripts (keys are only ever added): :data:`LAYOUT`
(:mod:`io.layout`, kept importable from here), one row per key, is its one description.

The file is built in memory, written under a temporary name beside the target
and renamed only once complete, so a failed write never leaves a half-written
result nor damages an existing one (:class:`ResultWriter`).
"""

from __future__ import annotations

import dataclasses
import os
import stat
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from motionsketch_cli import version
from motionsketch_cli.controls.knots import REPLAY, SPLINE, Knots
from motionsketch_cli.controls.table import ErrorTable
from motionsketch_cli.controls.timing import Trajectory
from motionsketch_cli.discretise.chebyshev import coefficients
from motionsketch_cli.errors import OutputError, display_path
from motionsketch_cli.io.atomic import check_target, write_atomically
from motionsketch_cli.io.attributes import new_group, write_attributes, write_datasets
from motionsketch_cli.io.layout import ERROR_KEYS, LAYOUT, SOLVER_TEXT, Entry
from motionsketch_cli.solution import Solution
from motionsketch_cli.spec.limits import MAX_OBSTACLE_GROUPS, MAX_OBSTACLES, max_memory
from motionsketch_cli.spec.obstacles import SHAPES, Obstacle

__all__ = ["ERROR_KEYS", "LAYOUT", "SOLVER_TEXT", "Entry", "ResultWriter", "StoredResult",
           "prepare_output", "read_result", "stored_control", "write_result"]


def prepare_output(path: str | Path, *, avoid: tuple[str | Path, ...] = ()) -> Path:
    """Check, before any work, that a result can be written at ``path``; the path to write.

    The final path must be absent or a regular file (a symbolic link is refused, never
    followed: :func:`io.atomic.check_target`), must not be any of the files in ``avoid``
    (the problem file), and its folder must be writable; missing parent folders are created.

    Raises
    ------
    OutputError
        Naming the path and what is wrong with it.
    """
    path = Path(path)
    where = display_path(path)
    check_target(path, avoid=[(other, "the problem file") for other in avoid],
                 hint="give a file name such as `out.h5` with `-o`")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".msketch-probe-"):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write in the folder `{display_path(path.parent)}`: "
                          f"{exc.strerror or exc}; choose another path with `-o`",
                          source=where) from None
    return path


def _scalars(group: h5py.Group, values: dict[str, Any]) -> None:
    write_datasets(group, values)  # group.create_dataset(key, data=value), without its checks


def _knots(data: dict[str, Any], attributes: dict[str, dict[str, Any]], group: str,
           knots: Knots | None, horizon: float) -> None:
    """The controls of ``group`` as they were integrated (:mod:`controls.knots`), where
    they are reproducible from values: into the datasets ``data`` and their ``attributes``
    (:func:`io.attributes.write_datasets`)."""
    if knots is None:
        return
    data[f"{group}/knots_t"] = horizon * knots.t
    data[f"{group}/knots_u"] = knots.u
    attributes[f"{group}/knots_u"] = {
        "interpolation": knots.interpolation,
        "replay": (f"{REPLAY[knots.interpolation]}, t in [0, T]; integrated from the "
                   "start it gives the group's path (followed/x or corrected/x)")}


def stored_control(f: h5py.File, group: str = "corrected"
                   ) -> Callable[[Any], np.ndarray] | None:
    """u(t) for t in [0, T] of a result file's ``controls`` or ``corrected`` group, as it
    was integrated (``knots_t``, ``knots_u`` and their interpolation), or None where the
    file does not hold its knots."""
    if f"{group}/knots_u" not in f or f"{group}/knots_t" not in f:
        return None
    horizon = float(f["solver/horizon"][()]) if "solver/horizon" in f else 1.0
    u = f[f"{group}/knots_u"]
    knots = Knots(np.asarray(f[f"{group}/knots_t"][()], dtype=float) / horizon,
                  np.asarray(u[()], dtype=float), str(u.attrs.get("interpolation", SPLINE)))
    control = knots.control()
    return lambda t: control(np.asarray(t, dtype=float) / horizon)


def _errors(group: h5py.Group, errors: ErrorTable, names: tuple[str, ...]) -> None:
    mean_abs = group.create_dataset("mean_abs", data=errors.mean_abs)
    mean_abs.attrs["names"] = list(names)
    values = dataclasses.asdict(errors)
    _scalars(group, {key: values[key] for key in ERROR_KEYS
                     if values[key] is not None})  # limits: only a robot has them
    if errors.worst_pair:
        group.attrs["worst_pair"] = errors.worst_pair


class ResultWriter:
    """One result file, built in memory and written atomically when complete.

    Curves of the flow may be streamed in with :meth:`append` as they are
    produced (``solve(..., on_snapshot=writer.append)``), so that the solve keeps
    only the first and the last (the writer holds them);
    :meth:`finish` writes the rest and moves the file into place.  The HDF5
    library never touches the disk: a full disk or any write error is one
    :class:`OutputError`, the temporary file is removed and a previous result
    at ``path`` is untouched.  Leaving the ``with`` block without
    :meth:`finish` (an exception, an interruption) writes nothing.
    """

    def __init__(self, path: str | Path, *, avoid: tuple[str | Path, ...] = ()) -> None:
        self.path = prepare_output(path, avoid=avoid)
        self.file = h5py.File(f"msketch-{id(self)}.h5", "w", driver="core",
                              backing_store=False)
        self._curves: list[tuple[float, np.ndarray]] = []

    def __enter__(self) -> ResultWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.file is not None:  # not finished: discard
            self.file.close()
            self.file = None

    def append(self, s: float, v: np.ndarray) -> None:
        """Add the curve ``v`` (shape (N, n)) at flow time ``s`` to ``flow/s`` and ``flow/v``:
        held (a copy) until :meth:`finish` writes them all at once -- in memory as the
        file's image would hold them, which is in memory until then too (one dataset
        resized and written per curve: 0.3 ms a curve, 8 ms of a robot's 25-curve descent;
        all at once, 1 ms)."""
        self._curves.append((float(s), np.array(v, dtype=float)))

    def _new_flow(self, s: np.ndarray, v: np.ndarray) -> None:
        """``flow/s`` and ``flow/v`` holding the times ``s`` (K,) and curves ``v`` (K, N, n),
        growable, a curve a chunk; not compressed: gzip (with shuffle) took 13-20 % off the
        curves' bytes for 0.4-0.6 ms a curve (18 ms of a robot's 31 descent curves)."""
        s, v = np.asarray(s, dtype=float), np.asarray(v, dtype=float)
        self.file.create_dataset("flow/s", data=s, maxshape=(None,), chunks=(64,))
        self.file.create_dataset("flow/v", data=v, maxshape=(None, *v.shape[1:]),
                                 chunks=(1, *v.shape[1:]))

    def finish(self, solution: Solution, attrs: dict[str, str] | None = None) -> Path:
        """Write everything else of ``solution`` (and the extra root ``attrs``: a sweep's
        overrides) and move the file into place."""
        if self._curves:  # the history as appended, at once
            self._new_flow(np.array([s for s, _ in self._curves]),
                           np.stack([v for _, v in self._curves]))
        elif len(solution.flow.s):  # nothing streamed: the solution's own history
            self._new_flow(solution.flow.s, solution.flow.v)
        self._write(self.file, solution)
        self.file.attrs.update(attrs or {})
        self.file.flush()
        image = self.file.id.get_file_image()
        self.file.close()
        self.file = None
        write_atomically(self.path, image)
        return self.path

    @staticmethod
    def _write(f: h5py.File, solution: Solution) -> None:
        problem, flow, controls = solution.problem, solution.flow, solution.controls
        settings = solution.settings
        model = solution.model
        write_attributes(f, {"name": problem.name, "state": list(problem.state_names),
                             "problem_yaml": problem.text, "version": version.__version__,
                             "status": str(solution.status), "message": solution.message,
                             "source": display_path(problem.source),
                             **model.result_attributes()})
        horizon = problem.horizon  # t runs over [0, T]
        # the datasets (and their attributes) written at once, in this order
        data: dict[str, Any] = {"t": horizon * flow.t, "path": solution.path,
                                "controls/u": controls.u, "followed/x": controls.followed}
        attributes: dict[str, dict[str, Any]] = {"controls/u": {"names": list(controls.names)}}
        _knots(data, attributes, "controls", controls.knots, horizon)
        if solution.corrected is not None:
            data["corrected/u"] = solution.corrected.u
            attributes["corrected/u"] = {"names": list(controls.names)}
            _knots(data, attributes, "corrected", solution.corrected.knots, horizon)
            data["corrected/x"] = solution.corrected.followed
        if solution.spectral is not None:  # the Chebyshev plan itself (keys added)
            nodes = solution.spectral
            data["nodes/t"] = horizon * nodes.t
            data["nodes/v"] = nodes.v
            data["nodes/coefficients"] = coefficients(nodes.v)
            if solution.correction is not None:
                data["nodes/u_corrected"] = solution.correction.u
        steady = solution.steady
        if steady is not None and steady.nodes is not None:  # a plan on its Hermite path
            data["hermite/t"] = horizon * np.linspace(0.0, 1.0, len(steady.nodes))
            data["hermite/v"] = steady.nodes
        workspace = model.workspace
        if workspace is not None:  # a robot: its task frames in the world, and its model
            paths = {"planned": solution.path, "followed": controls.followed}
            if solution.corrected is not None:
                paths["corrected"] = solution.corrected.followed
            for which, x in paths.items():
                for name, xyz in workspace(x).items():
                    data[f"frames/{name}/{which}"] = xyz
        if model.skeleton is not None:  # a robot's joints along the delivered path
            names, parents, joints = model.skeleton(solution.delivered.followed)
            data["skeleton/joints"] = joints
            attributes["skeleton/joints"] = {"names": list(names)}
            data["skeleton/parents"] = parents
        if model.body_spheres is not None:  # the collision spheres along the delivered path
            centres, radii = model.body_spheres(solution.delivered.followed)
            data["body/radius"] = radii
            data["body/delivered"] = centres
        waypoints = problem.sketch.waypoints
        if waypoints is not None:  # a planner's sketch
            data["sketch/waypoints"] = waypoints
        write_datasets(f, data, attributes)
        _errors(f.create_group("errors"), controls.errors, problem.state_names)
        if solution.corrected is not None:
            _errors(f.create_group("errors_corrected"), solution.corrected.errors,
                    problem.state_names)
        if solution.trajectory is not None:
            write_trajectory(f, solution.trajectory)
        group = f.create_group("obstacles")
        for j, o in enumerate(problem.obstacles):  # (h5py's calls: twice as long)
            write_attributes(new_group(group, str(j)), o.to_dict())
        solver = f.create_group("solver")
        options = settings.flow
        _scalars(solver, {
            "points": settings.points, "s_max": flow.s_max, "snapshots": options.snapshots,
            "rtol": options.rtol, "atol": options.atol, "integrator": options.integrator,
            "k": settings.k, "form": settings.form, "status": str(solution.status),
            "message": solution.message, "wall_time_s": solution.wall_time_s,
            "compile_time_s": model.compile_time_s, "method": settings.method,
            "flow_status": str(flow.status), "correct": solution.correction is not None,
            "warm_s": settings.steady.warm_s, "horizon": horizon,
            "warm_ds_max": settings.steady.warm_ds_max or 0.0,
            "warm_ds0": settings.steady.warm_ds0,
            "newton_test": "natural" if settings.steady.natural else "residual",
            "landing": settings.landing, "landing_points": settings.landing_points,
            "tolerance": settings.tolerance,
            "final_state_error": solution.final_state_error,
            "drift": bool(model.has_drift),
            **solution.stats,  # every stage's counts and times, by their own names
        })
        solver["compile_time_s"].attrs["cached"] = model.cached
def write_trajectory(f: h5py.File, trajectory: Trajectory) -> None:
    """``trajectory/`` (:data:`LAYOUT`): the timed path, its limits, duration and source."""
    group = f.create_group("trajectory")
    for key in ("t", "s", "q", "qd", "qdd"):
        group.create_dataset(key, data=getattr(trajectory, key))
    group.create_dataset("velocity_limit", data=trajectory.velocity)
    group.create_dataset("acceleration_limit", data=trajectory.acceleration)
    if trajectory.jerk is not None:
        group.create_dataset("qddd", data=trajectory.qddd)
        group.create_dataset("jerk_limit", data=trajectory.jerk)
    group.attrs.update({"duration": trajectory.duration, "source": trajectory.source,
                        "method": trajectory.method, "rounds": trajectory.rounds})


def write_result(path: str | Path, solution: Solution,
                 attrs: dict[str, str] | None = None) -> Path:
    """Write ``solution`` to ``path`` atomically (see the module docstring for the layout),
    with the extra root ``attrs`` (a sweep's ``sweep_overrides``, ``sweep_problem_sha256``)."""
    with ResultWriter(path) as writer:
        return writer.finish(solution, attrs)


@dataclass(frozen=True)
class StoredResult:
    """A result file read back: attributes, arrays and the error and solver tables."""

    path: str
    name: str
    state: tuple[str, ...]
    version: str
    status: str
    message: str
    problem_yaml: str
    t: np.ndarray
    s: np.ndarray
    v: np.ndarray
    planned: np.ndarray
    u: np.ndarray
    control_names: tuple[str, ...]
    followed: np.ndarray
    mean_abs: np.ndarray
    errors: dict[str, float]
    solver: dict[str, Any]
    obstacles: tuple[Obstacle, ...] = ()
    corrected_u: np.ndarray | None = None
    #: a robot's: {frame: {"planned" | "followed" | "corrected": (N, 3)}} and its workspace
    #: obstacles (world x, y, z, attr ``frames``), kept apart from the state's
    frames: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    workspace_obstacles: tuple[Obstacle, ...] = ()
    corrected_x: np.ndarray | None = None
    mean_abs_corrected: np.ndarray | None = None
    errors_corrected: dict[str, float] | None = None
    #: Where the delivered path comes closest to anything: the frame (or sphere) and the
    #: obstacle, or the two spheres of a self-collision pair ("" without obstacles).
    worst_pair: str = ""
    #: A robot's collision spheres: {"radius": (B,), "delivered": (N, B, 3)}, or None.
    body: dict[str, np.ndarray] | None = None
    #: A robot's joints (``skeleton/``): {"names": (J,), "parents": (J,), "joints": (N, J,
    #: 3)}, or None.
    skeleton: dict[str, Any] | None = None
    #: A robot's model name (``/.robot_model``: an example-robot-data name, or a URDF's
    #: robot) and whether it came from a URDF file (``/.robot_urdf``).
    robot_model: str = ""
    robot_from_urdf: bool = False
    #: The timed path (``trajectory/``): its arrays and limits by their keys, and
    #: ``duration`` and ``source``, or None.
    trajectory: dict[str, Any] | None = None


#: The most groups and datasets a result file may hold (a real one holds tens, a robot's a
#: few hundred): the walk of :func:`_inspect` is bounded too.
MAX_OBJECTS = 10_000
#: The most collision spheres read back (a robot's body holds at most spheres.MAX_SPHERES).
MAX_BODY_SPHERES = 4096


def _inspect(f: h5py.File, limit: int) -> None:
    """Walk the whole file before any of its data is read: refuse any link but a hard one
    (an external link may name any file, a FIFO that blocks for ever), a virtual dataset or
    one with external raw storage (the same, by other means), and datasets that together
    hold more than ``limit`` bytes as floats (each may be small, the declared shapes of
    fill-value datasets cost nothing on disk and all the memory when read).  A result file
    never holds any of these: :class:`ResultWriter` writes plain datasets only."""
    seen: set[int] = set()
    total = 0
    todo: list[h5py.Group] = [f]
    while todo:
        group = todo.pop()
        for name in group:  # the names only: iterating resolves no link
            key = f"{group.name.rstrip('/')}/{name}".lstrip("/")
            link = group.get(name, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                raise OutputError(f"not a motionsketch result: `{key}` is an external link "
                                  f"(to `{link.filename}`); a result holds no links")
            if not isinstance(link, h5py.HardLink):
                raise OutputError(f"not a motionsketch result: `{key}` is a "
                                  f"{type(link).__name__}; a result holds no links")
            node = group.get(name)
            if hash(node.id) in seen:  # a group hard-linked twice (or into itself)
                raise OutputError(f"not a motionsketch result: `{key}` is linked twice")
            seen.add(hash(node.id))
            if len(seen) > MAX_OBJECTS:
                raise OutputError(f"not a motionsketch result: it holds more than "
                                  f"{MAX_OBJECTS} groups and datasets")
            if isinstance(node, h5py.Group):
                todo.append(node)
            elif isinstance(node, h5py.Dataset):
                if node.is_virtual:
                    raise OutputError(f"not a motionsketch result: `{key}` is a virtual "
                                      "dataset (its data lies in other files)")
                if node.id.get_create_plist().get_external_count():
                    raise OutputError(f"not a motionsketch result: `{key}` keeps its data "
                                      "in external files")
                total += int(np.prod(node.shape, dtype=object) or 0) * 8 \
                    if node.shape is not None else 0
                if total > limit:
                    raise OutputError(
                        f"not a motionsketch result: its datasets (`{key}` the last counted) "
                        f"hold more than the memory limit ({limit / 2**30:.3g} GiB) together")
            else:  # a committed datatype, say
                raise OutputError(f"not a motionsketch result: `{key}` is neither a group "
                                  "nor a dataset")


class _Reader:
    """Checked access to a result file: every key present, of the kind and shape the layout
    gives, and no dataset larger than the memory limit (a file is untrusted input too)."""

    def __init__(self, f: h5py.File, limit: int) -> None:
        self.f = f
        self.limit = limit

    def bad(self, key: str, what: str) -> OutputError:
        return OutputError(f"not a motionsketch result: `{key}` {what}")

    def array(self, key: str, shape: tuple[int | None, ...]) -> np.ndarray:
        """The float dataset ``key``; ``None`` in ``shape`` matches any length."""
        node = self.f.get(key)
        if not isinstance(node, h5py.Dataset):
            raise self.bad(key, "is missing")
        if node.dtype.kind not in "fiub" or len(node.shape) != len(shape) or any(
                want is not None and got != want for got, want in zip(node.shape, shape,
                                                                     strict=True)):
            raise self.bad(key, f"has shape {node.shape} and type {node.dtype}, expected "
                           f"shape {tuple('*' if d is None else d for d in shape)} of numbers")
        if node.size * 8 > self.limit:
            raise self.bad(key, f"holds {node.size * 8 / 2**30:.3g} GiB, more than the memory "
                           f"limit ({self.limit / 2**30:.3g} GiB)")
        return np.asarray(node[()], dtype=float)

    def count(self, node: h5py.HLObject, key: str) -> int:
        """How many values the attribute ``key`` holds (0 where it is absent)."""
        values = node.attrs.get(key)
        if values is None:
            return 0
        if np.ndim(values) != 1:
            raise self.bad(f"{node.name}.attrs[{key}]", "is not a list of names")
        return len(values)

    def scalar(self, group: str, key: str) -> Any:
        node = self.f.get(f"{group}/{key}")
        if not isinstance(node, h5py.Dataset) or node.shape != ():
            raise self.bad(f"{group}/{key}", "is not a scalar")
        value = node[()]
        if isinstance(value, bytes):
            return value.decode("utf-8", "replace")
        if isinstance(value, np.generic):
            return value.item()
        return value

    def number(self, group: str, key: str) -> float:
        value = self.scalar(group, key)
        if isinstance(value, str):
            raise self.bad(f"{group}/{key}", "is not a number")
        return float(value)

    def text(self, node: h5py.HLObject, key: str, default: str | None = None) -> str:
        value = node.attrs.get(key, default)
        if isinstance(value, bytes):
            value = value.decode("utf-8", "replace")
        if not isinstance(value, str):
            raise self.bad(f"{node.name}.attrs[{key}]", "is not text")
        return value

    def names(self, node: h5py.HLObject, key: str, count: int) -> tuple[str, ...]:
        values = node.attrs.get(key)
        if values is None or np.ndim(values) != 1 or len(values) != count:
            raise self.bad(f"{node.name}.attrs[{key}]", f"is not a list of {count} names")
        out = tuple(v.decode("utf-8", "replace") if isinstance(v, bytes) else v for v in values)
        if not all(isinstance(v, str) for v in out):
            raise self.bad(f"{node.name}.attrs[{key}]", "is not a list of names")
        return out

    def errors(self, group: str, n: int) -> tuple[np.ndarray, dict[str, float]]:
        if not isinstance(self.f.get(group), h5py.Group):
            raise self.bad(group, "is missing")
        keys = [key for key in self.f[group] if key != "mean_abs"]
        return (self.array(f"{group}/mean_abs", (n,)),
                {key: self.number(group, key) for key in keys})

    def solver(self) -> dict[str, Any]:
        """``solver/*``: the text keys as text, every other key a number (or a flag)."""
        if not isinstance(self.f.get("solver"), h5py.Group):
            raise self.bad("solver", "is missing")
        out = {}
        for key in self.f["solver"]:
            value = self.scalar("solver", key)
            if (key in SOLVER_TEXT) != isinstance(value, str) or not isinstance(
                    value, (str, int, float, bool)):
                raise self.bad(f"solver/{key}", "is text" if isinstance(value, str) else
                               "is not text" if key in SOLVER_TEXT else "is not a number")
            out[key] = value
        return out

    def body(self, N: int) -> dict[str, np.ndarray] | None:
        """``body/``: a robot's collision spheres' radii and their centres along the
        delivered path, or None."""
        group = self.f.get("body")
        if not isinstance(group, h5py.Group) or "radius" not in group:
            return None
        radius = self.array("body/radius", (min(len(group["radius"]), MAX_BODY_SPHERES),))
        return {"radius": radius,
                "delivered": self.array("body/delivered", (N, len(radius), 3))}

    def skeleton(self, N: int) -> dict[str, Any] | None:
        """``skeleton/``: a robot's joints along the delivered path, or None."""
        group = self.f.get("skeleton")
        if not isinstance(group, h5py.Group):
            return None
        count = min(len(self.array("skeleton/parents", (None,))), MAX_BODY_SPHERES)
        parents = self.array("skeleton/parents", (count,)).astype(np.int64)
        if ((parents < -1) | (parents >= count)).any():
            raise self.bad("skeleton/parents", "names a joint it does not hold")
        return {"names": self.names(group["joints"], "names", count), "parents": parents,
                "joints": self.array("skeleton/joints", (N, count, 3))}

    def trajectory(self, n: int) -> dict[str, Any] | None:
        """``trajectory/``: the timed path, or None."""
        group = self.f.get("trajectory")
        if not isinstance(group, h5py.Group):
            return None
        t = self.array("trajectory/t", (None,))
        out: dict[str, Any] = {"t": t, "s": self.array("trajectory/s", (len(t),))}
        for key in ("q", "qd", "qdd"):
            out[key] = self.array(f"trajectory/{key}", (len(t), n))
        for key in ("velocity_limit", "acceleration_limit"):
            out[key] = self.array(f"trajectory/{key}", (n,))
        if "jerk_limit" in group:
            out["qddd"] = self.array("trajectory/qddd", (len(t), n))
            out["jerk_limit"] = self.array("trajectory/jerk_limit", (n,))
        out["duration"] = float(t[-1]) if len(t) else 0.0
        out["source"] = self.text(group, "source", "")[:40]
        out["method"] = self.text(group, "method", "toppra")[:40]
        return out

    def frames(self, N: int) -> dict[str, dict[str, np.ndarray]]:
        group = self.f.get("frames")
        if not isinstance(group, h5py.Group):
            return {}
        return {name: {which: self.array(f"frames/{name}/{which}", (N, 3))
                       for which in group[name]} for name in group}

    def obstacles(self, state: tuple[str, ...], workspace: bool = False
                  ) -> tuple[Obstacle, ...]:
        """The obstacles in the state's coordinates, or (``workspace``) a robot's in the
        world's x, y, z."""
        group = self.f.get("obstacles")
        if not isinstance(group, h5py.Group):
            return ()
        if len(group) > MAX_OBSTACLE_GROUPS:  # before any is opened
            raise self.bad("obstacles", f"has {len(group)} obstacles, more than a problem "
                           f"may have ({MAX_OBSTACLE_GROUPS})")
        # each group opened once (a lookup by name costs 40 us: a mesh's covers are
        # thousands of groups)
        nodes = [(key, group[key]) for key in sorted(
            group, key=lambda k: int(k) if k.isdigit() else -1)]
        # a problem has at most as many (a robot's body: one per sphere radius, kept with
        # `frames`); drawing each costs
        most = MAX_OBSTACLE_GROUPS
        if not workspace:
            most = MAX_OBSTACLES + sum(1 for _, node in nodes if "frames" in node.attrs)
        if len(group) > min(most, MAX_OBSTACLE_GROUPS):
            raise self.bad("obstacles", f"has {len(group)} obstacles, more than a problem "
                           f"may have ({min(most, MAX_OBSTACLE_GROUPS)})")
        out = []
        for key, node in nodes:
            if not isinstance(node, h5py.Group):
                raise self.bad(f"obstacles/{key}", "is not a group")
            a = node.attrs
            if ("frames" in a) != workspace:
                continue
            coords = self.names(node, "coords", self.count(node, "coords"))
            if workspace:
                state = ("x", "y", "z")
            if not coords or not set(coords) <= set(state):
                raise self.bad(f"obstacles/{key}.attrs[coords]",
                               "does not name coordinates among the states")
            d = len(coords)
            kind = self.text(node, "type")
            shape = SHAPES.get(kind)
            if shape is None:
                raise self.bad(f"obstacles/{key}.attrs[type]", f"is not one of "
                               f"{', '.join(SHAPES)}")
            values: dict[str, Any] = {"type": kind, "coords": coords}
            present = (*shape.keys, *(k for k in shape.optional if k in a))
            why = shape.dimension_error(d, present)
            if why:
                raise self.bad(f"obstacles/{key}.attrs[coords]", why)
            for name in ("margin", *present):
                if name not in a:
                    if name == "margin":
                        values[name] = 0.0
                        continue
                    raise self.bad(f"obstacles/{key}", f"has no attribute {name}")
                try:
                    value = np.asarray(a[name], dtype=float)
                except (TypeError, ValueError):
                    value = np.asarray(np.nan)
                size = () if name == "margin" else shape.size_of(name, d)
                if value.shape != size or not np.all(np.isfinite(value)):
                    raise self.bad(f"obstacles/{key}.attrs[{name}]",
                                   f"is not {size[0]} finite numbers" if size else
                                   "is not a finite number")
                values[name] = float(value) if name == "margin" else value
            out.append(Obstacle.from_dict(values, state))
        return tuple(out)


def read_result(path: str | Path, *, max_bytes: int | None = None) -> StoredResult:
    """Read a file written by :func:`write_result`.

    Every key the layout names is checked for presence, kind and shape before
    it is read, and no dataset larger than ``max_bytes`` (the memory limit of
    :mod:`spec.limits`) is loaded.

    Raises
    ------
    OutputError
        If the file cannot be read or is not a well-formed result.
    """
    source = display_path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise OutputError("no such file", source=source) from None
    except OSError as exc:
        raise OutputError(f"cannot read: {exc.strerror or exc}", source=source) from None
    if stat.S_ISDIR(mode):
        raise OutputError("is a folder, not a result file", source=source)
    if not stat.S_ISREG(mode):  # a pipe would block h5py's open for ever
        raise OutputError("is not a regular file, not a result file", source=source)
    try:
        with h5py.File(path, "r") as f:
            limit = max_memory() if max_bytes is None else max_bytes
            _inspect(f, limit)  # before any data is read
            r = _Reader(f, limit)
            state = r.names(f, "state", r.count(f, "state"))
            if not state:
                raise r.bad(f"{f.name}.attrs[state]", "names no state")
            t = r.array("t", (None,))
            N, n = len(t), len(state)
            if N < 2:
                raise r.bad("t", f"has {N} points, expected at least 2")
            s = r.array("flow/s", (None,))
            if len(s) == 0:
                raise r.bad("flow/s", "is empty, expected at least the sketch's s = 0")
            u = r.array("controls/u", (N, None))
            mean_abs, errors = r.errors("errors", n)
            corrected = {}
            if "corrected" in f:
                mean_c, errors_c = r.errors("errors_corrected", n)
                corrected = {"corrected_u": r.array("corrected/u", (N, u.shape[1])),
                             "corrected_x": r.array("corrected/x", (N, n)),
                             "mean_abs_corrected": mean_c, "errors_corrected": errors_c}
            delivered = f["errors_corrected" if "corrected" in f else "errors"]
            worst = r.text(delivered, "worst_pair", "")[:200]
            return StoredResult(
                worst_pair=worst,
                path=source, name=r.text(f, "name"), state=state,
                version=r.text(f, "version"), status=r.text(f, "status", "unknown"),
                message=r.text(f, "message", ""), problem_yaml=r.text(f, "problem_yaml"),
                t=t, s=s, v=r.array("flow/v", (len(s), N, n)),
                planned=r.array("path", (N, n)), u=u,
                control_names=r.names(f["controls/u"], "names", u.shape[1]),
                followed=r.array("followed/x", (N, n)), mean_abs=mean_abs, errors=errors,
                solver=r.solver(), obstacles=r.obstacles(state), **corrected,
                frames=r.frames(N), workspace_obstacles=r.obstacles(state, workspace=True),
                body=r.body(N), trajectory=r.trajectory(n), skeleton=r.skeleton(N),
                robot_model=r.text(f, "robot_model", "")[:200],
                robot_from_urdf="robot_urdf" in f.attrs,
            )
    except OutputError as exc:
        exc.source = source
        raise
    except FileNotFoundError:
        raise OutputError("no such file", source=source) from None
    except IsADirectoryError:
        raise OutputError("is a folder, not a result file", source=source) from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise OutputError(f"not a motionsketch result ({type(exc).__name__}: {exc})",
                          source=source) from None
    except (OSError, RuntimeError) as exc:  # RuntimeError: HDF5 on a damaged file's tables
        raise OutputError(f"cannot read as HDF5: {exc}", source=source) from None
