"""mkdocs hooks: the tables the docs take from the code, so that they cannot drift from it.

A page holds a marker, ``<!-- generated: NAME -->``, where a table made from the code goes:

* ``solver-options`` (problem-files.md): every key of the ``solver:`` block, from
  :data:`motionsketch_cli.spec.solver.SCHEMA` (its kind, its range from
  :data:`motionsketch_cli.spec.limits.RANGES`, its meaning) with the defaults of
  :func:`motionsketch_cli.spec.solver.defaults` for each kind of problem;
* ``hdf5-layout`` (output.md): every key of a result file, from
  :data:`motionsketch_cli.io.store.LAYOUT`.

A marker of an unknown name, or a page without the marker it must hold, fails the build.
``tests/test_docs.py`` reads the same code and checks the built pages against it.

The package's docstrings cross-reference in Sphinx's roles (``:func:`solve```), which
mkdocstrings does not read: :func:`on_page_content` drops the role and keeps the name as code.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError

# the tables describe the checkout's code (as mkdocstrings, `paths: [.]`, reads it), not
# whichever copy of the package happens to be installed
ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from motionsketch_cli.io.store import LAYOUT  # noqa: E402
from motionsketch_cli.spec.limits import RANGES  # noqa: E402
from motionsketch_cli.spec.solver import SCHEMA, SolverSettings, defaults  # noqa: E402

MARKER = re.compile(r"<!-- generated: ([\w-]+) -->")
#: A Sphinx role left before a code span by the docstrings' ``:func:`name```.
ROLE = re.compile(r":(?:py:)?(?:func|meth|class|data|mod|attr|exc|obj|const):(?=<code>)")
#: The page that must hold each marker.
PAGES = {"problem-files.md": "solver-options", "output.md": "hdf5-layout"}

#: The kinds of problem whose defaults differ (``defaults``' arguments), each with the kind
#: it refines: a row shows a kind's default where it differs from that kind's.
KINDS: tuple[tuple[str, dict[str, bool], str | None], ...] = (
    ("with drift", {"drifting": True}, None),
    ("projector form, holonomic only", {"holonomic_projector": True}, None),
    ("… near obstacles", {"holonomic_projector": True, "obstacles": True},
     "projector form, holonomic only"),
)
TYPES = {"integer": "whole number", "positive": "number", "cap": "number", "choice": "choice",
         "flag": "flag"}


def literal(value: Any) -> str:
    """A value as a problem file writes it: ``true``, ``250``, ``0.001``, ``1e-6``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value.is_integer() and abs(value) < 1e6:
            return str(int(value))
        text = f"{value:g}"
        mantissa, _, exponent = text.partition("e")
        return f"{mantissa}e{int(exponent)}" if exponent else text
    return str(value)


def _number(value: float) -> str:
    """A bound of a range: thousands separated where it is a whole number."""
    if float(value).is_integer() and abs(value) <= 1e7:
        return f"{int(value):,}"
    return literal(float(value))


def cell(text: str) -> str:
    """``text`` fit for a Markdown table cell: ``|`` escaped outside code spans."""
    parts = text.split("`")
    return "`".join(part if i % 2 else part.replace("|", r"\|")
                    for i, part in enumerate(parts)).replace("\n", " ")


def accepted(option: Any) -> str:
    """The values a key accepts: its choices, or its range (``limits.RANGES``)."""
    if option.kind == "choice":
        return ", ".join(f"`{choice}`" for choice in option.choices)
    if option.kind == "flag":
        return "`true`, `false`"
    low, high = RANGES.get(f"solver.{option.key}", (-math.inf, math.inf))
    if option.kind == "integer":
        low = max(low, option.minimum)
    top = f"{_number(high)}" if math.isfinite(high) else "∞"
    if option.kind == "positive" and not low > 0:
        span = f"> 0 … {top}"
    else:
        span = f"{_number(low)} … {top}"
    if option.kind == "integer" and option.zero:
        return f"0, or {span}"
    if option.kind == "cap":
        return f"{span} (0: no cap)"
    return span


def default_cell(key: str) -> str:
    """The general default, then each kind's where it differs from the kind it refines."""
    general = getattr(SolverSettings(), key)
    values = {label: getattr(defaults(**kwargs), key) for label, kwargs, _ in KINDS}
    lines = [f"`{literal(general)}`"]
    for label, _, parent in KINDS:
        base = general if parent is None else values[parent]
        if values[label] != base:
            lines.append(f"{label}: `{literal(values[label])}`")
    return "<br>".join(lines)


def solver_options() -> str:
    """The table of the ``solver:`` keys."""
    rows = ["| key | type | range or choices | default | meaning |", "|---|---|---|---|---|"]
    for option in SCHEMA:
        rows.append(f"| `{option.key}` | {TYPES[option.kind]} | {cell(accepted(option))} | "
                    f"{default_cell(option.key)} | {cell(option.doc)} |")
    return "\n".join(rows)


def hdf5_layout() -> str:
    """The table of a result file's keys."""
    rows = ["| key | kind | shape | present | meaning |", "|---|---|---|---|---|"]
    for entry in LAYOUT:
        shape = f"`{entry.shape}`" if entry.shape else ""
        rows.append(f"| `{entry.key}` | {entry.kind} | {shape} | {cell(entry.when)} | "
                    f"{cell(entry.meaning)} |")
    return "\n".join(rows)


GENERATORS: dict[str, Callable[[], str]] = {"solver-options": solver_options,
                                            "hdf5-layout": hdf5_layout}


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Replace each marker of the page by its table."""
    path = page.file.src_uri
    names = MARKER.findall(markdown)
    unknown = sorted(set(names) - set(GENERATORS))
    if unknown:
        raise PluginError(f"{path}: unknown generated table(s) {unknown}; known: "
                          f"{sorted(GENERATORS)}")
    if path in PAGES and PAGES[path] not in names:
        raise PluginError(f"{path} lost its marker <!-- generated: {PAGES[path]} -->")
    return MARKER.sub(lambda match: GENERATORS[match.group(1)](), markdown)


def on_page_content(html: str, page: Any, config: Any, files: Any) -> str:
    """Drop the Sphinx roles of the rendered docstrings (``:meth:<code>x</code>``)."""
    return ROLE.sub("", html)
