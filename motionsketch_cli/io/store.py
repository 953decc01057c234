"""HDF5 results (h5py only): :func:`write_result` and :func:`read_result`.

The layout is a contract read by users' scripts (keys are only ever added)::

    /                 attrs: name, state (names), problem_yaml, version,
                             status, message, source
    t                 [N]         grid in t
    flow/s            [S]         flow times of the snapshots
    flow/v            [S, N, n]   the curve along the flow (v[0] is the sketch)
    path              [N, n]      the final curve (the plan)
    controls/u        [N, p]      attr names: the controls' names
    followed/x        [N, n]      the path obtained by integrating the controls
    errors/mean_abs   [n]         attr names: the states (the seed's Table II)
    errors/final_state_error, max_admissibility, max_constraint,
          max_constraint_followed, length, energy,
          min_clearance, min_clearance_planned (+inf without obstacles)   scalars
          max_limit_excess, max_limit_excess_planned (a robot: how far the followed /
          planned joints leave their limits, 0 within them)                 scalars
    corrected/u       [N, p]      controls landed on the goal (solver.correct), attr names
    corrected/x       [N, n]      the path they produce
    errors_corrected/ the error table of corrected/ against the same plan
    obstacles/J       attrs type, coords, center, radius, lower, upper, margin (and, for
                      a robot's, frames: coords are then the world's x, y, z)
                      (one group per obstacle, J = 0, 1, ...)
    solver/points, s_max, snapshots, rtol, atol, integrator, k, form, status,
          message, steps, nfev, njev, nlu, wall_time_s (flow + Newton),
          compile_time_s (attr cached: from the compile cache or not),
          method, flow_status, flow_wall_time_s                        scalars
    solver/newton_iterations, newton_converged, newton_k_reached,
          newton_message, newton_wall_time_s, newton_stages (continuation stages),
          newton_residual (max |v_tt + Gamma(v_t, v_t)| at the solution), warm_k,
          warm_steps (backward-Euler warm-up steps)     (methods steady and auto)
    solver/correct, correction_steps, correction_landed, correction_message,
          correction_wall_time_s                  (solver.correct)
    solver/discretisation (steady: chebyshev or differences), nodes, nodes_tried,
          nodes_tail, nodes_resolved           (a Chebyshev steady solve)
    solver/horizon (T: the dataset t runs over [0, T]), drift (whether the system has
          drift: the affine GHF), warm_ds_max (the warm-up's largest step, 0: none),
          warm_ds0 (its first step),
          newton_test (residual or natural), landing (change or energy),
          landing_points (0: the grid's), geodesic_terms (native: compiled C,
          :mod:`native`; numpy)
    attrs sweep_overrides (JSON), sweep_problem_sha256   a run of ``msketch sweep``
    frames/NAME/planned, frames/NAME/followed, frames/NAME/corrected [N, 3]
                      a robot's task frames in world coordinates along the plan and the
                      followed paths; attrs robot_model (and robot_urdf, its text)
    nodes/t [M], nodes/v [M, n], nodes/coefficients [M, n], nodes/u_corrected [M, p]
                      the Chebyshev plan on its nodes, its coefficients and the landed
                      controls there (the datasets above hold them on the grid t)

The file is built in memory, written under a temporary name beside the target
and renamed only once complete, so a failed write never leaves a half-written
result nor damages an existing one (:class:`ResultWriter`).
"""

from __future__ import annotations

import os
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from motionsketch_cli import __version__
from motionsketch_cli.controls.follow import ErrorTable
from motionsketch_cli.errors import OutputError, display_path
from motionsketch_cli.io.atomic import write_atomically
from motionsketch_cli.pipeline import Solution
from motionsketch_cli.spec.obstacles import Obstacle

#: The ``solver/*`` keys that hold text; every other one holds a number or a flag.
SOLVER_TEXT = frozenset({"integrator", "form", "status", "message", "method", "flow_status",
                         "newton_message", "correction_message", "discretisation",
                         "nodes_tried", "newton_test", "landing", "geodesic_terms"})
ERROR_KEYS = ("final_state_error", "max_admissibility", "max_constraint",
              "max_constraint_followed", "length", "energy", "min_clearance",
              "min_clearance_planned", "max_limit_excess", "max_limit_excess_planned",
              "integration_error")


