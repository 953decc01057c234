"""The sweep's commands: ``msketch sweep`` (one solve per combination of values, on Dask),
and a sweep folder's table (``report --dir``) and figure (``plot --sweep``)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import typer

from motionsketch_cli import interrupts
from motionsketch_cli.cli.plot import figure_path, plot_sweep
from motionsketch_cli.cli.terminal import (
    allowed,
    err,
    fail,
    interactive,
    numeric,
    out,
    strict_json,
)
from motionsketch_cli.errors import OutputError, ProblemError, ProblemValueError, display_path
from motionsketch_cli.spec.limits import WORKERS_PER_CORE
from motionsketch_cli.sweep import engine as sweep_engine
from motionsketch_cli.sweep import plan as sweep_plan
from motionsketch_cli.sweep import worker as sweep_worker
from motionsketch_cli.sweep.summary import read_summary, table


def sweep(problem_files: list[Path], *, sets: list[str] | None, grid: Path | None,
          output: Path, workers: int | None, scheduler: str | None, resume: bool,
          method: str | None, serial: bool, quiet: bool,
          allow_outside: list[Path] | None) -> None:
    """``msketch sweep``: every run planned and checked before any starts, then run."""
    numeric()
    try:
        specs = list(sets or [])
        if grid is not None:
            specs += sweep_plan.grid_sets(grid)
        if method is not None:
            specs.append(f"solver.method={method}")
        parsed = [sweep_plan.parse_values(spec) for spec in specs]
        most = WORKERS_PER_CORE * (os.cpu_count() or 1)
        if workers is not None and workers > most:  # each imports the solver: 0.2 GiB
            raise ProblemValueError(f"{workers} worker processes on {os.cpu_count() or 1} "
                                    f"cores; at most {most} ({WORKERS_PER_CORE} a core)",
                                    field="--workers")
        if scheduler is not None:
            sweep_engine.check_scheduler(scheduler)
        # absolute: remote workers write where the sweep reads (their folder is not ours)
        output = output.absolute()
        has_dask = sweep_worker.dask_available()
        if has_dask and not serial and scheduler is None:
            sweep_worker.start_server()  # imports on the other core while the runs are planned
        # every run valid before any starts
        runs = sweep_plan.plan(problem_files, parsed, output, allow=allowed(allow_outside))
        inputs = [(file, "the problem file") for file in problem_files]
        sweep_plan.check_outputs(runs, output, [*inputs, *([(grid, "the grid file")]
                                                           if grid is not None else [])])
        if not (serial or has_dask):
            raise ProblemValueError("msketch sweep runs on Dask: pip install "
                                    "'motionsketch[sweep]' (or run it with --serial)",
                                    field="--scheduler" if scheduler else None)
        try:  # before any run: a folder that cannot be made (/proc/self/...) fails now
            output.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot make this folder: {exc.strerror or exc}; give another "
                              "folder with `-o`", source=display_path(output)) from None
    except ProblemError as exc:
        raise fail(exc) from None
    keys = [key for key, _ in parsed]
    interrupts.check()
    if interactive() and not quiet:
        from rich.progress import (  # the progress bar's library, on a terminal only
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        with Progress(TextColumn("[bold]sweep[/]"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=err.console, transient=True) as bar:
            task = bar.add_task("runs", total=len(runs))
            outcome = sweep_engine.run_sweep(
                runs, output, keys, workers=workers, scheduler=scheduler, resume=resume,
                serial=serial, progress=lambda done, _: bar.update(task, completed=done))
    else:
        outcome = sweep_engine.run_sweep(runs, output, keys, workers=workers,
                                         scheduler=scheduler, resume=resume, serial=serial)
    if not quiet:
        out.print(table(outcome.rows, keys), markup=False)
        out.print(f"{outcome.ran} runs done, {outcome.skipped} resumed; wrote "
                  f"{display_path(output / 'summary.csv')}")
    if outcome.interrupted:
        err.print(f"sweep interrupted ({outcome.interrupted}) after {len(outcome.rows)} of "
                  f"{len(runs)} runs; the finished ones are kept (--resume goes on)",
                  markup=False)
        raise typer.Exit(interrupts.exit_code() or 130)


def sweep_rows(folder: Path) -> tuple[list[dict], list[str]]:
    """A sweep folder's summary rows and its override keys (the columns before ``file``)."""
    path = folder / "summary.csv"
    try:
        return read_summary(path)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise OutputError(f"not a sweep folder: cannot read summary.csv ({exc})",
                          source=display_path(folder)) from None
    except ValueError:
        raise OutputError("not a sweep's summary.csv (no `file` column)",
                          source=display_path(path)) from None


def report_sweep(folder: Path, as_json: bool) -> None:
    """``msketch report --dir SWEEP``: one row per run."""
    numeric()
    rows, keys = sweep_rows(folder)
    if as_json:
        typer.echo(strict_json(rows))
    else:
        out.print(f"sweep in {display_path(folder)}: {len(rows)} runs", markup=False)
        out.print(table(rows, keys), markup=False)


def plot_sweep_folder(folder: Path, output: Path, x: str | None) -> None:
    """``msketch plot --sweep DIR``: the final-state error against k (or ``x``) per N."""
    numeric()
    try:
        output = figure_path(output, folder.name or "sweep",
                             avoid=[(folder / "summary.csv", "the sweep's summary")])
        rows, keys = sweep_rows(folder)
        if not keys:
            raise OutputError("the sweep set no key to draw against", source=display_path(folder))
        if x is not None and x not in keys:
            raise OutputError(f"`{x}` is not a key of this sweep ({', '.join(keys)})",
                              field="--x")
        try:
            figure = plot_sweep(rows, keys, output, x=x)
        except OutputError as exc:  # its numbers: the summary's
            raise exc.located(display_path(folder / "summary.csv")) from None
    except ProblemError as exc:
        raise fail(exc) from None
    out.print(f"wrote {display_path(figure)}", markup=False)
