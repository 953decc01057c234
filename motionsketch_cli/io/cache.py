"""The compile cache: generated numpy code and validated problems on disk, trusting nothing.

Two kinds of entries, JSON files under :func:`cache_dir`:

* ``code/KEY.json``: a problem's generated module and what describes it,
  keyed by its *symbolic* content (states, constraints, fields, metric form,
  sketch, obstacles, Lie depth), so that changing a start, k or the grid
  reuses the code;
* ``problems/KEY.json``: a validated problem's numbers (name, start, goal, k,
  solver settings, obstacles, YAML lines) and its code key, keyed by the
  file's text *and* its default name (the file's stem, which names the result
  of a file without ``name:``).

Every key also holds :func:`code_hash`, a hash of the package's own source
files, so that entries written by other code (another commit, an edited
install) are never loaded.  Every entry carries the SHA-256 of its content:
an entry that fails it, does not parse, lacks a key or whose code does not
load is discarded and recompiled, with a one-line :class:`CacheWarning`.
Entries are written atomically, in a folder only the user can read.

A file whose text was seen before is thus solved without importing sympy:
:func:`load_problem_cached` restores both and executes the cached code.
Compilation itself (:func:`compiled.compile_problem`) knows nothing of this
module: the cache wraps it from outside.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.backends.symbolic.generated import (
    LIE_DEPTH,
    CompiledProblem,
    compile_problem,
    load_source,
    verify,
)
from motionsketch_cli.errors import CacheWarning, display_path
from motionsketch_cli.spec.obstacles import Obstacle
from motionsketch_cli.spec.problem import (
    Problem,
    SolverSettings,
    default_name,
    problem_from_text,
    read_problem_text,
)

#: Environment variable naming the cache folder.
CACHE_ENV = "MSKETCH_CACHE_DIR"
#: Version of the entries' layout (the keys hold :func:`code_hash` besides).
ENTRY_FORMAT = 2

_CODE_FIELDS = ("field_names", "n", "m", "p", "n_holonomic", "form", "has_barrier",
                "bracket_labels", "bracket_depths", "lie_depth", "guards", "fields_given",
                "has_drift")


def cache_dir() -> Path:
    """``$MSKETCH_CACHE_DIR``, else ``$XDG_CACHE_HOME/motionsketch``, else ``~/.cache/...``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "motionsketch"


def package_sources() -> list[Path]:
    """The package's source files, Python and C, in a fixed order."""
    package = Path(__file__).resolve().parent.parent
    return sorted(p for p in package.rglob("*") if p.suffix in (".py", ".c"))


@functools.cache
def code_hash() -> str:
    """SHA-256 of the package's sources (:func:`package_sources`): the code that compiles and
    reads entries."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for path in package_sources():
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _key(*parts: Any) -> str:
    text = json.dumps([ENTRY_FORMAT, code_hash(), *parts])
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def symbolic_key(problem: Problem, lie_depth: int = LIE_DEPTH) -> str:
    """Key of everything the generated code depends on (not start, goal, k or the grid)."""
    import sympy as sp

    obstacles = [[o.type, list(o.coords), _listed(o.center), o.radius, _listed(o.lower),
                  _listed(o.upper), o.margin] for o in problem.obstacles]
    mechanics = problem.mechanics
    if mechanics is not None:
        mechanics = [sp.srepr(mechanics.mass), sp.srepr(mechanics.potential),
                     mechanics.input_matrix.tolist(), list(mechanics.input_names)]
    return _key("code", lie_depth, problem.form, list(problem.state_names),
                sp.srepr(problem.holonomic), sp.srepr(problem.nonholonomic),
                [[name, sp.srepr(f)] for name, f in problem.vector_fields],
                sp.srepr(problem.sketch), obstacles, list(problem.barrier),
                sp.srepr(problem.drift), mechanics)


def text_key(text: str, source: str, lie_depth: int = LIE_DEPTH) -> str:
    """Key of a problem file: its text and what its path gives it (the default name)."""
    return _key("problem", lie_depth, text, default_name(source))


def _listed(a: np.ndarray | None) -> list[float] | None:
    return None if a is None else [float(v) for v in a]


def _checksum(body: Any) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _discard(path: Path, why: str) -> None:
    warnings.warn(CacheWarning(f"compile cache entry {path.name} {why}; discarded, compiling "
                               "afresh"), stacklevel=3)
    try:
        path.unlink()
    except OSError:
        pass


def _read(path: Path) -> dict | None:
    """The body of the entry at ``path`` if it is intact; None (and a note) if it is not."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        _discard(path, f"cannot be read ({exc})")
        return None
    try:
        entry = json.loads(text)
    except (ValueError, RecursionError):
        _discard(path, "is not valid JSON")
        return None
    if not isinstance(entry, dict) or not isinstance(entry.get("body"), dict):
        _discard(path, "is not a cache entry")
        return None
    if entry.get("checksum") != _checksum(entry["body"]):
        _discard(path, "fails its checksum")
        return None
    return entry["body"]


