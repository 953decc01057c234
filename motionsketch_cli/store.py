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
    corrected/u       [N, p]      controls landed on the goal (solver.correct), attr names
    corrected/x       [N, n]      the path they produce
    errors_corrected/ the error table of corrected/ against the same plan
    obstacles/J       attrs type, coords, center, radius, lower, upper, margin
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

The file is written under a temporary name beside the target and renamed only
once complete, so a failed write never leaves a half-written result.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from . import __version__
from .controls import ErrorTable
from .errors import OutputError
from .obstacles import Obstacle
from .pipeline import Solution

ERROR_KEYS = ("final_state_error", "max_admissibility", "max_constraint",
              "max_constraint_followed", "length", "energy", "min_clearance",
              "min_clearance_planned")


def prepare_output(path: str | Path) -> Path:
    """Check, before any work, that a result can be written at ``path``.

    Creates missing parent folders.  Raises :class:`OutputError` naming the path.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError("is a folder; give a file name such as `out.h5`", source=str(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".msketch-probe-"):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write in the folder `{path.parent}`: {exc.strerror or exc}; "
                          "choose another path with `-o`", source=str(path)) from None
    return path


def _scalars(group: h5py.Group, values: dict[str, Any]) -> None:
    for key, value in values.items():
        group.create_dataset(key, data=value)


def _errors(group: h5py.Group, errors: ErrorTable, names: tuple[str, ...]) -> None:
    mean_abs = group.create_dataset("mean_abs", data=errors.mean_abs)
    mean_abs.attrs["names"] = list(names)
    _scalars(group, {key: getattr(errors, key) for key in ERROR_KEYS})


class ResultWriter:
    """One result file, written under a temporary name and renamed when complete.

    Curves of the flow may be streamed in with :meth:`append` as they are
    produced (``solve(..., on_snapshot=writer.append)``), so that a long flow
    needs memory for one curve only; :meth:`finish` writes the rest and renames.
    Leaving the ``with`` block without :meth:`finish` (an exception) removes the
    temporary file: no half-written result is ever left at ``path``.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = prepare_output(path)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.",
                                   suffix=".tmp")
        os.close(fd)
        self.tmp = Path(tmp)
        self.file = h5py.File(self.tmp, "w")
        self.count = 0

    def __enter__(self) -> ResultWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.file is not None:  # not finished: discard
            self.file.close()
            self.file = None
            self.tmp.unlink(missing_ok=True)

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

    def finish(self, solution: Solution) -> Path:
        """Write everything else of ``solution`` and move the file into place."""
        try:
            if self.count == 0:
                for s, v in zip(solution.flow.s, solution.flow.v, strict=True):
                    self.append(float(s), v)
            self._write(self.file, solution)
            self.file.close()
            self.file = None
            os.replace(self.tmp, self.path)
        except OSError as exc:
            raise OutputError(f"cannot write the result: {exc}", source=str(self.path)) from None
        return self.path

    @staticmethod
    def _write(f: h5py.File, solution: Solution) -> None:
        problem, flow, controls = solution.problem, solution.flow, solution.controls
        settings = flow.settings
        f.attrs["name"] = problem.name
        f.attrs["state"] = list(problem.state_names)
        f.attrs["problem_yaml"] = problem.text
        f.attrs["version"] = __version__
        f.attrs["status"] = solution.status
        f.attrs["message"] = solution.message
        f.attrs["source"] = problem.source
        f.create_dataset("t", data=flow.t)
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
        group = f.create_group("obstacles")
        for j, o in enumerate(problem.obstacles):
            g = group.create_group(str(j))
            g.attrs.update({"type": o.type, "coords": list(o.coord_names),
                            "margin": o.margin})
            for key in ("center", "radius", "lower", "upper"):
                if getattr(o, key) is not None:
                    g.attrs[key] = getattr(o, key)
        solver = f.create_group("solver")
        _scalars(solver, {
            "points": settings.points, "s_max": settings.s_max,
            "snapshots": settings.snapshots, "rtol": settings.rtol, "atol": settings.atol,
            "integrator": settings.integrator, "k": flow.k, "form": solution.compiled.form,
            "status": solution.status, "message": solution.message, "steps": flow.steps,
            "nfev": flow.nfev, "njev": flow.njev, "nlu": flow.nlu,
            "wall_time_s": solution.wall_time_s,
            "compile_time_s": solution.compiled.compile_time_s,
            "method": settings.method, "flow_status": flow.status,
            "flow_wall_time_s": flow.wall_time_s,
            "correct": solution.correction is not None,
            **({} if solution.correction is None else {
                "correction_steps": solution.correction.iterations,
                "correction_landed": solution.correction.converged,
                "correction_message": solution.correction.message,
                "correction_wall_time_s": solution.correction.wall_time_s,
            }),
            **({} if solution.steady is None else {
                "newton_iterations": solution.steady.iterations,
                "newton_converged": solution.steady.converged,
                "newton_k_reached": solution.steady.k_reached,
                "newton_message": solution.steady.message,
                "newton_wall_time_s": solution.steady.wall_time_s,
                "newton_stages": solution.steady.stages,
                "newton_residual": solution.steady.residual,
                "warm_k": solution.steady.warm_k,
                "warm_steps": solution.steady.warm_steps,
            }),
        })
        solver["compile_time_s"].attrs["cached"] = solution.compiled.cached
