"""A stored result's headline numbers, as plain data: the one summary that ``msketch report
--json``, ``report --dir`` and a sweep's ``summary.csv`` are made of (:func:`result_summary`,
:func:`report_dict`, :func:`summary_rows`).  Reads only :class:`store.StoredResult` values,
so it reports exactly what the files hold."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.errors import ProblemError
from motionsketch_cli.io.store import StoredResult, read_result


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def report_dict(result: StoredResult) -> dict[str, Any]:
    """The report as plain data (what ``msketch report --json`` prints).

    Non-finite numbers (min_clearance without obstacles is +inf) become null,
    so that the output is strict JSON.
    """
    return {
        "file": result.path,
        "name": result.name,
        "version": result.version,
        "status": result.status,
        "message": result.message,
        "state": list(result.state),
        "controls": list(result.control_names),
        "errors": {
            "mean_abs": dict(zip(result.state, map(float, result.mean_abs), strict=True)),
            **{key: _finite_or_none(value) for key, value in result.errors.items()},
        },
        "solver": result.solver,
        **({} if result.errors_corrected is None else {"errors_corrected": {
            "mean_abs": dict(zip(result.state, map(float, result.mean_abs_corrected),
                                 strict=True)),
            **{key: _finite_or_none(value) for key, value in result.errors_corrected.items()},
        }}),
        **({} if result.trajectory is None else {"trajectory": timing_summary(
            result.trajectory)}),
    }


def timing_summary(trajectory: dict[str, Any]) -> dict[str, Any]:
    """A timed path's duration, source and method, and each derivative's largest ratio to its
    limit over t and the joints (the report's line and ``--json``)."""
    out = {"duration": float(trajectory["duration"]), "source": trajectory["source"],
           "method": trajectory["method"]}
    for key, derivative, limit in (("velocity", "qd", "velocity_limit"),
                                   ("acceleration", "qdd", "acceleration_limit"),
                                   ("jerk", "qddd", "jerk_limit")):
        if limit in trajectory:
            out[f"max_{key}_ratio"] = float(np.max(np.abs(trajectory[derivative])
                                                   / trajectory[limit], initial=0.0))
    return out


def result_summary(result: StoredResult) -> dict[str, Any]:
    """A result's headline numbers, as stored: the one summary ``report --dir`` and a sweep's
    ``summary.csv`` are both made of (``energy`` is the pure controls'; ``energy_corrected``
    None without a correction)."""
    s, corrected = result.solver, result.errors_corrected or {}
    return {"status": result.status, "method": s.get("method", "flow"),
            "points": s.get("points"), "k": s.get("k"), "form": s.get("form"),
            "final_state_error": result.errors.get("final_state_error", math.nan),
            "final_state_error_corrected": corrected.get("final_state_error", math.nan),
            "max_mean_abs": float(np.max(result.mean_abs)),
            "energy": result.errors.get("energy", math.nan),
            "energy_corrected": corrected.get("energy"),
            "wall_time_s": s.get("wall_time_s"), "compile_time_s": s.get("compile_time_s"),
            "message": result.message}


def _mtime(path: Path) -> float:
    """When ``path`` changed; a link whose target is gone (or any file that vanished) sorts
    last and gets its row saying why (:func:`io.store.read_result`)."""
    try:
        return path.stat().st_mtime
    except OSError:
        return -math.inf


def summary_rows(folder: Path) -> list[dict[str, Any]]:
    """One row per ``*.h5`` file in ``folder``, newest first: the summary of each result, or
    for a file that is not one, its name and why (``error``)."""
    files = sorted(((_mtime(f), f) for f in folder.glob("*.h5")),
                   key=lambda pair: (-pair[0], pair[1].name))
    rows = []
    for _, path in files:
        try:
            result = read_result(path)
        except ProblemError as exc:
            rows.append({"file": path.name, "error": exc.message})
            continue
        r = result_summary(result)
        energy = r["energy"] if r["energy_corrected"] is None else r["energy_corrected"]
        rows.append({
            "file": path.name, "name": result.name,
            **{key: r[key] for key in ("status", "method", "points", "k", "form")},
            **{key: _finite_or_none(r[key]) for key in (
                "final_state_error", "final_state_error_corrected", "max_mean_abs")},
            "energy": _finite_or_none(energy), "wall_time_s": r["wall_time_s"],
        })
    return rows
