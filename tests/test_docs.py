"""The README and the docs site (issue 29): the site builds without a warning, the README stays
a first screen, and nothing points outside the repository.

mkdocs comes with the ``test`` extra, so the build is never skipped: without it this test fails
and says what to install.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urlsplit

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
CONFIG = ROOT / "mkdocs.yml"

#: The commands the README gives, verbatim: a newcomer runs the first, CI the second.
INSTALL_AND_SOLVE = ("python3 -m venv .venv && .venv/bin/pip install . && "
                     ".venv/bin/msketch solve problems/two_link_vertical.yaml")
TESTS = ("python3 -m venv .venv && .venv/bin/pip install '.[test]' && "
         ".venv/bin/python -m pytest")
#: Where the code fills in a table (a mkdocs hook), so that it cannot drift from the code.
MARKERS = {"problem-files.md": "<!-- generated: solver-options -->",
           "output.md": "<!-- generated: hdf5-layout -->"}

#: Inline links and images, [text](target "title"), and reference definitions, [id]: target.
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFERENCE = re.compile(r"^\s*\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.MULTILINE)
#: Paths that lead out of the repository on the machines it is developed on.
OUTSIDE = ("../shared", "/work/")


def pages() -> list[Path]:
    return sorted(DOCS.rglob("*.md"))


def documents() -> list[Path]:
    return [README, CONFIG, *pages()]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The site built once in strict mode (the tests below read its pages)."""
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}  # mkdocs-material's banner, not a warning
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(CONFIG),
         "--site-dir", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    output = done.stdout + done.stderr
    if "No module named mkdocs" in output:
        pytest.fail("mkdocs is missing: install the test (or docs) extra, pip install -e '.[test]'")
    assert done.returncode == 0, output
    assert "WARNING" not in output, output
    return out


def test_the_site_builds_in_strict_mode(site):
    written = [p for p in site.rglob("*.html") if p.name != "404.html"]
    assert len(written) >= 10, sorted(str(p.relative_to(site)) for p in written)


class _Tables(HTMLParser):
    """The tables of an HTML page: per table its rows, per row its cells, per cell its text
    and the texts of its ``<code>`` elements."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[list[list[tuple[str, list[str]]]]] = []
        self._cell: list[str] | None = None
        self._codes: list[str] = []
        self._code: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append([])
        elif tag == "tr" and self.tables:
            self.tables[-1].append([])
        elif tag in ("td", "th") and self.tables:
            self._cell, self._codes = [], []
        elif tag == "code" and self._cell is not None:
            self._code = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append(("".join(self._cell).strip(), self._codes))
            self._cell = None
        elif tag == "code" and self._code is not None:
            self._codes.append("".join(self._code))
            self._code = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        if self._code is not None:
            self._code.append(data)


def table_rows(page: Path, first_column: str) -> dict[str, dict[str, tuple[str, list[str]]]]:
    """The rows of the page's table whose header starts with ``first_column``, by the first
    cell's text, each as {header: (text, codes)}."""
    parser = _Tables()
    parser.feed(page.read_text())
    for table in parser.tables:
        header = [text for text, _ in table[0]]
        if header and header[0] == first_column:
            return {row[0][0]: dict(zip(header, row, strict=True)) for row in table[1:]}
    raise AssertionError(f"{page}: no table whose first column is {first_column!r}")


def same(text: str, value: object) -> bool:
    """Whether a table's ``text`` writes ``value`` (a problem file's spelling of it)."""
    if isinstance(value, bool):
        return text == ("true" if value else "false")
    if isinstance(value, (int, float)):
        try:
            return float(text.replace(",", "")) == value
        except ValueError:
            return False
    return text == str(value)


def test_the_solver_table_has_every_key_with_its_defaults(site):
    from motionsketch_cli.spec.solver import SCHEMA, SolverSettings, defaults

    rows = table_rows(site / "problem-files" / "index.html", "key")
    assert list(rows) == [option.key for option in SCHEMA]
    general = SolverSettings()
    kinds = [defaults(drifting=True), defaults(holonomic_projector=True),
             defaults(holonomic_projector=True, obstacles=True)]
    for option in SCHEMA:
        row = rows[option.key]
        _, codes = row["default"]
        value = getattr(general, option.key)
        assert codes and same(codes[0], value), (option.key, codes, value)
        for kind in kinds:  # a kind's own default is shown, unless it is the general one
            other = getattr(kind, option.key)
            assert same(codes[0], other) or any(same(c, other) for c in codes[1:]), \
                (option.key, codes, other)
        for choice in option.choices:
            assert choice in row["range or choices"][1], (option.key, choice)


