"""The ``msketch`` command (typer only): parse, call the core, print, set the exit code.

Exit codes: 0 done; 1 the solve did not deliver (stationary sketch, diverged, F
lost rank, Newton failed; the result is still written); 2 bad input (problem
file, options, output path, a damaged result file), one line on stderr, no
traceback; 3 an internal error (a bug: one line, the traceback with
``MSKETCH_DEBUG=1``); 130 / 143 interrupted by Ctrl-C / SIGTERM (what was
computed is written).
"""

from __future__ import annotations

import csv
import functools
import json
import math
import numbers
import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from motionsketch_cli import interrupts, load
from motionsketch_cli.cli.plot import figure_path, plot_result, plot_sweep
from motionsketch_cli.cli.report import report_table, summary_table
from motionsketch_cli.controls.timing import TimingError
from motionsketch_cli.errors import (
    OutputError,
    ProblemError,
    ProblemValueError,
    display_path,
    one_line,
)
from motionsketch_cli.inspect import inspect
from motionsketch_cli.io import cache
from motionsketch_cli.io.atomic import output_beside
from motionsketch_cli.io.cache import cache_dir, clear_cache, native_libraries
from motionsketch_cli.io.export import export, export_path
from motionsketch_cli.io.moveit import import_moveit
from motionsketch_cli.io.retime import retime as retime_result
from motionsketch_cli.io.store import ResultWriter, prepare_output, read_result
from motionsketch_cli.io.summary import report_dict, summary_rows
from motionsketch_cli.io.viewer import write_view
from motionsketch_cli.load import compile_problem
from motionsketch_cli.pipeline import solve as run_solve
from motionsketch_cli.spec.settings import native_options, resolve_settings
from motionsketch_cli.status import Status, exit_code
from motionsketch_cli.sweep import engine as sweep_engine
from motionsketch_cli.sweep import plan as sweep_plan
from motionsketch_cli.sweep import worker as sweep_worker
from motionsketch_cli.sweep.summary import read_summary, table
from motionsketch_cli.version import __version__

