"""``msketch view``: one self-contained HTML page of a result (:mod:`io.viewer`)."""

from __future__ import annotations

from pathlib import Path

from motionsketch_cli.cli.terminal import fail, numeric, out
from motionsketch_cli.errors import ProblemError, display_path
from motionsketch_cli.io.atomic import output_beside
from motionsketch_cli.io.store import read_result
from motionsketch_cli.io.viewer import write_view


def view(result_file: Path, *, output: Path | None) -> None:
    """Write the page (default RESULT.html beside the result) and say its size."""
    numeric()
    try:
        target = output_beside(output, result_file, ".html")
        size = write_view(read_result(result_file), target)
    except ProblemError as exc:
        raise fail(exc.located(display_path(result_file))) from None
    out.print(f"wrote {display_path(target)} ({size / 2**20:.1f} MiB)", markup=False)