def _write(path: Path, body: dict) -> None:
    """Write atomically; a cache that cannot be written is silently skipped."""
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump({"checksum": _checksum(body), "body": body}, f)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        pass


def load_code(key: str, problem: Problem) -> CompiledProblem | None:
    """The cached code of ``key`` as a CompiledProblem with ``problem``'s numbers, or None."""
    path = cache_dir() / "code" / f"{key}.json"
    body = _read(path)
    if body is None:
        return None
    try:
        meta = {name: body["meta"][name] for name in _CODE_FIELDS}
        for name in ("field_names", "bracket_labels", "bracket_depths"):
            meta[name] = tuple(meta[name])
        meta["guards"] = tuple(tuple(g) for g in meta["guards"])
        source = body["source"]
        if meta["n"] != problem.n or not isinstance(source, str):
            raise ValueError("it does not match the problem")
        functions = load_source(source)
        compiled = CompiledProblem(
            name=problem.name, state_names=problem.state_names, start=problem.start,
            goal=problem.goal, obstacles=problem.obstacles, source=source,
            functions=functions, cached=True, horizon=problem.horizon, **meta,
        )
        if compiled.F(problem.start).shape != (problem.n, compiled.m + compiled.p):
            raise ValueError("its F has the wrong shape")  # (and the code runs)
    except Exception as exc:  # noqa: BLE001 -- anything wrong with an entry means: recompile
        _discard(path, f"does not load ({type(exc).__name__}: {exc})")
        return None
    return compiled


def save_code(key: str, compiled: CompiledProblem) -> None:
    meta = {name: getattr(compiled, name) for name in _CODE_FIELDS}
    _write(cache_dir() / "code" / f"{key}.json", {"meta": meta, "source": compiled.source})


def compile_cached(problem: Problem, *, lie_depth: int = LIE_DEPTH) -> CompiledProblem:
    """:func:`compiled.compile_problem` through the cache of generated code."""
    begin = time.perf_counter()
    key = symbolic_key(problem, lie_depth)
    compiled = load_code(key, problem)
    if compiled is None:
        compiled = compile_problem(problem, check=False, lie_depth=lie_depth)
        verify(compiled, problem)  # the entry is saved only for a problem that checks out
        save_code(key, compiled)
    return dataclasses.replace(compiled, compile_time_s=time.perf_counter() - begin)


def _problem_entry(problem: Problem, code_key: str) -> dict:
    return {
        "code": code_key,
        "problem": {
            "name": problem.name, "description": problem.description,
            "state_names": list(problem.state_names), "k": problem.k, "form": problem.form,
            "start": _listed(problem.start), "goal": _listed(problem.goal),
            "solver": dataclasses.asdict(problem.solver), "barrier": list(problem.barrier),
            "horizon": problem.horizon, "drifting": problem.drifting,
            "lines": dict(problem.lines),
            "obstacles": [{"type": o.type, "coords": list(o.coords),
                           "coord_names": list(o.coord_names), "center": _listed(o.center),
                           "radius": o.radius, "lower": _listed(o.lower),
                           "upper": _listed(o.upper), "margin": o.margin}
                          for o in problem.obstacles],
        },
    }