def write_result(path: str | Path, solution: Solution) -> Path:
    """Write ``solution`` to ``path`` atomically (see the module docstring for the layout)."""
    with ResultWriter(path) as writer:
        return writer.finish(solution)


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
    corrected_x: np.ndarray | None = None
    mean_abs_corrected: np.ndarray | None = None
    errors_corrected: dict[str, float] | None = None


def _value(dataset: h5py.Dataset) -> Any:
    value = dataset[()]
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _names(values: Any) -> tuple[str, ...]:
    return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in values)


def _corrected(f: h5py.File) -> dict[str, Any]:
    errors = f["errors_corrected"]
    return {
        "corrected_u": f["corrected/u"][()], "corrected_x": f["corrected/x"][()],
        "mean_abs_corrected": errors["mean_abs"][()],
        "errors_corrected": {key: float(errors[key][()]) for key in errors if key != "mean_abs"},
    }


def _obstacles(f: h5py.File, state: tuple[str, ...]) -> tuple[Obstacle, ...]:
    if "obstacles" not in f:
        return ()
    out = []
    for key in sorted(f["obstacles"], key=int):
        a = f["obstacles"][key].attrs
        names = _names(a["coords"])
        out.append(Obstacle(
            type=str(a["type"]), coords=tuple(state.index(c) for c in names), coord_names=names,
            center=a.get("center"), radius=float(a["radius"]) if "radius" in a else None,
            lower=a.get("lower"), upper=a.get("upper"), margin=float(a["margin"])))
    return tuple(out)


def read_result(path: str | Path) -> StoredResult:
    """Read a file written by :func:`write_result`; raises :class:`OutputError` if it is not one."""
    source = str(path)
    try:
        with h5py.File(path, "r") as f:
            errors = f["errors"]
            return StoredResult(
                path=source,
                name=str(f.attrs["name"]),
                state=_names(f.attrs["state"]),
                version=str(f.attrs["version"]),
                status=str(f.attrs.get("status", "unknown")),
                message=str(f.attrs.get("message", "")),
                problem_yaml=str(f.attrs["problem_yaml"]),
                t=f["t"][()],
                s=f["flow/s"][()],
                v=f["flow/v"][()],
                planned=f["path"][()],
                u=f["controls/u"][()],
                control_names=_names(f["controls/u"].attrs["names"]),
                followed=f["followed/x"][()],
                mean_abs=errors["mean_abs"][()],
                errors={key: float(errors[key][()]) for key in errors if key != "mean_abs"},
                solver={key: _value(f["solver"][key]) for key in f["solver"]},
                obstacles=_obstacles(f, _names(f.attrs["state"])),
                **(_corrected(f) if "corrected" in f else {}),
            )
    except FileNotFoundError:
        raise OutputError("no such file", source=source) from None
    except KeyError as exc:
        raise OutputError(f"not a motionsketch result (missing {exc})", source=source) from None
    except OSError as exc:
        raise OutputError(f"cannot read as HDF5: {exc}", source=source) from None
