"""The README and the docs site (issue 29): the site builds without a warning, the README stays
a first screen, and nothing points outside the repository.

mkdocs comes with the ``test`` extra, so the build is never skipped: without it this test fails
and says what to install.
"""

from __future__ import annotations

import fcntl
import os
import re
import subprocess
import sys
import types
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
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


@pytest.fixture(scope="session")
def site(tmp_path_factory) -> Path:
    """The site built once a session in strict mode (the tests below read its pages); under
    pytest-xdist the workers share one build, in the session's common folder."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        shared = tmp_path_factory.getbasetemp().parent
    else:
        shared = tmp_path_factory.mktemp("docs")
    out, log = shared / "site", shared / "site.log"
    with open(shared / "site.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # the first worker builds, the others wait and read
        if not log.exists():
            env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}  # mkdocs-material's banner
            done = subprocess.run(
                [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                 str(CONFIG), "--site-dir", str(out)],
                cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
            log.write_text(f"{done.returncode}\n{done.stdout}{done.stderr}")
    code, output = log.read_text().split("\n", 1)
    if "No module named mkdocs" in output:
        pytest.fail("mkdocs is missing: install the test (or docs) extra, pip install -e '.[test]'")
    assert code == "0", output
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


def test_no_file_of_the_project_names_a_path_outside_it():
    """Code, tests, scripts and problem files too: a path to the developers' machines would
    break on a user's."""
    here = Path(__file__).resolve()
    suffixes = {".py", ".md", ".yml", ".yaml", ".toml", ".c", ".h", ".cfg", ".txt", ""}
    folders = ("motionsketch_cli", "tests", "scripts", "problems", "docs", ".ci")
    files = [p for folder in folders for p in (ROOT / folder).rglob("*")
             if p.is_file() and p.suffix in suffixes and p != here]
    files += [p for p in ROOT.glob("*") if p.is_file() and p.suffix in suffixes
              and p.name != ".git"]  # a git worktree's pointer to its repository
    assert len(files) > 100
    offenders = [f"{p.relative_to(ROOT)}: {outside}" for p in files
                 for outside in OUTSIDE if outside in p.read_text(errors="replace")]
    assert not offenders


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


# ---- the sketches of docs/extending.md run, and do what the page says --------------------

RING = """
name: on_a_ring
ring: {radius: 2}
start: {x: 2, y: 0}
goal: {x: 0, y: 2}
sketch: {x: 2*cos(pi/2*t), y: 2*sin(pi/2*t)}
metric: {k: 1000}
solver: {method: steady, discretisation: differences, points: 60}
"""


@pytest.fixture(scope="module")
def sketches():
    """The namespace of extending.md's Python blocks, run in order."""
    text = (DOCS / "extending.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", text, re.MULTILINE | re.DOTALL)
    assert len(blocks) == 6, "a sketch per seam: model, backend, system, Lagrangian, " \
                             "discretisation, obstacle shape"
    module = types.ModuleType("extending_sketches")  # a module, as a reader's file would be
    sys.modules[module.__name__] = module
    try:
        for block in blocks:  # (dont_inherit: not this file's `from __future__ import ...`)
            exec(compile(block, str(DOCS / "extending.md"), "exec", dont_inherit=True),
                 module.__dict__)
        yield module.__dict__
    finally:
        del sys.modules[module.__name__]


def _differences(f, x, eps=1e-6):
    """d f / d x_a by central differences, the derivative axis after the batch's."""
    steps = np.eye(x.shape[-1]) * eps
    return np.stack([(f(x + e) - f(x - e)) / (2 * eps) for e in steps], axis=1)


def test_the_model_sketch_keeps_its_contract(sketches):
    ring = sketches["Ring"](radius=2.0)
    x = np.array([[2.0, 0.1], [1.2, 1.5], [-0.3, 1.9]])
    (G, dG), active = ring.metric(x, 300.0, order=1)
    assert list(active) == [0, 1]
    np.testing.assert_allclose(dG, _differences(lambda y: ring.metric(y, 300.0)[0][0], x),
                               atol=1e-6)
    (A, dA, _), _ = ring.covectors(x, order=2)
    np.testing.assert_allclose(dA, _differences(lambda y: ring.covectors(y)[0][0], x),
                               atol=1e-8)
    assert np.allclose(ring.q(np.array([0.0, 2.0])), 0)