app = typer.Typer(
    name="msketch",
    help="Plan robot motions with the geometric heat flow (MotionSketch).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console(highlight=False, soft_wrap=True, emoji=False)  # `A:b:N` stays text
err = Console(stderr=True, highlight=False, soft_wrap=True, emoji=False)
#: Default wall-time budget of a symbolic compile (seconds); ``--compile-timeout`` overrides.
COMPILE_TIMEOUT = 120.0
#: Most local sweep workers a core (``--workers``): 100,000 processes were started as asked.
WORKERS_PER_CORE = 4
#: The exit code of an internal error (a bug), distinct from bad input (2).
EXIT_INTERNAL = 3
#: ``--allow-outside PATH`` of solve, check and sweep: a file (a URDF) or folder outside the
#: problem file's own that its fields may name; without it a file there is refused.
AllowOutside = Annotated[list[Path] | None, typer.Option(
    "--allow-outside", readable=False, metavar="PATH",
    help="Let the problem file name files (robot.urdf) in this file or folder, outside "
    "its own folder (repeatable) [default: only files beside it].")]


def _allowed(paths: list[Path] | None) -> tuple[str, ...]:
    """The ``--allow-outside`` paths, absolute (a sweep's workers run elsewhere)."""
    return tuple(os.fspath(path.absolute()) for path in paths or ())


def _guarded(command: Callable[..., None]) -> Callable[..., None]:
    """A command that ends with one line and exit 130 / 143 when interrupted (Ctrl-C, SIGTERM)
    outside the stages that keep their work (the flow, the steady solve)."""

    @functools.wraps(command)
    def guarded(*args: Any, **kwargs: Any) -> None:
        try:
            command(*args, **kwargs)
        except KeyboardInterrupt as exc:
            raise typer.Exit(_interrupted(exc)) from None

    return guarded


def _fail(exc: ProblemError) -> typer.Exit:
    """Exit 2 with the error's one line -- unless an interruption came first: a library that
    swallowed a Ctrl-C can leave its work wrong (sympy, interrupted while it simplified a
    sketch, handed back an infinite value), and the error is that interruption's."""
    interrupts.check()
    err.print(str(exc), markup=False)
    return typer.Exit(2)


def _interactive() -> bool:
    return sys.stderr.isatty() and not os.environ.get("CI")


def _version(value: bool) -> None:
    if value:
        out.print(f"msketch {__version__}")
        raise typer.Exit()


def _compile_limit(seconds: float | None) -> float:
    import math

    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise ProblemValueError(f"expected a positive number of seconds, got {seconds:g}",
                                field="--compile-timeout")
    return COMPILE_TIMEOUT if seconds is None else seconds


def _memory_limit(gib: float | None) -> int | None:
    import math

    if gib is None:
        return None
    if not (math.isfinite(gib) and gib > 0):
        raise ProblemValueError(f"expected a positive number of GiB, got {gib:g}",
                                field="--max-memory")
    return int(gib * 2**30)


def _load(problem_file: Path, *, use_cache: bool, timeout: float, native: Any,
          allow: tuple[str, ...] = ()):
    """Read, validate and compile (through the cache) within the compile budget."""
    try:
        with interrupts.deadline(timeout):
            return cache.load_problem_cached(problem_file, use_cache=use_cache,
                                             native=native, allow=allow)
    except interrupts.DeadlineExceeded:
        raise ProblemValueError(
            f"compiling took longer than {timeout:g} s: the expressions are too large for the "
            "symbolic compile; simplify them, or allow more time with --compile-timeout",
            source=display_path(problem_file)) from None


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Plan robot motions with the geometric heat flow (MotionSketch)."""


def strict_json(value: Any) -> str:
    """``value`` as strict JSON (RFC 8259): a number that is not finite (a result's NaN or
    inf) as null, anything else JSON does not know as its text."""
    def plain(v: Any) -> Any:
        if v is None or isinstance(v, (str, bool)):
            return v
        if isinstance(v, numbers.Integral):
            return int(v)
        if isinstance(v, numbers.Real):
            return float(v) if math.isfinite(v) else None
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items()}
        if hasattr(v, "tolist"):  # a numpy array or scalar
            return plain(v.tolist())
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return str(v)

    return json.dumps(plain(value), indent=2, allow_nan=False)


importer = typer.Typer(help="Write a problem file from another tool's files.",
                       no_args_is_help=True)
app.add_typer(importer, name="import")


@importer.command("moveit")
@_guarded
def import_moveit_command(
    request: Annotated[Path, typer.Argument(help="A MoveIt MotionPlanRequest (YAML).")],
    scene: Annotated[Path, typer.Argument(help="A MoveIt PlanningScene (YAML).")],
    output: Annotated[Path, typer.Option(
        "-o", "--output", help="The problem file to write (its scene beside it).")],
    robot: Annotated[str | None, typer.Option(
        help="An example-robot-data name or a URDF file [default: recognised from the "
        "joint names (the Panda's)].")] = None,
) -> None:
    """Write a problem file from a MoveIt request and scene (the start and the goal in joints,
    the scene's obstacles kept from the robot's collision spheres)."""
    try:
        written, notes = import_moveit(request, scene, output, robot)
    except ProblemError as exc:
        raise _fail(exc) from None
    for note in notes:
        err.print(one_line(note), markup=False)
    out.print("wrote " + ", ".join(display_path(p) for p in written), markup=False)


@app.command()
@_guarded
def solve(
    problem_file: Annotated[Path, typer.Argument(help="Problem YAML file.", readable=False)],
    output: Annotated[Path | None, typer.Option(
        "-o", "--output", help="Result file [default: results/NAME.h5].")] = None,
    points: Annotated[int | None, typer.Option(
        help="Grid points in t (overrides solver.points).")] = None,
    s_max: Annotated[float | None, typer.Option(
        "--s-max", help="Flow time to stop at (solver.s_max).")] = None,
    k: Annotated[float | None, typer.Option(
        "--k", help="Penalty k (overrides metric.k).")] = None,
    snapshots: Annotated[int | None, typer.Option(
        help="Curves stored along s (solver.snapshots).")] = None,
    method: Annotated[str | None, typer.Option(
        help="flow (the GHF to s_max), steady (Newton on s -> oo) or auto (flow, then "
        "Newton) (solver.method).")] = None,
    discretisation: Annotated[str | None, typer.Option(
        help="The steady solve's: chebyshev (collocation on Chebyshev nodes) or differences "
        "(on the points) (solver.discretisation).")] = None,
    nodes: Annotated[int | None, typer.Option(
        help="Chebyshev nodes of the steady solve, 0 for adaptive (solver.nodes).")] = None,
    tolerance: Annotated[float | None, typer.Option(
        help="The largest final-state error of the delivered path that reaches the goal; "
        "beyond it the solve ends missed, exit 1 (solver.tolerance).")] = None,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="No progress, no summary.")] = False,
    force: Annotated[bool, typer.Option(
        "--force", help="Solve even if Chow's rank condition fails along the sketch.")] = False,
    no_cache: Annotated[bool, typer.Option(
        "--no-cache", help="Compile afresh; neither read nor write the compile cache.")] = False,
    max_memory: Annotated[float | None, typer.Option(
        "--max-memory", help="Refuse a solve whose estimated memory exceeds this many GiB "
        "[default: $MSKETCH_MAX_MEMORY or 4].")] = None,
    compile_timeout: Annotated[float | None, typer.Option(
        "--compile-timeout", help=f"Give up a symbolic compile after this many seconds "
        f"[default: {COMPILE_TIMEOUT:g}].")] = None,
    allow_outside: AllowOutside = None,
) -> None:
    """Solve a problem: deform the sketch by the GHF, extract and follow the controls."""
    try:
        limit, timeout = _memory_limit(max_memory), _compile_limit(compile_timeout)
        avoid = (problem_file,)
        if output is not None:
            output = prepare_output(output, avoid=avoid)  # before any work
        # --no-cache: nor the native libraries (:mod:`native`): built, loaded, removed
        native = native_options(use_cache=not no_cache)
        problem, model = _load(problem_file, use_cache=not no_cache, timeout=timeout,
                               native=native, allow=_allowed(allow_outside))
        settings = resolve_settings(problem, model.n, points=points, s_max=s_max,
                                    snapshots=snapshots, method=method, k=k,
                                    max_memory=limit, discretisation=discretisation,
                                    nodes=nodes, native=native, tolerance=tolerance)
        # (refused before any file)
        interrupts.check()  # a Ctrl-C that an import or the loading swallowed
        with ResultWriter(output or Path("results") / f"{problem.name}.h5",
                          avoid=avoid) as writer:
            options = dict(model=model, settings=settings, force=force,
                           on_snapshot=writer.append)
            if _interactive() and not quiet:
                from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

                with Progress(TextColumn(f"[bold]{problem.name}[/] flow"), BarColumn(),
                              TextColumn("s = {task.completed:.3g} / {task.total:g}"),
                              TimeElapsedColumn(), console=err, transient=True) as bar:
                    total = (settings.steady.warm_s if settings.method == "steady"
                             else settings.flow.s_max)
                    task = bar.add_task("flow", total=total)
                    solution = run_solve(problem, progress=lambda s: bar.update(
                        task, completed=s), **options)
            else:
                solution = run_solve(problem, **options)
            target = writer.finish(solution)
    except ProblemError as exc:
        raise _fail(exc) from None
    if not quiet:
        out.print(report_table(read_result(target)))
        out.print(f"wrote {display_path(target)}", markup=False)
    where = display_path(problem_file)
    status = solution.status
    if status is Status.INTERRUPTED:
        err.print(one_line(f"{where}: {solution.message}"), markup=False)
    elif status is not Status.FINISHED:
        what = {Status.NEWTON_FAILED: "the steady solve failed",
                Status.UNDER_RESOLVED: "the plan is under-resolved",
                Status.COLLIDES: "the path enters an obstacle",
                Status.OUT_OF_LIMITS: "the path leaves the joint limits",
                Status.MISSED: "the path misses the goal"}.get(status,
                                                                  "the flow stopped early")
        err.print(one_line(f"{where}: {what} ({status}): {solution.message}"), markup=False)
    code = exit_code(status, interrupts.exit_code())
    if code:
        raise typer.Exit(code)


@app.command()
@_guarded
def report(
    result_file: Annotated[Path | None, typer.Argument(
        help="Result file written by `msketch solve` [default: summarise every result in "
        "--dir].", readable=False)] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
    folder: Annotated[Path, typer.Option(
        "--dir", readable=False,
        help="Folder of results to summarise when no file is given.")] = Path("results"),
) -> None:
    """Print the error table (the seed's Table II) and the summary of a result file, or with
    no file one row per result in ./results (newest first)."""
    if result_file is None and (folder / "summary.csv").is_file():  # a sweep's folder
        rows, keys = _sweep_rows(folder)
        if as_json:
            typer.echo(strict_json(rows))
        else:
            out.print(f"sweep in {display_path(folder)}: {len(rows)} runs", markup=False)
            out.print(table(rows, keys), markup=False)
        return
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
        raise _fail(exc) from None
    if as_json:
        typer.echo(strict_json(report_dict(result)))
    else:
        out.print(report_table(result))


@app.command()
@_guarded
def check(
    problem_file: Annotated[Path, typer.Argument(help="Problem YAML file.", readable=False)],
    depth: Annotated[int, typer.Option(min=0, max=6, help="Deepest Lie bracket for Chow's "
                                       "check.")] = 3,
    compile_timeout: Annotated[float | None, typer.Option(
        "--compile-timeout", help=f"Give up the symbolic compile after this many seconds "
        f"[default: {COMPILE_TIMEOUT:g}].")] = None,
    allow_outside: AllowOutside = None,
) -> None:
    """Validate a problem, print its F_c, F_f and G (eq. 7, 8) and check Chow's condition
    (with drift: the accessibility rank condition)."""
    try:
        timeout = _compile_limit(compile_timeout)
        with interrupts.deadline(timeout):
            problem = load.load_problem(problem_file, allow=_allowed(allow_outside))
            model = compile_problem(problem, lie_depth=depth)
            found = inspect(problem, model, depth)
    except interrupts.DeadlineExceeded:
        raise _fail(ProblemValueError(
            f"compiling took longer than {timeout:g} s; allow more time with --compile-timeout",
            source=display_path(problem_file))) from None
    except ProblemError as exc:
        raise _fail(exc) from None
    out.print(found.headline)
    for line in found.lines:
        out.print(line, markup=False)
    if not found.chow.controllable:
        raise typer.Exit(1)


@app.command()
@_guarded
def sweep(
    problem_files: Annotated[list[Path], typer.Argument(help="Problem YAML files.",
                                                        readable=False)],
    sets: Annotated[list[str] | None, typer.Option(
        "--set", help="KEY=V1,V2,... or KEY=A:B:N (a linear range), any key of the problem "
        "file, e.g. metric.k=100,300 (repeatable: the Cartesian product).")] = None,
    grid: Annotated[Path | None, typer.Option(
        "--grid", readable=False,
        help="A YAML file {KEY: [values] or 'A:B:N', ...}: the same as --set.")]
    = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder of the results and "
                                         "summary.csv.")] = Path("results/sweep"),
    workers: Annotated[int | None, typer.Option(
        min=1, help="Worker processes of the local Dask cluster [default: one per core].")]
    = None,
    scheduler: Annotated[str | None, typer.Option(
        help="A running Dask scheduler (tcp://HOST:8786) instead of a local cluster.")] = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Skip runs whose result file is complete (same overrides and problem "
        "text).")] = False,
    method: Annotated[str | None, typer.Option(
        help="Override solver.method of every run.")] = None,
    serial: Annotated[bool, typer.Option(
        "--serial", help="Run in this process, one after the other (no Dask).")] = False,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="No progress, no table.")] = False,
    allow_outside: AllowOutside = None,
) -> None:
    """Sweep parameters: one solve per combination of --set values over every file, on Dask."""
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
        runs = sweep_plan.plan(problem_files, parsed, output, allow=_allowed(allow_outside))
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
        raise _fail(exc) from None
    keys = [key for key, _ in parsed]
    interrupts.check()
    if _interactive() and not quiet:
        from rich.progress import (  # the progress bar's library, on a terminal only
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        with Progress(TextColumn("[bold]sweep[/]"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=err, transient=True) as bar:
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


cache_app = typer.Typer(help="The compile cache of generated numpy code.", no_args_is_help=True)
app.add_typer(cache_app, name="cache")


@cache_app.command("clear")
@_guarded
def cache_clear() -> None:
    """Remove every entry of the compile cache."""
    out.print(f"removed {clear_cache()} entries from {cache_dir()}")


@cache_app.command("info")
@_guarded
def cache_info() -> None:
    """Show where the compile cache is and how many entries it holds."""
    folder = cache_dir()
    counts = {sub: len(list((folder / sub).glob("*.json"))) for sub in ("code", "problems")}
    out.print(f"{folder}: {counts['code']} compiled problems, {counts['problems']} problem files, "
              f"{len(native_libraries())} native libraries")


@app.command()
@_guarded
def plot(
    result_file: Annotated[Path | None, typer.Argument(
        help="Result file written by `msketch solve`.", readable=False)] = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="Figure file (png, pdf, svg).")]
    = Path("motionsketch.png"),
    coords: Annotated[list[str] | None, typer.Option(
        "--coords", help="A pair of state names to draw, e.g. --coords th1,th2 "
        "(repeatable) [default: first two and last two states].")] = None,
    curves: Annotated[int, typer.Option(min=0, help="Intermediate flow curves drawn.")] = 5,
    sweep_dir: Annotated[Path | None, typer.Option(
        "--sweep", readable=False, help="A sweep's folder: its summary.csv's final-state "
        "error against k (or --x KEY) for each N (the other overrides).")] = None,
    x: Annotated[str | None, typer.Option("--x", help="The sweep's key on the x axis.")]
    = None,
) -> None:
    """Draw the planned and followed paths and the flow's curves (like the seed's Figs. 2-7),
    or with --sweep DIR a sweep's final-state errors."""
    if sweep_dir is not None:
        figure = _plot_sweep(sweep_dir, output, x)
        out.print(f"wrote {display_path(figure)}", markup=False)
        return
    if result_file is None:
        raise _fail(OutputError("give a result file, or --sweep DIR", field="RESULT_FILE"))
    try:  # before any work: never onto the result itself, a link, a pipe; a folder takes it
        output = figure_path(output, result_file.stem,
                             avoid=[(result_file, "the result file")])
    except ProblemError as exc:
        raise _fail(exc) from None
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
        raise _fail(exc.located(display_path(result_file))) from None
    out.print(f"wrote {display_path(figure)}", markup=False)


@app.command("export")
@_guarded
def export_command(
    result_file: Annotated[Path, typer.Argument(help="Result file written by `msketch solve`.",
                                                readable=False)],
    form: Annotated[str, typer.Option("--format", help="csv, json (a ROS JointTrajectory) "
                                      "or moveit (a MoveIt RobotTrajectory YAML).")] = "json",
    output: Annotated[Path | None, typer.Option("-o", "--output", help="File to write "
                                                "[default: beside the result]")] = None,
) -> None:
    """Write the timed trajectory (trajectory/), else the delivered path on its grid, for a
    robot's software."""
    try:
        target = export_path(output, result_file, form)
        motion = export(read_result(result_file), form, target)
    except ProblemError as exc:
        raise _fail(exc.located(display_path(result_file))) from None
    out.print(f"wrote {display_path(target)} ({len(motion.t)} points of the {motion.origin})",
              markup=False)


@app.command()
@_guarded
def view(
    result_file: Annotated[Path, typer.Argument(help="Result file written by `msketch solve`.",
                                                readable=False)],
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Page to write "
                                                "[default: RESULT.html beside it]")] = None,
) -> None:
    """Write one self-contained HTML page (offline) of the result: the robot moving along
    its path, the flow deforming the sketch on a slider, the controls and errors."""
    try:
        target = output_beside(output, result_file, ".html")
        size = write_view(read_result(result_file), target)
    except ProblemError as exc:
        raise _fail(exc.located(display_path(result_file))) from None
    out.print(f"wrote {display_path(target)} ({size / 2**20:.1f} MiB)", markup=False)


