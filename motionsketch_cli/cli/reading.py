"""The commands that read a result file: ``report``, ``plot``, ``export`` and ``retime``
(``view``'s page is :mod:`cli.viewing`'s).  None imports the solver."""

from __future__ import annotations

from pathlib import Path

import typer

from motionsketch_cli.cli.plot import figure_path, plot_result
from motionsketch_cli.cli.report import report_table, summary_table
from motionsketch_cli.cli.terminal import err, fail, numeric, out, strict_json
from motionsketch_cli.controls.timing import TimingError
from motionsketch_cli.errors import OutputError, ProblemError, display_path
from motionsketch_cli.io.export import export, export_path
from motionsketch_cli.io.retime import retime as retime_result
from motionsketch_cli.io.store import read_result
from motionsketch_cli.io.summary import report_dict, summary_rows


def report(result_file: Path | None, *, as_json: bool, folder: Path) -> None:
    """``msketch report``: a result's error table and summary, or a folder's results."""
    numeric()
    if result_file is None:
        rows = summary_rows(folder) if folder.is_dir() else []
        if as_json:
            typer.echo(strict_json(rows))
        elif not rows:
            out.print(f"no results in {display_path(folder)}: `msketch solve FILE.yaml` writes "
                      "them there")
        else:
            out.print(summary_table(rows, folder), markup=False)
        return
    try:
        result = read_result(result_file)
    except ProblemError as exc:
        raise fail(exc) from None
    if as_json:
        typer.echo(strict_json(report_dict(result)))
    else:
        out.print(report_table(result))


def plot(result_file: Path, *, output: Path, coords: list[str] | None, curves: int) -> None:
    """``msketch plot RESULT``: the planned, followed and landed paths and the flow's
    curves."""
    numeric()
    try:  # before any work: never onto the result itself, a link, a pipe; a folder takes it
        output = figure_path(output, result_file.stem,
                             avoid=[(result_file, "the result file")])
    except ProblemError as exc:
        raise fail(exc) from None
    try:
        result = read_result(result_file)
        pairs = []
        for pair in coords or []:
            parts = [p.strip() for p in pair.split(",")]
            unknown = [p for p in parts if p not in result.state]
            if len(parts) != 2 or unknown:
                raise OutputError(f"expected two state names from {list(result.state)} "
                                  f"separated by a comma, got `{pair}`", field="--coords")
            pairs.append((result.state.index(parts[0]), result.state.index(parts[1])))
        figure = plot_result(result, output, pairs=pairs or None, curves=curves)
    except ProblemError as exc:
        raise fail(exc.located(display_path(result_file))) from None
    out.print(f"wrote {display_path(figure)}", markup=False)


def export_file(result_file: Path, *, form: str, output: Path | None) -> None:
    """``msketch export``: the trajectory (or the plan) as CSV, JSON or MoveIt YAML."""
    numeric()
    try:
        target = export_path(output, result_file, form)
        motion = export(read_result(result_file), form, target)
    except ProblemError as exc:
        raise fail(exc.located(display_path(result_file))) from None
    out.print(f"wrote {display_path(target)} ({len(motion.t)} points of the {motion.origin})",
              markup=False)


def retime(result_file: Path, *, velocity: str | None, acceleration: str | None,
           jerk: str | None, samples: int, output: Path | None) -> None:
    """``msketch retime``: the delivered path timed under the limits, stored as
    trajectory/; exit 1 where it cannot be timed."""
    numeric()
    try:
        target, trajectory = retime_result(result_file, output, velocity, acceleration,
                                           samples, jerk)
    except ProblemError as exc:
        raise fail(exc.located(display_path(result_file))) from None
    except TimingError as exc:
        err.print(f"{display_path(result_file)}: not timed: {exc}", markup=False)
        raise typer.Exit(1) from None
    out.print(f"wrote {display_path(target)}: {trajectory.duration:.4g} s", markup=False)