def test_the_backend_sketch_solves_a_ring_file(sketches, monkeypatch):
    from motionsketch_cli import backends, problem_from_text, solve
    from motionsketch_cli.errors import ProblemValueError

    monkeypatch.setitem(backends.BACKENDS, "ring", sketches["RingBackend"]())
    problem = problem_from_text(RING)
    assert problem.backend == "ring"
    solution = solve(problem)
    assert str(solution.status) == "finished"
    # a quarter of the circle of radius 2 in unit time: energy (pi r / 2)^2 = pi^2 (to the
    # differences' O(h^2) on 60 points)
    assert solution.corrected.errors.energy == pytest.approx(np.pi**2, rel=1e-4)
    assert solution.corrected.errors.final_state_error < 1e-8
    with pytest.raises(ProblemValueError, match="off the ring"):
        problem_from_text(RING.replace("{x: 2, y: 0}", "{x: 1, y: 0}"))


def test_the_system_sketch_keeps_its_contract(sketches):
    system = sketches["FullyActuated"](sketches["Ring"]())
    x, u = np.ones((4, 2)), np.arange(8.0).reshape(4, 2)
    f, f_x, f_u = system.linearised(x, u)
    np.testing.assert_allclose(f_u, _differences(lambda w: system.velocity(x, w), u))
    np.testing.assert_allclose(f_x, _differences(lambda y: system.velocity(y, u), x))
    np.testing.assert_allclose(system.controls(x, system.velocity(x, u)), u)


def _ring_curve(N: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 1.0, N)
    return t, np.stack([np.cos(np.pi / 2 * t), np.sin(np.pi / 2 * t)], axis=-1)


def test_the_lagrangian_sketch_gives_the_straight_line(sketches):
    from motionsketch_cli.solvers.steady import solve_steady

    t, v0 = _ring_curve(40)
    result = solve_steady(sketches["Ring"](), v0, k=300.0,
                          lagrangian=sketches["Constant"](np.zeros((2, 2)), np.eye(2)))
    line = v0[0] + t[:, None] * (v0[-1] - v0[0])
    assert result.converged
    np.testing.assert_allclose(result.v, line, atol=1e-12)


def test_the_discretisation_sketch_is_the_differences_on_their_matrices(sketches):
    from motionsketch_cli.solvers.steady import solve_steady

    N = 40
    t, v0 = _ring_curve(N)
    h = t[1]
    D1 = (np.eye(N, k=1) - np.eye(N, k=-1)) / (2 * h)
    D2 = (np.eye(N, k=1) - 2 * np.eye(N) + np.eye(N, k=-1)) / h**2
    grid = sketches["DenseDifferences"](t, D1, D2, v0[0], v0[-1])
    dense = solve_steady(sketches["Ring"](), v0, k=300.0, k_start=30.0, warm_s=0.1, grid=grid)
    banded = solve_steady(sketches["Ring"](), v0, k=300.0, k_start=30.0, warm_s=0.1)
    assert dense.converged and banded.converged
    np.testing.assert_allclose(dense.v, banded.v, atol=1e-12)


def test_the_obstacle_sketch_reads_writes_and_has_its_jet(sketches, monkeypatch):
    import sympy as sp

    from motionsketch_cli.spec import obstacles, sections
    from motionsketch_cli.spec.yaml import Fields

    Pole = sketches["Pole"]
    monkeypatch.setitem(obstacles.SHAPES, "pole", Pole)
    data = {"obstacles": [{"type": "pole", "coords": ["x", "y", "z"], "center": [1, 0],
                           "radius": 0.5, "margin": 0.1}]}
    (pole,) = sections.obstacles(Fields(data, {}, "<test>"), ("x", "y", "z"), {})
    assert isinstance(pole, Pole)
    y = np.array([[2.0, 0.3, 5.0], [1.1, -0.2, -1.0], [0.2, 0.9, 0.0]])
    g, grad, hess = pole.jet(y)
    np.testing.assert_allclose(grad, _differences(lambda p: pole.jet(p)[0], y), atol=1e-8)
    np.testing.assert_allclose(hess, _differences(lambda p: pole.jet(p)[1], y), atol=1e-6)
    assert (np.sign(g) == np.sign(pole.distance(y))).all()
    symbols = sp.symbols("x y z", real=True)
    expression = pole.g(symbols, sp.Float)
    assert float(expression.subs(dict(zip(symbols, y[0], strict=True)))) == pytest.approx(g[0])
    again = obstacles.Obstacle.from_dict(pole.to_dict(), ("x", "y", "z"))
    assert again.to_dict().keys() == pole.to_dict().keys()
    for key, value in pole.to_dict().items():
        np.testing.assert_array_equal(again.to_dict()[key], value)


def test_ci_runs_the_readmes_test_command():
    run = (ROOT / ".ci" / "run").read_text()
    commands = [line.strip() for line in run.splitlines()
                if line.strip() and not line.startswith("#")]
    assert commands[-1] == TESTS, "CI runs exactly the README's test command"