@app.command()
@_guarded
def retime(
    result_file: Annotated[Path, typer.Argument(help="Result file written by `msketch solve`.",
                                                readable=False)],
    velocity: Annotated[str | None, typer.Option(help="Velocity limits, one per state "
                                                 "(comma-separated) or one for all.")] = None,
    acceleration: Annotated[str | None, typer.Option(help="Acceleration limits, likewise.")]
    = None,
    jerk: Annotated[str | None, typer.Option(help="Jerk limits, likewise (a minimum-jerk "
                                             "blend instead of toppra's timing).")] = None,
    samples: Annotated[int, typer.Option(help="Samples per grid interval.")] = 4,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Result file to "
                                                "write [default: the result itself]")] = None,
) -> None:
    """Time the delivered path under joint velocity and acceleration limits (toppra) and
    store it as trajectory/ (limits not given: those of the trajectory/ it has)."""
    try:
        target, trajectory = retime_result(result_file, output, velocity, acceleration,
                                           samples, jerk)
    except ProblemError as exc:
        raise _fail(exc.located(display_path(result_file))) from None
    except TimingError as exc:
        err.print(f"{display_path(result_file)}: not timed: {exc}", markup=False)
        raise typer.Exit(1) from None
    out.print(f"wrote {display_path(target)}: {trajectory.duration:.4g} s", markup=False)


