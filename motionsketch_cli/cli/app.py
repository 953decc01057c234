"""The ``msketch`` command (typer only): its commands and options, parsed here; each command's
work is in the module it imports when it runs (:mod:`cli.solving`, :mod:`cli.reading`,
:mod:`cli.viewing`, :mod:`cli.sweeping`), so that ``msketch --help`` and a command that
reads a result import nothing of the solver (issue 34: the help in under 0.2 s).

Exit codes: 0 done; 1 the solve did not deliver (stationary sketch, diverged, F
lost rank, Newton failed; the result is still written); 2 bad input (problem
file, options, output path, a damaged result file), one line on stderr, no
traceback; 3 an internal error (a bug: one line, the traceback with
``MSKETCH_DEBUG=1``); 130 / 143 interrupted by Ctrl-C / SIGTERM (what was
computed is written).
"""

from __future__ import annotations

import functools
import os
import warnings
from pathlib import Path
from typing import Annotated, Any

import typer

from motionsketch_cli import interrupts
from motionsketch_cli.cli.terminal import err, fail, guarded, interrupted, note, out
from motionsketch_cli.errors import OutputError, ProblemError
from motionsketch_cli.spec.limits import COMPILE_TIMEOUT

#: typer's options for every command: help in click's plain format (rich's, with its
#: boxes, imports 0.12 s of markdown and layout before a line is printed)
PLAIN = dict(no_args_is_help=True, rich_markup_mode=None)
app = typer.Typer(
    name="msketch",
    help="Plan robot motions with the geometric heat flow (MotionSketch).",
    add_completion=False,
    pretty_exceptions_enable=False,
    **PLAIN,
)
#: The exit code of an internal error (a bug), distinct from bad input (2).
EXIT_INTERNAL = 3
#: ``--allow-outside PATH`` of solve, check and sweep: a file (a URDF) or folder outside the
#: problem file's own that its fields may name; without it a file there is refused.
AllowOutside = Annotated[list[Path] | None, typer.Option(
    "--allow-outside", readable=False, metavar="PATH",
    help="Let the problem file name files (robot.urdf) in this file or folder, outside "
    "its own folder (repeatable) [default: only files beside it].")]
#: The arguments of the commands that read a problem file, and those that read a result.
ProblemFile = Annotated[Path, typer.Argument(metavar="PROBLEM_FILE", help="Problem YAML file.",
                                             readable=False)]
ResultFile = Annotated[Path, typer.Argument(
    metavar="RESULT_FILE", help="Result file written by `msketch solve`.", readable=False)]