def prepare_output(path: str | Path, *, avoid: tuple[str | Path, ...] = ()) -> Path:
    """Check, before any work, that a result can be written at ``path``; the path to write.

    The final path must be absent or a regular file (a symbolic link is followed to
    its target), must not be any of the files in ``avoid`` (the problem file), and
    its folder must be writable; missing parent folders are created.

    Raises
    ------
    OutputError
        Naming the path and what is wrong with it.
    """
    path = Path(path)
    where = display_path(path)
    target = path.resolve() if path.is_symlink() else path
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise OutputError(f"cannot write at this path: {exc.strerror or exc}; choose another "
                          "path with `-o`", source=where) from None
    if mode is not None and stat.S_ISDIR(mode):
        raise OutputError("is a folder; give a file name such as `out.h5`", source=where)
    if mode is not None and not stat.S_ISREG(mode):
        raise OutputError("is not a regular file (a device, a pipe or a socket); it is never "
                          "replaced: give a file name such as `out.h5`", source=where)
    for other in avoid:
        if _same_file(target, Path(other)):
            raise OutputError(f"is the problem file `{display_path(other)}`; it is never "
                              "overwritten: give another output name", source=where)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=target.parent, prefix=".msketch-probe-"):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write in the folder `{display_path(target.parent)}`: "
                          f"{exc.strerror or exc}; choose another path with `-o`",
                          source=where) from None
    return target


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist
        return a.resolve() == b.resolve()


def _scalars(group: h5py.Group, values: dict[str, Any]) -> None:
    for key, value in values.items():
        group.create_dataset(key, data=value)


def _errors(group: h5py.Group, errors: ErrorTable, names: tuple[str, ...]) -> None:
    mean_abs = group.create_dataset("mean_abs", data=errors.mean_abs)
    mean_abs.attrs["names"] = list(names)
    _scalars(group, {key: getattr(errors, key) for key in ERROR_KEYS
                     if getattr(errors, key) is not None})  # limits: only a robot has them