def _sweep_rows(folder: Path) -> tuple[list[dict], list[str]]:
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


def _plot_sweep(folder: Path, output: Path, x: str | None) -> Path:
    try:
        output = figure_path(output, folder.name or "sweep",
                             avoid=[(folder / "summary.csv", "the sweep's summary")])
        rows, keys = _sweep_rows(folder)
        if not keys:
            raise OutputError("the sweep set no key to draw against", source=display_path(folder))
        if x is not None and x not in keys:
            raise OutputError(f"`{x}` is not a key of this sweep ({', '.join(keys)})",
                              field="--x")
        try:
            return plot_sweep(rows, keys, output, x=x)
        except OutputError as exc:  # its numbers: the summary's
            raise exc.located(display_path(folder / "summary.csv")) from None
    except ProblemError as exc:
        raise _fail(exc) from None


def _note(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings (a discarded cache entry) as one line on stderr, no source line."""
    err.print(one_line(f"msketch: note: {message}"), markup=False)


def _interrupted(exc: KeyboardInterrupt | None) -> int:
    err.print(f"msketch: interrupted ({interrupts.name(exc)}); nothing was written",
              markup=False)
    return interrupts.exit_code()


def run(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); returns the exit code.

    Every failure is one line on stderr: a usage error (exit 2), an interruption
    (130 / 143) or, for a bug, ``internal error`` (exit 3; ``MSKETCH_DEBUG=1``
    shows the traceback).
    """
    import numpy as np

    np.seterr(all="ignore")  # non-finite values are checked and reported explicitly
    warnings.showwarning = _note
    try:
        code = typer.main.get_command(app).main(args=argv, prog_name="msketch",
                                                 standalone_mode=False)
        return code if isinstance(code, int) else 0
    except ProblemError as exc:
        if interrupts.received():  # its consequence (see _fail)
            return _interrupted(None)
        err.print(str(exc), markup=False)
        return 2
    except KeyboardInterrupt as exc:
        return _interrupted(exc)
    except SystemExit:
        raise
    except Exception as exc:  # noqa: BLE001
        interrupted = interrupts.cause(exc)
        if interrupted is not None:  # wrapped by an import: still an interruption
            return _interrupted(interrupted)
        if hasattr(exc, "format_message") and hasattr(exc, "exit_code"):
            # a usage error of click (or of typer's copy of it): one line, not a box
            if type(exc).__name__ == "NoArgsIsHelpError":  # typer has printed the help
                return int(exc.exit_code)
            err.print(f"msketch: {' '.join(exc.format_message().split())}", markup=False)
            return int(exc.exit_code)
        if type(exc).__name__ == "Abort":  # end of input at a prompt
            err.print("msketch: aborted", markup=False)
            return 1
        if os.environ.get("MSKETCH_DEBUG"):
            raise
        text = " ".join(str(exc).split())[:200]
        err.print(f"msketch: internal error ({type(exc).__name__}: {text}); please report it"
                  " (MSKETCH_DEBUG=1 shows the traceback)", markup=False)
        return EXIT_INTERNAL
