"""The ``msketch`` command and ``python -m motionsketch_cli``.

The entry point installs the signal handlers before anything heavy is imported,
so that Ctrl-C or SIGTERM at any moment, start-up included, ends with one line
and exit code 130 / 143, never a traceback.
"""

from __future__ import annotations

import gc
import sys

from motionsketch_cli import interrupts


def main(argv: list[str] | None = None) -> int:
    """Run ``msketch`` with ``argv`` (default: the command line); returns the exit code.

    Run as the process's own command (no ``argv``), it ends by moving every object left into
    the collector's permanent generation (:func:`gc.freeze`): the interpreter's exit then
    does not search the imported modules' millions of objects for reference cycles, 0.3-0.5 s
    of every command that loaded sympy, scipy or Dask (measured: the exit of a process that
    imported the solver and Dask and compiled a problem, 0.45 s -> 0.06 s).  What the command
    wrote is closed by then; only the finalizers of objects in unreachable cycles are skipped,
    as at any exit the operating system reclaims the memory.  Not after a planner's sketch:
    OMPL's bindings (nanobind) print each of their objects left at exit as a leak.
    """
    interrupts.install()
    try:
        try:
            # the package's own code imported in a function, the one place it is, and why:
            # the signal handlers must be in place before the command's imports (heavy ones,
            # and the worker server's start of a sweep before them; tests/test_layout.py
            # names this exception)
            from motionsketch_cli.sweep import worker

            worker.start_early(sys.argv[1:] if argv is None else argv)
            from motionsketch_cli.cli.app import run

            code = run(argv)
        except Exception as exc:  # an import that wrapped a Ctrl-C in another exception
            if interrupts.cause(exc) is None:
                raise
            raise KeyboardInterrupt from None
    except KeyboardInterrupt:
        sys.stderr.write(f"msketch: interrupted ({interrupts.name()}); nothing was written\n")
        code = interrupts.exit_code()
    interrupts.forget()
    if argv is None and "ompl" not in sys.modules:
        # (OMPL's bindings report every object of theirs left at exit as a leak, dozens of
        # lines: a command that planned lets the collector free them)
        gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(main())