class ResultWriter:
    """One result file, built in memory and written atomically when complete.

    Curves of the flow may be streamed in with :meth:`append` as they are
    produced (``solve(..., on_snapshot=writer.append)``), so that the solve keeps
    only the first and the last (the file's image holds them, compressed);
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
        self.count = 0

    def __enter__(self) -> ResultWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.file is not None:  # not finished: discard
            self.file.close()
            self.file = None

    def append(self, s: float, v: np.ndarray) -> None:
        """Add the curve ``v`` (shape (N, n)) at flow time ``s`` to ``flow/s`` and ``flow/v``."""
        f = self.file
        if self.count == 0:
            f.create_dataset("flow/s", shape=(0,), maxshape=(None,), dtype=float, chunks=(64,))
            f.create_dataset("flow/v", shape=(0, *v.shape), maxshape=(None, *v.shape),
                             dtype=float, chunks=(1, *v.shape), compression="gzip", shuffle=True)
        f["flow/s"].resize((self.count + 1,))
        f["flow/v"].resize((self.count + 1, *v.shape))
        f["flow/s"][self.count] = s
        f["flow/v"][self.count] = v
        self.count += 1

    def finish(self, solution: Solution, attrs: dict[str, str] | None = None) -> Path:
        """Write everything else of ``solution`` (and the extra root ``attrs``: a sweep's
        overrides) and move the file into place."""
        if self.count == 0:
            for s, v in zip(solution.flow.s, solution.flow.v, strict=True):
                self.append(float(s), v)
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
        f.attrs["name"] = problem.name
        f.attrs["state"] = list(problem.state_names)
        f.attrs["problem_yaml"] = problem.text
        f.attrs["version"] = __version__
        f.attrs["status"] = str(solution.status)
        f.attrs["message"] = solution.message
        f.attrs["source"] = display_path(problem.source)
        horizon = getattr(solution.compiled, "horizon", 1.0)  # t runs over [0, T]
        f.create_dataset("t", data=horizon * flow.t)
        f.create_dataset("path", data=solution.path)
        u = f.create_dataset("controls/u", data=controls.u)
        u.attrs["names"] = list(controls.names)
        f.create_dataset("followed/x", data=controls.followed)
        _errors(f.create_group("errors"), controls.errors, problem.state_names)
        if solution.corrected is not None:
            cu = f.create_dataset("corrected/u", data=solution.corrected.u)
            cu.attrs["names"] = list(controls.names)
            f.create_dataset("corrected/x", data=solution.corrected.followed)
            _errors(f.create_group("errors_corrected"), solution.corrected.errors,
                    problem.state_names)
        if solution.spectral is not None:  # the Chebyshev plan itself (keys added)
            from motionsketch_cli.discretise.chebyshev import coefficients

            nodes = solution.spectral
            f.create_dataset("nodes/t", data=horizon * nodes.t)
            f.create_dataset("nodes/v", data=nodes.v)
            f.create_dataset("nodes/coefficients", data=coefficients(nodes.v))
            if solution.correction is not None:
                f.create_dataset("nodes/u_corrected", data=solution.correction.u)
        workspace = getattr(solution.compiled, "workspace", None)
        if workspace is not None:  # a robot: its task frames in the world, and its model
            paths = {"planned": solution.path, "followed": controls.followed}
            if solution.corrected is not None:
                paths["corrected"] = solution.corrected.followed
            for which, x in paths.items():
                for name, xyz in workspace(x).items():
                    f.create_dataset(f"frames/{name}/{which}", data=xyz)
            f.attrs.update(solution.compiled.attributes())
        group = f.create_group("obstacles")
        for j, o in enumerate(problem.obstacles):
            g = group.create_group(str(j))
            g.attrs.update({"type": o.type, "coords": list(o.coord_names),
                            "margin": o.margin})
            if getattr(o, "frames", ()):  # a robot's: in the world, kept from these frames
                g.attrs["frames"] = list(o.frames)
            for key in ("center", "radius", "lower", "upper"):
                if getattr(o, key) is not None:
                    g.attrs[key] = getattr(o, key)
        solver = f.create_group("solver")
        options = settings.flow
        _scalars(solver, {
            "points": settings.points, "s_max": flow.s_max, "snapshots": options.snapshots,
            "rtol": options.rtol, "atol": options.atol, "integrator": options.integrator,
            "k": settings.k, "form": settings.form, "status": str(solution.status),
            "message": solution.message, "wall_time_s": solution.wall_time_s,
            "compile_time_s": solution.compiled.compile_time_s, "method": settings.method,
            "flow_status": str(flow.status), "correct": solution.correction is not None,
            "warm_s": settings.steady.warm_s, "horizon": horizon,
            "warm_ds_max": settings.steady.warm_ds_max or 0.0,
            "warm_ds0": settings.steady.warm_ds0,
            "newton_test": "natural" if settings.steady.natural else "residual",
            "landing": settings.landing, "landing_points": settings.landing_points,
            "drift": bool(getattr(solution.compiled, "has_drift", False)),
            **solution.stats,  # every stage's counts and times, by their own names
        })
        solver["compile_time_s"].attrs["cached"] = solution.compiled.cached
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
        out = []
        for key in sorted(group, key=lambda k: int(k) if k.isdigit() else -1):
            a = group[key].attrs
            if ("frames" in a) != workspace:
                continue
            coords = self.names(group[key], "coords", len(a.get("coords", ())))
            if workspace:
                state = ("x", "y", "z")
            if not set(coords) <= set(state):
                raise self.bad(f"obstacles/{key}", "names coordinates that are not states")
            d = len(coords)

            def vector(name: str, a=a, key=key, d=d) -> np.ndarray | None:
                if name not in a:
                    return None
                value = np.asarray(a[name], dtype=float)
                if value.shape != (d,):
                    raise self.bad(f"obstacles/{key}.attrs[{name}]", f"is not {d} numbers")
                return value

            out.append(Obstacle(
                type=self.text(group[key], "type"), coords=tuple(map(state.index, coords)),
                coord_names=coords, center=vector("center"),
                radius=float(a["radius"]) if "radius" in a else None, lower=vector("lower"),
                upper=vector("upper"), margin=float(a.get("margin", 0.0))))
        return tuple(out)


def read_result(path: str | Path, *, max_bytes: int | None = None) -> StoredResult:
    """Read a file written by :func:`write_result`.

    Every key the layout names is checked for presence, kind and shape before
    it is read, and no dataset larger than ``max_bytes`` (the memory limit of
    :mod:`limits`) is loaded.

    Raises
    ------
    OutputError
        If the file cannot be read or is not a well-formed result.
    """
    from motionsketch_cli.spec.limits import max_memory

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
            r = _Reader(f, max_memory() if max_bytes is None else max_bytes)
            state = r.names(f, "state", len(f.attrs.get("state", ())))
            t = r.array("t", (None,))
            N, n = len(t), len(state)
            u = r.array("controls/u", (N, None))
            mean_abs, errors = r.errors("errors", n)
            corrected = {}
            if "corrected" in f:
                mean_c, errors_c = r.errors("errors_corrected", n)
                corrected = {"corrected_u": r.array("corrected/u", (N, u.shape[1])),
                             "corrected_x": r.array("corrected/x", (N, n)),
                             "mean_abs_corrected": mean_c, "errors_corrected": errors_c}
            return StoredResult(
                path=source, name=r.text(f, "name"), state=state,
                version=r.text(f, "version"), status=r.text(f, "status", "unknown"),
                message=r.text(f, "message", ""), problem_yaml=r.text(f, "problem_yaml"),
                t=t, s=r.array("flow/s", (None,)), v=r.array("flow/v", (None, N, n)),
                planned=r.array("path", (N, n)), u=u,
                control_names=r.names(f["controls/u"], "names", u.shape[1]),
                followed=r.array("followed/x", (N, n)), mean_abs=mean_abs, errors=errors,
                solver=r.solver(), obstacles=r.obstacles(state), **corrected,
                frames=r.frames(N), workspace_obstacles=r.obstacles(state, workspace=True),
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
    except OSError as exc:
        raise OutputError(f"cannot read as HDF5: {exc}", source=source) from None
