"""The error report of a stored result (a Table II-like table, or JSON), and the summary of
a folder of results.

Reads only :class:`StoredResult` values, so it reports exactly what the files hold.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from rich.console import Group
from rich.table import Table
from rich.text import Text

from motionsketch_cli.controls.landing import LANDED
from motionsketch_cli.errors import display_path, printable
from motionsketch_cli.io.store import StoredResult
from motionsketch_cli.io.summary import report_dict, result_summary, summary_rows, timing_summary

__all__ = ["report_dict", "report_table", "result_summary", "summary_rows", "summary_table"]

SUMMARY = (
    ("final_state_error", "final-state error |x(T) - goal|"),
    ("max_admissibility", "max admissibility residual |F_c^T v_t|/|v_t|"),
    ("max_constraint", "max |q(v)|, planned path"),
    ("max_constraint_followed", "max |q(x)|, followed path"),
    ("length", "length in G (eq. 5)"),
    ("energy", "control energy int |u|^2 dt"),
    ("weighted_energy", "weighted effort int sum w_i u_i^2 dt"),
    ("min_clearance", "min clearance to obstacles, followed path"),
    ("max_limit_excess", "max excess over the joint limits, followed path"),
    ("max_control_excess", "max excess of the controls over the torque limits"),
    ("integration_error", "estimated integration error of the followed path"),
)


#: The terminal width the tables fit (a result's states as columns where they fit in it).
WIDTH = 80


def _text(value: Any) -> Text:
    """A string from the file as rich text: printable, its markup (``[red]``) not read."""
    return Text(printable(value))


def _g(value: Any, spec: str = "g") -> str:
    """A number of ``solver/`` in the format ``spec``; ``?`` where the file has none (the
    layout's later keys are absent from older files)."""
    return format(value, spec) if isinstance(value, (int, float)) else "?"


def report_table(result: StoredResult) -> Group:
    """The report for a terminal: the mean errors as in the seed's Table II, then a summary.
    Every string of the file is shown as text: printable (:func:`errors.printable`), its
    rich markup escaped; a plan that did not deliver (missed, collides, ...) stands out in red."""
    style = "green" if result.status == "finished" else "bold red"
    title = Text.assemble((printable(result.name), "bold"), "  ",
                          (printable(f"[{result.status}]"), style),
                          printable(f" {result.message}"))
    corrected = result.errors_corrected
    rows = [("GHF controls" if corrected else _text(result.name), result.mean_abs)]
    if corrected is not None:
        rows.append(("corrected", result.mean_abs_corrected))
    table = Table(title="mean over t of |followed - planned| (the seed's Table II)",
                  title_justify="left")
    case = max(len(str(label)) for label, _ in rows)
    if case + sum(max(len(name), 8) + 3 for name in result.state) + 4 <= WIDTH:
        table.add_column("case")
        for name in result.state:
            table.add_column(_text(name), justify="right")
        for label, values in rows:
            table.add_row(label, *(f"{e:.2e}" for e in values))
    else:  # too many states for the seed's layout: one row per state, every digit kept
        table.add_column("state")
        for label, _ in rows:
            table.add_column(label, justify="right")
        for j, name in enumerate(result.state):
            table.add_row(_text(name), *(f"{values[j]:.2e}" for _, values in rows))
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
    if result.worst_pair:
        notes.append(_text(f"closest approach of the delivered path: {result.worst_pair}"))
    if corrected is not None:
        pure = result.errors.get("max_constraint_followed", 0.0)
        worse = corrected.get("max_constraint_followed", 0.0)
        if worse > 10 * pure + 1e-9:
            notes.append(Text(f"note: the corrected path violates the holonomic constraints more "
                              f"than the GHF one (max |q| {worse:.2e} against {pure:.2e})",
                              style="yellow"))
        miss = corrected.get("final_state_error", 0.0)
        if result.solver.get("correction_landed") and miss > LANDED:
            # the landing's own integration on the grid said landed; the independent one not
            notes.append(Text(f"note: the landed controls, integrated independently (DOP853), "
                              f"miss the goal by {miss:.2e}: more than the landing's own "
                              f"{LANDED:g} (an unstable system amplifies its grid defects)",
                              style="yellow"))
        notes.append(_text(f"correction: {result.solver.get('correction_message', '')}"))
    if result.trajectory is not None:
        notes.append(_text(timing_line(result.trajectory)))
    s = result.solver
    newton = (f", Newton {s['newton_iterations']} iterations"
              if "newton_iterations" in s else "")
    if s.get("descent"):  # the flow is the descent's implicit steps
        flow = f"descent to s = {_g(s.get('s_max'))} in {s.get('steps')} implicit steps"
    elif s.get("method") == "steady":  # the pseudo-transient warm-up, not scipy's
        flow = f"warm-up to s = {_g(s.get('s_max'))} in {s.get('steps')} backward-Euler steps"
    else:
        flow = f"s_max = {_g(s.get('s_max'))}, {s.get('integrator')}, {s.get('steps')} steps"
    solver = _text(
        f"solver: {s.get('method', 'flow')}, N = {s.get('points')}, "
        f"k = {_g(s.get('k'))} ({s.get('form')} metric), {flow}{newton}"
        + (f", with drift over [0, {_g(s.get('horizon', 1.0))}], landing by least "
           f"{s.get('landing', 'change')}" if s.get("drift") else "")
        + "; "
        f"solve {_g(s.get('wall_time_s'), '.3f')} s, "
        f"compile {_g(s.get('compile_time_s'), '.3f')} s"
    )
    return Group(title, table, summary, *notes, solver)


def timing_line(trajectory: dict[str, Any]) -> str:
    """One line of a timed path: its duration and each derivative's largest ratio to its
    limit (over t and the joints)."""
    summary = timing_summary(trajectory)
    return (f"timed ({summary['source']} path, {summary['method']}): "
            f"{summary['duration']:.4g} s; " + ", ".join(
                f"max |{key}| / limit {summary[f'max_{key}_ratio']:.4f}"
                for key in ("velocity", "acceleration", "jerk") if f"max_{key}_ratio" in summary))


#: The terminal table's columns: (key, header).
_SHORT = (("file", "file"), ("status", "status"), ("method", "method"), ("points", "N"),
          ("k", "k"), ("form", "form"), ("final_state_error", "final err"),
          ("final_state_error_corrected", "landed"), ("max_mean_abs", "mean_abs"),
          ("energy", "energy"), ("wall_time_s", "solve s"))


def summary_table(rows: list[dict[str, Any]], folder: Path) -> str:
    """The rows of :func:`summary_rows` as fixed-width text (as wide as it needs: it is read
    on a terminal and by scripts alike), then one line per file that is not a result."""

    def cell(key: str, value: Any) -> str:
        if value is None:
            return "-"
        if isinstance(value, float):
            return f"{value:.4g}" if key in ("energy", "k", "wall_time_s") else f"{value:.2e}"
        return printable(value)  # a file's name or text: no ESC reaches the terminal

    table = [[header for _, header in _SHORT]]
    table += [[cell(key, row[key]) for key, _ in _SHORT] for row in rows if "error" not in row]
    widths = [max(len(line[i]) for line in table) for i in range(len(_SHORT))]
    left = {"file", "status", "method", "form"}
    lines = [f"results in {printable(display_path(folder))} (newest first)"]
    for j, line in enumerate(table):
        lines.append("  ".join(text.ljust(w) if key in left else text.rjust(w)
                               for text, w, (key, _) in zip(line, widths, _SHORT, strict=True))
                     .rstrip())
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    lines += [printable(f"{row['file']}: not a result: {row['error']}")
              for row in rows if "error" in row]
    return "\n".join(lines)
