"""The ``msketch`` command and ``python -m motionsketch_cli``.

The entry point installs the signal handlers before anything heavy is imported,
so that Ctrl-C or SIGTERM at any moment, start-up included, ends with one line
and exit code 130 / 143, never a traceback.
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    """Run ``msketch`` with ``argv`` (default: the command line); returns the exit code."""
    from . import interrupts

    interrupts.install()
    try:
        try:
            from .cli import run

            code = run(argv)
        except Exception as exc:  # an import that wrapped a Ctrl-C in another exception
            if interrupts.cause(exc) is None:
                raise
            raise KeyboardInterrupt from None
    except KeyboardInterrupt:
        sys.stderr.write(f"msketch: interrupted ({interrupts.name()}); nothing was written\n")
        code = interrupts.exit_code()
    interrupts.forget()
    return code


if __name__ == "__main__":
    sys.exit(main())
