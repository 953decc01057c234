"""A sweep's ``summary.csv``: one row per finished run, rewritten atomically after each, and
its fixed-width table.  Needs neither h5py nor the solver: the sweep's own process writes
it while its workers solve."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from motionsketch_cli.errors import OutputError, display_path, printable
from motionsketch_cli.files import read_regular
from motionsketch_cli.io.atomic import write_atomically

#: The largest ``summary.csv`` read (a row is a few hundred bytes; 100,000 runs fit).
MAX_SUMMARY_BYTES = 256 * 2**20

#: The columns of ``summary.csv`` after the overrides.
COLUMNS = ("file", "problem", "status", "method", "final_state_error",
           "final_state_error_corrected", "max_mean_abs", "energy", "energy_corrected",
           "wall_time_s", "compile_time_s", "worker", "message")


def write_summary(path: Path, rows: list[dict[str, Any]], keys: list[str]) -> None:
    """``summary.csv``: the overrides' columns, then :data:`COLUMNS`, rows in run order;
    written to a temporary file and renamed (never half-written)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=[*keys, *COLUMNS], extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({key: _csv(row.get(key)) for key in [*keys, *COLUMNS]})
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot make the folder `{display_path(path.parent)}`: "
                          f"{exc.strerror or exc}", source=display_path(path)) from None
    write_atomically(path, buffer.getvalue().encode())


#: What a spreadsheet reads as the start of a formula (``=``, ``+``, ``-``, ``@``, and tab
#: and CR, which some strip first), and the quote that :func:`_csv` puts before them.
FORMULA_START, QUOTE = ("=", "+", "-", "@", "\t", "\r"), "'"


def _csv(value: Any) -> Any:
    """A cell: a float as its repr (it round-trips exactly), None as empty, and a text that a
    spreadsheet would take for a formula (a result's message ``=HYPERLINK(...)``, a run's
    name) after a ``'``, as spreadsheets write text (a text starting with ``'`` gets one
    more, so that :func:`read_summary` gives every text back as it was).  Numbers stay
    numbers: -1.5 is written -1.5.  A lone CR is written as a newline: the writer quotes a
    cell with a newline, not one with a CR alone, which readers take for the row's end."""
    if isinstance(value, float):
        return repr(value)  # round-trips exactly
    if value is None:
        return ""
    if isinstance(value, str):
        quoted = QUOTE + value if value.startswith((*FORMULA_START, QUOTE)) else value
        return quoted.replace("\r\n", "\n").replace("\r", "\n")
    return value


def _uncsv(value: str) -> str:
    """A cell's text as it was before :func:`_csv` quoted it."""
    return value[1:] if value.startswith(QUOTE) else value


#: The text columns of ``summary.csv`` (every other one holds numbers, or the overrides' words).
TEXT_COLUMNS = ("file", "problem", "status", "method", "worker", "message")


def read_summary(path: Path) -> tuple[list[dict[str, Any]], list[str]]:
    """The rows of a ``summary.csv`` (numbers as floats) and its override keys, the columns
    before ``file``.

    Raises
    ------
    ValueError
        If it has no ``file`` column (not a sweep's summary).
    """
    text = read_regular(path, MAX_SUMMARY_BYTES).decode("utf-8")  # no pipe, no /dev/zero
    reader = csv.DictReader(io.StringIO(text, newline=""))
    rows = list(reader)
    header = list(reader.fieldnames or [])
    if "file" not in header:
        raise ValueError("no `file` column")
    out = []
    for row in rows:
        parsed: dict[str, Any] = {}
        for key, value in row.items():
            if isinstance(value, str):
                value = _uncsv(value)
            try:
                parsed[key] = value if key in TEXT_COLUMNS else float(value)
            except (TypeError, ValueError):
                parsed[key] = value
        out.append(parsed)
    return out, header[: header.index("file")]


#: The printed table's columns after the overrides: (key, header).
_TABLE = (("status", "status"), ("final_state_error", "final err"),
          ("final_state_error_corrected", "landed"), ("max_mean_abs", "mean_abs"),
          ("energy_corrected", "energy"), ("wall_time_s", "solve s"), ("worker", "worker"))


def table(rows: list[dict[str, Any]], keys: list[str]) -> str:
    """The rows as fixed-width text: the overrides, then :data:`_TABLE`."""
    def cell(key: str, value: Any) -> str:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "-"
        if isinstance(value, float):
            return f"{value:.4g}" if key in keys or key in ("energy_corrected",
                                                              "wall_time_s") else f"{value:.2e}"
        return printable(value)  # a cell of a file: no ESC reaches the terminal

    columns = [("problem", "problem")] + [(k, printable(k)) for k in keys] + list(_TABLE)
    lines = [[header for _, header in columns]]
    lines += [[cell(key, row.get(key)) for key, _ in columns] for row in rows]
    widths = [max(len(line[i]) for line in lines) for i in range(len(columns))]
    return "\n".join("  ".join(text.ljust(w) for text, w in zip(line, widths, strict=True))
                     .rstrip() for line in lines)
