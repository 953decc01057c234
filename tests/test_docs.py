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


def test_the_site_builds_in_strict_mode(tmp_path):
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}  # mkdocs-material's banner, not a warning
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(CONFIG),
         "--site-dir", str(site)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    output = done.stdout + done.stderr
    if "No module named mkdocs" in output:
        pytest.fail("mkdocs is missing: install the test (or docs) extra, pip install -e '.[test]'")
    assert done.returncode == 0, output
    assert "WARNING" not in output, output
    written = [p for p in site.rglob("*.html") if p.name != "404.html"]
    assert len(written) >= 10, sorted(str(p.relative_to(site)) for p in written)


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