def test_the_layout_table_has_every_key(site):
    from motionsketch_cli.io.store import LAYOUT

    rows = table_rows(site / "output" / "index.html", "key")
    assert list(rows) == [entry.key for entry in LAYOUT]
    for entry in LAYOUT:
        row = rows[entry.key]
        assert row["kind"][0] == entry.kind and row["present"][0] == entry.when, entry.key
        assert row["shape"][0] == entry.shape, entry.key


def test_every_page_is_in_the_navigation():
    config = CONFIG.read_text()
    missing = [str(p.relative_to(DOCS)) for p in pages() if str(p.relative_to(DOCS)) not in config]
    assert not missing, f"pages missing from mkdocs.yml's nav: {missing}"


def test_the_readme_is_a_first_screen():
    text = README.read_text()
    assert len(text.splitlines()) <= 150
    assert "msketch solve" in text and "pytest" in text
    lines = [line.strip() for line in text.splitlines()]
    assert INSTALL_AND_SOLVE in lines, "the install-and-solve command, verbatim on its own line"
    assert TESTS in lines, "the test command, verbatim on its own line"
    assert 'python -m pytest -m "not slow"' in text


def test_the_readme_and_the_home_page_open_alike():
    def opening(path: Path) -> list[str]:  # the title and the first paragraph
        return path.read_text().split("\n\n")[:2]

    assert opening(README) == opening(DOCS / "index.md")


@pytest.mark.parametrize(("page", "marker"), sorted(MARKERS.items()))
def test_the_generated_tables_have_their_place(page, marker):
    assert (DOCS / page).read_text().count(marker) == 1


@pytest.mark.parametrize("path", documents(), ids=lambda p: str(p.relative_to(ROOT)))
def test_nothing_links_outside_the_repository(path):
    text = path.read_text()
    for outside in OUTSIDE:
        assert outside not in text, f"{path.name} points outside the repository: {outside}"
    targets = LINK.findall(text) + REFERENCE.findall(text)
    for target in targets:
        parts = urlsplit(target)
        if parts.scheme or parts.netloc or not parts.path:  # a web address or an anchor
            continue
        assert not parts.path.startswith("/"), f"{path.name}: absolute path {target}"
        resolved = (path.parent / parts.path).resolve()
        assert resolved.is_relative_to(ROOT), f"{path.name}: {target} leaves the repository"
        assert resolved.exists(), f"{path.name}: {target} does not exist"


def test_the_api_reference_documents_every_export(site):
    import motionsketch_cli

    page = (site / "python-api" / "index.html").read_text()
    aliases = {"CompiledProblem"}  # GeneratedModel's former name, documented with it
    for name, module in motionsketch_cli._EXPORTS.items():
        if name.startswith("__") or name in aliases:
            continue
        assert f'id="motionsketch_cli.{module}.{name}"' in page, f"{module}.{name}"
    # the docstrings' Sphinx roles are dropped by docs/hooks.py
    assert not re.search(r":(func|meth|class|data|mod|attr|exc):<code>", page)

def test_the_hook_refuses_a_lost_or_unknown_marker():
    import importlib.util
    from types import SimpleNamespace

    from mkdocs.exceptions import PluginError

    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)

    def page(name: str) -> SimpleNamespace:
        return SimpleNamespace(file=SimpleNamespace(src_uri=name))

    assert set(hooks.PAGES.items()) == {(p, m.split()[-2]) for p, m in MARKERS.items()}
    with pytest.raises(PluginError, match="lost its marker"):
        hooks.on_page_markdown("# Output\n", page("output.md"), None, None)
    with pytest.raises(PluginError, match="unknown"):
        hooks.on_page_markdown("<!-- generated: nothing -->", page("index.md"), None, None)
    filled = hooks.on_page_markdown(f"a\n\n{MARKERS['output.md']}\n\nb", page("output.md"),
                                    None, None)
    assert "generated" not in filled and "| `path` |" in filled