def _version(value: bool) -> None:
    if value:
        from motionsketch_cli.version import __version__  # (its metadata read when asked)

        out.print(f"msketch {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Plan robot motions with the geometric heat flow (MotionSketch)."""


importer = typer.Typer(help="Write a problem file from another tool's files.", **PLAIN)
app.add_typer(importer, name="import")


@importer.command("moveit")
@guarded
def import_moveit_command(
    request: Annotated[Path, typer.Argument(
        metavar="REQUEST", help="A MoveIt MotionPlanRequest (YAML).")],
    scene: Annotated[Path, typer.Argument(metavar="SCENE", help="A MoveIt PlanningScene (YAML).")],
    output: Annotated[Path, typer.Option(
        "-o", "--output", help="The problem file to write (its scene beside it).")],
    robot: Annotated[str | None, typer.Option(
        help="An example-robot-data name or a URDF file [default: recognised from the "
        "joint names (the Panda's)].")] = None,
) -> None:
    """Write a problem file from a MoveIt request and scene (the start and the goal in joints,
    the scene's obstacles kept from the robot's collision spheres)."""
    from motionsketch_cli.cli import solving

    solving.import_moveit_files(request, scene, output, robot)


@app.command()
@guarded
def solve(
    problem_file: ProblemFile,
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
    from motionsketch_cli.cli import solving

    solving.solve(problem_file, output=output, points=points, s_max=s_max, k=k,
                  snapshots=snapshots, method=method, discretisation=discretisation,
                  nodes=nodes, tolerance=tolerance, quiet=quiet, force=force,
                  no_cache=no_cache, max_memory=max_memory, compile_timeout=compile_timeout,
                  allow_outside=allow_outside)


@app.command()
@guarded
def report(
    result_file: Annotated[Path | None, typer.Argument(
        metavar="RESULT_FILE",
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
        from motionsketch_cli.cli import sweeping

        sweeping.report_sweep(folder, as_json)
        return
    from motionsketch_cli.cli import reading

    reading.report(result_file, as_json=as_json, folder=folder)


@app.command()
@guarded
def check(
    problem_file: ProblemFile,
    depth: Annotated[int, typer.Option(min=0, max=6, help="Deepest Lie bracket for Chow's "
                                       "check.")] = 3,
    compile_timeout: Annotated[float | None, typer.Option(
        "--compile-timeout", help=f"Give up the symbolic compile after this many seconds "
        f"[default: {COMPILE_TIMEOUT:g}].")] = None,
    allow_outside: AllowOutside = None,
) -> None:
    """Validate a problem, print its F_c, F_f and G (the seed's eqs 7, 8), check Chow's condition
    (with drift: the accessibility rank condition)."""
    from motionsketch_cli.cli import solving

    solving.check(problem_file, depth=depth, compile_timeout=compile_timeout,
                  allow_outside=allow_outside)


@app.command()
@guarded
def sweep(
    problem_files: Annotated[list[Path], typer.Argument(
        metavar="PROBLEM_FILES", help="Problem YAML files.", readable=False)],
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
    from motionsketch_cli.cli import sweeping

    sweeping.sweep(problem_files, sets=sets, grid=grid, output=output, workers=workers,
                   scheduler=scheduler, resume=resume, method=method, serial=serial,
                   quiet=quiet, allow_outside=allow_outside)


cache_app = typer.Typer(help="The compile cache of generated numpy code.", **PLAIN)
app.add_typer(cache_app, name="cache")


@cache_app.command("clear")
@guarded
def cache_clear() -> None:
    """Remove every entry of the compile cache."""
    from motionsketch_cli.cli import solving

    solving.clear()


@cache_app.command("info")
@guarded
def cache_info() -> None:
    """Show where the compile cache is and how many entries it holds."""
    from motionsketch_cli.cli import solving

    solving.info()


@app.command()
@guarded
def plot(
    result_file: Annotated[Path | None, typer.Argument(
        metavar="RESULT_FILE",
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
        from motionsketch_cli.cli import sweeping

        sweeping.plot_sweep_folder(sweep_dir, output, x)
        return
    if result_file is None:
        raise fail(OutputError("give a result file, or --sweep DIR", field="RESULT_FILE"))
    from motionsketch_cli.cli import reading

    reading.plot(result_file, output=output, coords=coords, curves=curves)


@app.command("export")
@guarded
def export_command(
    result_file: ResultFile,
    form: Annotated[str, typer.Option("--format", help="csv, json (a ROS JointTrajectory) "
                                      "or moveit (a MoveIt RobotTrajectory YAML).")] = "json",
    output: Annotated[Path | None, typer.Option("-o", "--output", help="File to write "
                                                "[default: beside the result]")] = None,
) -> None:
    """Write the timed trajectory (trajectory/), else the delivered path on its grid, for a
    robot's software."""
    from motionsketch_cli.cli import reading

    reading.export_file(result_file, form=form, output=output)


@app.command()
@guarded
def view(
    result_file: ResultFile,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Page to write "
                                                "[default: RESULT.html beside it]")] = None,
) -> None:
    """Write one self-contained HTML page (offline) of the result: the robot moving along
    its path, the flow deforming the sketch on a slider, the controls and errors."""
    from motionsketch_cli.cli import viewing

    viewing.view(result_file, output=output)


@app.command()
@guarded
def retime(
    result_file: ResultFile,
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
    from motionsketch_cli.cli import reading

    reading.retime(result_file, velocity=velocity, acceleration=acceleration, jerk=jerk,
                   samples=samples, output=output)


@functools.cache
def _command() -> Any:
    """The app as click's command, built once a process: typer evaluates every option's
    annotation to build it (25 ms, a sixth of a robot request solved in-process)."""
    return typer.main.get_command(app)


def run(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); returns the exit code.

    Every failure is one line on stderr: a usage error (exit 2), an interruption
    (130 / 143) or, for a bug, ``internal error`` (exit 3; ``MSKETCH_DEBUG=1``
    shows the traceback).
    """
    warnings.showwarning = note
    try:
        code = _command().main(args=argv, prog_name="msketch", standalone_mode=False)
        return code if isinstance(code, int) else 0
    except ProblemError as exc:
        if interrupts.received():  # its consequence (see terminal.fail)
            return interrupted(None)
        err.print(str(exc), markup=False)
        return 2
    except KeyboardInterrupt as exc:
        return interrupted(exc)
    except SystemExit:
        raise
    except Exception as exc:  # noqa: BLE001
        cause = interrupts.cause(exc)
        if cause is not None:  # wrapped by an import: still an interruption
            return interrupted(cause)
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