def _array(values: list | None) -> np.ndarray | None:
    return None if values is None else np.array(values, dtype=float)


def _restore_problem(body: dict, text: str, source: str) -> Problem:
    p = body["problem"]
    obstacles = tuple(
        Obstacle(type=o["type"], coords=tuple(o["coords"]), coord_names=tuple(o["coord_names"]),
                 center=_array(o["center"]), radius=o["radius"], lower=_array(o["lower"]),
                 upper=_array(o["upper"]), margin=o["margin"])
        for o in p["obstacles"])
    problem = Problem(
        name=p["name"], description=p["description"], state_names=tuple(p["state_names"]),
        k=float(p["k"]), form=p["form"], start=_array(p["start"]), goal=_array(p["goal"]),
        solver=SolverSettings(**p["solver"]), obstacles=obstacles,
        barrier=tuple(map(float, p["barrier"])), source=source, text=text,
        lines=dict(p["lines"]), symbolic=False, horizon=float(p["horizon"]),
        drifting=bool(p["drifting"]),
    )
    n = problem.n
    if problem.start.shape != (n,) or problem.goal.shape != (n,) or not isinstance(
            body["code"], str):
        raise ValueError("its start or goal does not match its state")
    return problem


def load_problem_cached(
    path: str | Path, *, lie_depth: int = LIE_DEPTH, use_cache: bool = True
) -> tuple[Problem, CompiledProblem]:
    """Read, validate and compile the problem at ``path``, through the cache.

    A file whose text and default name were compiled before by this code is
    restored without sympy; otherwise it is validated and compiled as usual
    (:func:`problem.problem_from_text`, :func:`compiled.compile_problem`) and
    cached.  A damaged entry is discarded with a :class:`CacheWarning`.
    """
    begin = time.perf_counter()
    source = display_path(path)
    text = read_problem_text(path)
    if use_cache:
        entry_path = cache_dir() / "problems" / f"{text_key(text, source, lie_depth)}.json"
        body = _read(entry_path)
        if body is not None:
            try:
                problem = _restore_problem(body, text, source)
            except Exception as exc:  # noqa: BLE001 -- a damaged entry means: recompile
                _discard(entry_path, f"does not load ({type(exc).__name__}: {exc})")
            else:
                compiled = load_code(body["code"], problem)
                if compiled is not None:
                    return problem, dataclasses.replace(
                        compiled, compile_time_s=time.perf_counter() - begin)
    problem = problem_from_text(text, source)
    if use_cache and problem.robot is None:  # a robot's model loads in milliseconds: no entry
        compiled = compile_cached(problem, lie_depth=lie_depth)
        _write(cache_dir() / "problems" / f"{text_key(text, source, lie_depth)}.json",
               _problem_entry(problem, symbolic_key(problem, lie_depth)))
    else:
        compiled = compile_problem(problem, lie_depth=lie_depth)
    return problem, dataclasses.replace(compiled, compile_time_s=time.perf_counter() - begin)


#: The compiled libraries of the native terms (:mod:`native`), beside the entries.
NATIVE_FOLDER = "native"


def native_libraries() -> list[Path]:
    """The native libraries in the cache (each with its recorded digest beside it)."""
    return sorted((cache_dir() / NATIVE_FOLDER).glob("*.so"))


def clear_cache() -> int:
    """Remove every cache entry and native library; returns how many were removed."""
    removed = 0
    for sub in ("code", "problems"):
        for entry in (cache_dir() / sub).glob("*.json"):
            entry.unlink(missing_ok=True)
            removed += 1
    for library in native_libraries():
        library.unlink(missing_ok=True)
        library.with_suffix(".sha256").unlink(missing_ok=True)
        removed += 1
    return removed
