"""The commands that read a problem file: ``solve``, ``check``, ``import moveit`` and the
compile cache's ``cache clear`` / ``cache info`` (their options parsed by :mod:`cli.app`).

Exit codes as :mod:`cli.app` lists them; every failure of the input is one line (exit 2).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import typer

from motionsketch_cli import interrupts, load
from motionsketch_cli.cli.report import report_table
from motionsketch_cli.cli.terminal import allowed, err, fail, interactive, numeric, out
from motionsketch_cli.errors import ProblemError, ProblemValueError, display_path, one_line
from motionsketch_cli.inspect import inspect
from motionsketch_cli.io import cache
from motionsketch_cli.io.cache import cache_dir, clear_cache, native_libraries
from motionsketch_cli.io.moveit import import_moveit
from motionsketch_cli.io.store import ResultWriter, prepare_output, read_result
from motionsketch_cli.lazy import import_scipy
from motionsketch_cli.load import compile_problem
from motionsketch_cli.pipeline import solve as run_solve
from motionsketch_cli.spec.limits import COMPILE_TIMEOUT
from motionsketch_cli.spec.settings import native_options, resolve_settings
from motionsketch_cli.status import Status, exit_code


def compile_limit(seconds: float | None) -> float:
    """``--compile-timeout``'s seconds, checked (default :data:`COMPILE_TIMEOUT`)."""
    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise ProblemValueError(f"expected a positive number of seconds, got {seconds:g}",
                                field="--compile-timeout")
    return COMPILE_TIMEOUT if seconds is None else seconds


def memory_limit(gib: float | None) -> int | None:
    """``--max-memory``'s GiB in bytes, checked (None: the default's)."""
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


def import_moveit_files(request: Path, scene: Path, output: Path, robot: str | None) -> None:
    """``msketch import moveit``: a problem file from a MoveIt request and scene."""
    numeric()
    try:
        written, notes = import_moveit(request, scene, output, robot)
    except ProblemError as exc:
        raise fail(exc) from None
    for line in notes:
        err.print(one_line(line), markup=False)
    out.print("wrote " + ", ".join(display_path(p) for p in written), markup=False)


def solve(problem_file: Path, *, output: Path | None, points: int | None,
          s_max: float | None, k: float | None, snapshots: int | None, method: str | None,
          discretisation: str | None, nodes: int | None, tolerance: float | None,
          quiet: bool, force: bool, no_cache: bool, max_memory: float | None,
          compile_timeout: float | None, allow_outside: list[Path] | None) -> None:
    """``msketch solve``: deform the sketch by the GHF, extract and follow the controls,
    write the result; exit 0 only where the delivered path reaches its goal."""
    numeric()
    import_scipy()  # (before any scipy: without the numpy modules no solve uses)
    try:
        limit, timeout = memory_limit(max_memory), compile_limit(compile_timeout)
        avoid = (problem_file,)
        if output is not None:
            output = prepare_output(output, avoid=avoid)  # before any work
        # --no-cache: nor the native libraries (:mod:`native`): built, loaded, removed
        native = native_options(use_cache=not no_cache)
        problem, model = _load(problem_file, use_cache=not no_cache, timeout=timeout,
                               native=native, allow=allowed(allow_outside))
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
            if interactive() and not quiet:
                from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

                with Progress(TextColumn(f"[bold]{problem.name}[/] flow"), BarColumn(),
                              TextColumn("s = {task.completed:.3g} / {task.total:g}"),
                              TimeElapsedColumn(), console=err.console,
                              transient=True) as bar:
                    total = (settings.steady.warm_s if settings.method == "steady"
                             else settings.flow.s_max)
                    task = bar.add_task("flow", total=total)
                    # (a warm-up that flows on past its s, where Newton did not converge
                    # from it, fills the bar and goes on counting)
                    solution = run_solve(problem, progress=lambda s: bar.update(
                        task, completed=s, total=max(total, s)), **options)
            else:
                solution = run_solve(problem, **options)
            target = writer.finish(solution)
    except ProblemError as exc:
        raise fail(exc) from None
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
                Status.OUT_OF_LIMITS: "the path leaves the joint limits or the torques theirs",
                Status.MISSED: "the path misses the goal"}.get(status,
                                                                  "the flow stopped early")
        err.print(one_line(f"{where}: {what} ({status}): {solution.message}"), markup=False)
    code = exit_code(status, interrupts.exit_code())
    if code:
        raise typer.Exit(code)


def check(problem_file: Path, *, depth: int, compile_timeout: float | None,
          allow_outside: list[Path] | None) -> None:
    """``msketch check``: validate, print F_c, F_f and G (eq. 7, 8), check Chow's
    condition; exit 1 where it fails."""
    numeric()
    try:
        timeout = compile_limit(compile_timeout)
        with interrupts.deadline(timeout):
            problem = load.load_problem(problem_file, allow=allowed(allow_outside))
            model = compile_problem(problem, lie_depth=depth)
            found = inspect(problem, model, depth)
    except interrupts.DeadlineExceeded:
        raise fail(ProblemValueError(
            f"compiling took longer than {timeout:g} s; allow more time with --compile-timeout",
            source=display_path(problem_file))) from None
    except ProblemError as exc:
        raise fail(exc) from None
    out.print(found.headline)
    for line in found.lines:
        out.print(line, markup=False)
    if not found.chow.controllable:
        raise typer.Exit(1)


def clear() -> None:
    """``msketch cache clear``."""
    out.print(f"removed {clear_cache()} entries from {cache_dir()}")


def info() -> None:
    """``msketch cache info``."""
    folder = cache_dir()
    counts = {sub: len(list((folder / sub).glob("*.json"))) for sub in ("code", "problems")}
    out.print(f"{folder}: {counts['code']} compiled problems, {counts['problems']} problem files, "
              f"{len(native_libraries())} native libraries")
