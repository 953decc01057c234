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
        from .cli import run

        return run(argv)
    except KeyboardInterrupt:
        sys.stderr.write(f"msketch: interrupted ({interrupts.name()}); nothing was written\n")
        return interrupts.exit_code()


if __name__ == "__main__":
    sys.exit(main())
