"""The package's shape (issues 9 and 29): families as folders, imports only downward (lazy
ones included), the nevers of the design, one YAML reader, declared capabilities instead of
probes, small modules; one status vocabulary, stats stored generically, a cached load equal
to an uncached one.

The import graph is read from the source with :func:`ast.walk`, so an import inside a
function counts as much as one at the top of a file; only the blocks under
``if TYPE_CHECKING:`` (annotations, never run) are left out.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from fnmatch import fnmatch
from functools import cache
from pathlib import Path

import h5py
import numpy as np
import pytest
import tomllib

import motionsketch_cli
from motionsketch_cli.status import Status, combine, exit_code

PACKAGE = Path(motionsketch_cli.__file__).parent
ROOT = PACKAGE.parent
NAME = PACKAGE.name

#: The rooms (a top-level module, or a folder counted as one) in their levels, lowest first.
#: A room may import a room of a lower level, or one earlier in its own level; nothing else.
LEVELS: list[list[str]] = [
    # 0: leaves, on the standard library, numpy and scipy only
    ["errors", "files", "status", "interrupts", "threads", "lazy", "factors", "splines",
     "version", "integrators"],
    # 1: what was asked; the numeric contract; C that knows no model
    ["spec", "model", "native"],
    # 2: what moves, what is minimised, how the curve is cut; the backends
    ["systems", "lagrangian", "controllability", "discretise", "backends"],
    # 3: the stages
    ["controls", "solvers"],
    # 4: the assembly
    ["checks", "inspect", "load", "solution", "pipeline"],
    # 5: the outside world
    ["io"],
    # 6: the faces
    ["sweep", "cli"],
    # 7: the entry point and the public names (the package's __init__, lazy by PEP 562)
    ["__main__", "__init__"],
]
RANK = {room: (level, place) for level, rooms in enumerate(LEVELS)
        for place, room in enumerate(rooms)}

#: The only modules allowed to import the package's own modules inside a function (downward,
#: as every import): the entry point installs its signal handlers before anything heavy is
#: imported (a Ctrl-C during the start-up is an interruption, not a traceback), then imports
#: the command line; the command line imports a command's work when that command runs, so
#: that ``--help`` and a command reading a result import nothing of the solver (issue 34).
LAZY_ALLOWED = {f"{NAME}.__main__", f"{NAME}.cli.app"}

#: The stages: they see a Model and its declared capabilities, never a backend, a file or
#: a screen.
STAGES = ("systems", "lagrangian", "controllability", "discretise", "solvers", "controls")


@dataclass(frozen=True)
class Never:
    """No module matching ``source`` imports a module matching ``target`` (dotted paths
    inside the package, shell patterns)."""

    source: str
    target: str
    why: str


NEVERS: list[Never] = [
    Never("backends.symbolic*", "backends.pinocchio*",
          "backends are siblings behind the registry: none dispatches to or subclasses another"),
    Never("backends.pinocchio*", "backends.symbolic*",
          "backends are siblings behind the registry: none dispatches to or subclasses another"),
    Never("spec*", "backends*", "the spec reads YAML; the registry above it picks the backend"),
    *[Never(f"{stage}*", "backends*", "the stages see a Model and its declared capabilities")
      for stage in STAGES],
    Never("systems", "native*", "native terms come from model.native_projector()"),
    Never("lagrangian", "native*", "native terms come from model.native_terms()"),
    *[Never("native*", f"{room}*", "C code is handed its folder; it knows no cache, no model")
      for level in LEVELS[1:] for room in level if room != "native"],
    Never("io*", "pipeline", "the store reads a Solution value, not the orchestration"),
    Never("sweep*", "cli*", "a sweep's rows come from the stored result"),
    *[Never(f"{stage}*", f"{outside}*", "no I/O and no screen in the numerics")
      for stage in STAGES for outside in ("io", "cli", "sweep")],
    Never("model*", "spec*", "the contract is numpy only and knows no problem file"),
    *[Never(f"{stage}*", "spec.expressions", "no sympy on the per-step path")
      for stage in STAGES],
]

#: PyYAML's parsing entry points: only the spec's reader may call them (it adds the size,
#: depth and alias limits and the line map).
YAML_READERS = {"load", "safe_load", "full_load", "unsafe_load", "load_all", "safe_load_all",
                "full_load_all", "unsafe_load_all", "compose", "compose_all", "parse", "scan",
                "Loader", "SafeLoader", "FullLoader", "UnsafeLoader", "BaseLoader", "CLoader",
                "CSafeLoader", "CFullLoader", "CUnsafeLoader", "CBaseLoader"}
YAML_READER = "spec.yaml"

MAX_LINES = 700


@dataclass(frozen=True)
class Import:
    target: str  # a module of the package, dotted from the package's own name
    line: int
    lazy: bool  # inside a function (or a class body), not at the module's top


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def short(module: str) -> str:
    """``motionsketch_cli.spec.yaml`` → ``spec.yaml``; the package itself → ``__init__``."""
    return module[len(NAME) + 1:] if module != NAME else "__init__"


def room(module: str) -> str:
    return short(module).split(".")[0]


def type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else getattr(test, "attr", None)
            if name == "TYPE_CHECKING":
                for statement in node.body:
                    skip.update(id(inner) for inner in ast.walk(statement))
    return skip


def resolve(name: str) -> str | None:
    """The deepest module of the package that ``name`` (a module or a name in one) is."""
    known = modules()
    while name not in known:
        if "." not in name:
            return None
        name = name.rsplit(".", 1)[0]
    return name


@cache
def imports(module: str) -> tuple[Import, ...]:
    path = modules()[module]
    tree = ast.parse(path.read_text(), filename=str(path))
    skip = type_checking_nodes(tree)
    top = {id(node) for node in tree.body}
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1])
                source = f"{base}.{node.module}" if node.module else base
            else:
                source = node.module or ""
            names = [f"{source}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        for name in names:
            if name == NAME or name.startswith(NAME + "."):
                target = resolve(name)
                if target is not None and target != module:
                    found.append(Import(target, node.lineno, id(node) not in top))
    return tuple(found)


def arrows() -> list[tuple[str, Import]]:
    return [(module, imp) for module in modules() for imp in imports(module)]


def where(module: str, imp: Import) -> str:
    return f"{modules()[module].relative_to(ROOT)}:{imp.line} imports {imp.target}"


def test_the_graph_reader_sees_every_kind_of_import():
    # the reader itself, on the ways the package writes imports (so that a rule below cannot
    # pass because the reader missed an import)
    entry = imports(f"{NAME}.__main__")
    assert any(i.target == f"{NAME}.cli.app" and i.lazy for i in entry)
    assert any(i.target == f"{NAME}.interrupts" and not i.lazy for i in entry)
    registry = {i.target for i in imports(f"{NAME}.backends")}
    assert f"{NAME}.backends.symbolic.backend" in registry
    assert f"{NAME}.backends.pinocchio.backend" in registry


def test_every_room_has_a_level():
    rooms = {room(module) for module in modules()}
    missing, gone = sorted(rooms - set(RANK)), sorted(set(RANK) - rooms)
    assert not missing and not gone, f"place each room in LEVELS: missing {missing}, gone {gone}"


def test_imports_run_only_downward():
    upward = [where(module, imp) for module, imp in arrows()
              if room(module) != room(imp.target)
              and RANK[room(imp.target)] >= RANK[room(module)]]
    assert not upward, "imports that run up (or sideways to a later room):\n" + "\n".join(upward)


def test_no_import_circle_between_modules():
    graph: dict[str, set[str]] = {}
    for module, imp in arrows():
        graph.setdefault(module, set()).add(imp.target)
    state: dict[str, int] = {}

    def visit(name: str, trail: list[str]) -> None:
        if state.get(name) == 2:
            return
        assert state.get(name) != 1, f"import circle: {' -> '.join(trail + [name])}"
        state[name] = 1
        for other in sorted(graph.get(name, ())):
            visit(other, trail + [name])
        state[name] = 2

    for name in sorted(graph):
        visit(name, [])


def test_no_lazy_import_of_the_package_itself():
    lazy = [where(module, imp) for module, imp in arrows()
            if imp.lazy and module not in LAZY_ALLOWED]
    assert not lazy, "import the package's modules at the top of the file:\n" + "\n".join(lazy)


@pytest.mark.parametrize("rule", NEVERS, ids=lambda r: f"{r.source}->{r.target}")
def test_the_nevers(rule):
    broken = [where(module, imp) for module, imp in arrows()
              if fnmatch(short(module), rule.source) and fnmatch(short(imp.target), rule.target)]
    assert not broken, f"never {rule.source} -> {rule.target} ({rule.why}):\n" + "\n".join(broken)


def test_the_nevers_name_real_rooms():
    for rule in NEVERS:
        for pattern in (rule.source, rule.target):
            assert any(fnmatch(short(m), pattern) for m in modules()), pattern


def calls(module: str) -> list[ast.Call]:
    tree = ast.parse(modules()[module].read_text())
    return [node for node in ast.walk(tree) if isinstance(node, ast.Call)]


def test_one_reader_of_yaml():
    readers = []
    for module, path in modules().items():
        if short(module) == YAML_READER:
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            called = (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                      and node.value.id == "yaml" and node.attr in YAML_READERS)
            imported = (isinstance(node, ast.ImportFrom) and node.module == "yaml"
                        and any(a.name in YAML_READERS for a in node.names))
            if called or imported:
                readers.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not readers, f"YAML is read only by {YAML_READER} (its limits): {readers}"
    reader = modules()[f"{NAME}.{YAML_READER}"].read_text()
    assert "yaml.SafeLoader" in reader and "get_single_node" in reader


def test_the_stages_declare_capabilities_instead_of_probing():
    # a capability a model may lack is declared on model.base.Model with its default (None);
    # the stages call it, never getattr/hasattr their way around the contract
    probes = []
    for module in modules():
        if room(module) in (*STAGES, "checks", "inspect", "pipeline", "solution"):
            for call in calls(module):
                if isinstance(call.func, ast.Name) and call.func.id in ("getattr", "hasattr"):
                    probes.append(f"{modules()[module].relative_to(ROOT)}:{call.lineno}")
    assert not probes, probes


@pytest.mark.parametrize("module", sorted(modules()), ids=short)
def test_no_module_over_the_limit(module):
    lines = len(modules()[module].read_text().splitlines())
    assert lines <= MAX_LINES, f"{short(module)} has {lines} lines: split it by what it holds"


def test_the_native_switch_is_read_in_one_place():
    readers = [short(m) for m, path in modules().items()
               if re.search(r"MSKETCH_NATIVE\b", path.read_text())]  # not _THREADS
    assert readers == ["spec.settings"], readers
    environ = re.compile(r"environ[^\n]*NATIVE_ENV|getenv\([^\n]*NATIVE_ENV")
    assert [short(m) for m, path in modules().items()
            if environ.search(path.read_text())] == ["spec.settings"]


def test_the_c_sources_ship_as_package_data():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    data = config["tool"]["setuptools"]["package-data"]
    sources = [p for p in PACKAGE.rglob("*") if p.suffix in (".c", ".h")]
    assert sources
    for source in sources:
        folder = source.parent
        while not (folder / "__init__.py").exists():
            folder = folder.parent
        package = module_name(folder / "__init__.py")
        inside = source.relative_to(folder)
        assert any(fnmatch(str(inside), pattern) for pattern in data.get(package, ())), source


@pytest.mark.parametrize(("method", "flow", "newton", "expected"), [
    ("flow", Status.FINISHED, None, Status.FINISHED),
    ("flow", Status.DIVERGED, None, Status.DIVERGED),
    ("steady", Status.FINISHED, Status.FINISHED, Status.FINISHED),
    ("steady", Status.STALLED, Status.FINISHED, Status.FINISHED),
    ("steady", Status.FINISHED, Status.NEWTON_FAILED, Status.NEWTON_FAILED),
    ("steady", Status.STATIONARY, Status.FINISHED, Status.STATIONARY),
    ("steady", Status.FINISHED, Status.INTERRUPTED, Status.INTERRUPTED),
    ("auto", Status.FINISHED, Status.FINISHED, Status.FINISHED),
    ("auto", Status.FINISHED, Status.NEWTON_FAILED, Status.FINISHED),
    ("auto", Status.RANK_LOST, None, Status.RANK_LOST),
    ("auto", Status.FINISHED, Status.INTERRUPTED, Status.INTERRUPTED),
])
def test_the_combine_table(method, flow, newton, expected):
    assert combine(method, flow, newton) is expected
    # a delivered path through an obstacle turns a finished solve, and only a finished one,
    # into a collision
    colliding = combine(method, flow, newton, collides=True)
    assert colliding is (Status.COLLIDES if expected is Status.FINISHED else expected)


def test_every_status_has_a_meaning_and_an_exit_code():
    for status in Status:
        assert status.meaning and str(status) == status.value
        code = exit_code(status, 143)
        assert code == {Status.FINISHED: 0, Status.INTERRUPTED: 143}.get(status, 1)


def test_stage_stats_are_stored_under_their_own_names(shipped, tmp_path):
    from motionsketch_cli import write_result

    solution = shipped("two_link_vertical", method="steady")
    out = write_result(tmp_path / "r.h5", solution)
    with h5py.File(out) as f:
        for key, value in solution.stats.items():
            stored = f["solver"][key][()]
            stored = stored.decode() if isinstance(stored, bytes) else stored
            assert stored == value, key
        assert f["solver/status"][()].decode() == "finished"


def test_a_cached_load_is_the_uncached_problem(small_arm, tmp_path, monkeypatch):
    from motionsketch_cli.io.cache import load_problem_cached
    from motionsketch_cli.spec.settings import CACHE_ENV, resolve_settings

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    cold, _ = load_problem_cached(small_arm)
    warm, compiled = load_problem_cached(small_arm)
    assert compiled.cached and warm.system is None
    for key in ("name", "state_names", "k", "form", "solver", "barrier", "source", "text",
                "lines", "description"):
        assert getattr(warm, key) == getattr(cold, key), key
    np.testing.assert_array_equal(warm.start, cold.start)
    np.testing.assert_array_equal(warm.goal, cold.goal)
    assert resolve_settings(warm) == resolve_settings(cold)


def test_the_package_imports_nothing_heavy_until_a_name_is_asked_for():
    # `import motionsketch_cli` stays a few milliseconds (PEP 562 exports): msketch installs
    # its signal handlers before numpy and friends load, and a script pays only for what it
    # uses; the public names still resolve
    import subprocess
    import sys

    probe = ("import sys, motionsketch_cli as m; heavy = [x for x in ('numpy', 'scipy', "
             "'sympy', 'h5py', 'yaml', 'typer') if x in sys.modules]; "
             "from motionsketch_cli import load_problem, solve, write_result; "
             "print(heavy, callable(load_problem) and callable(solve) and callable(write_result))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          cwd=ROOT, check=True)
    assert done.stdout.split() == ["[]", "True"], done.stdout + done.stderr
