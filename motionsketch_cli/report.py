"""The error report of a stored result: a Table II-like table, or JSON.

Reads only a :class:`StoredResult`, so it reports exactly what the file holds.
"""

from __future__ import annotations

import math
from typing import Any

from rich.console import Group
from rich.table import Table
from rich.text import Text

from .store import StoredResult

SUMMARY = (
    ("final_state_error", "final-state error |x(1) - goal|"),
    ("max_admissibility", "max admissibility residual |F_c^T v_t|/|v_t|"),
    ("max_constraint", "max |q(v)|, planned path"),
    ("max_constraint_followed", "max |q(x)|, followed path"),
    ("length", "length in G (eq. 5)"),
    ("energy", "control energy int |u|^2 dt"),
    ("min_clearance", "min clearance to obstacles, followed path"),
)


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
    }


def report_table(result: StoredResult) -> Group:
    """The report for a terminal: the mean errors as in the seed's Table II, then a summary."""
    title = Text.assemble((result.name, "bold"), f"  [{result.status}] {result.message}")
    table = Table(title="mean over t of |followed - planned| (the seed's Table II)",
                  title_justify="left")
    table.add_column("case")
    for name in result.state:
        table.add_column(name, justify="right")
    corrected = result.errors_corrected
    table.add_row("GHF controls" if corrected else result.name,
                  *(f"{e:.2e}" for e in result.mean_abs))
    if corrected is not None:
        table.add_row("corrected", *(f"{e:.2e}" for e in result.mean_abs_corrected))
    summary = Table(show_header=False, box=None, pad_edge=False)
    summary.add_column()
    summary.add_column(justify="right")
    if corrected is not None:
        summary.add_column(justify="right")
        summary.add_row("", "GHF controls", "corrected")

    def cell(errors: dict[str, float], key: str) -> str:
        value = errors.get(key, math.nan)
        return f"{value:.4g}" if key in ("length", "energy") else f"{value:.2e}"

    for key, label in SUMMARY:
        if key in result.errors and math.isfinite(result.errors[key]):
            cells = [cell(result.errors, key)]
            if corrected is not None and key != "length":
                cells.append(cell(corrected, key))
            summary.add_row(label, *cells)
    notes = []
    if corrected is not None:
        pure = result.errors.get("max_constraint_followed", 0.0)
        worse = corrected.get("max_constraint_followed", 0.0)
        if worse > 10 * pure + 1e-9:
            notes.append(Text(f"note: the corrected path violates the holonomic constraints more "
                              f"than the GHF one (max |q| {worse:.2e} against {pure:.2e})",
                              style="yellow"))
        notes.append(Text(f"correction: {result.solver.get('correction_message', '')}"))
    s = result.solver
    newton = (f", Newton {s['newton_iterations']} iterations"
              if "newton_iterations" in s else "")
    if s.get("method") == "steady":  # the flow is the pseudo-transient warm-up, not scipy's
        flow = f"warm-up to s = {s.get('s_max'):g} in {s.get('steps')} backward-Euler steps"
    else:
        flow = f"s_max = {s.get('s_max'):g}, {s.get('integrator')}, {s.get('steps')} steps"
    solver = Text(
        f"solver: {s.get('method', 'flow')}, N = {s.get('points')}, "
        f"k = {s.get('k'):g} ({s.get('form')} metric), {flow}{newton}; "
        f"solve {s.get('wall_time_s', float('nan')):.3f} s, "
        f"compile {s.get('compile_time_s', float('nan')):.3f} s"
    )
    return Group(title, table, summary, *notes, solver)
