"""The compile cache: generated numpy code and validated problems on disk.

Two kinds of entries, JSON files under :func:`cache_dir`:

* ``code/KEY.json``: a problem's generated module and what describes it,
  keyed by a hash of its *symbolic* content (states, constraints, fields,
  metric form, sketch, obstacles, Lie depth) and the package version, so
  that changing a start, k or the grid reuses the code;
* ``problems/KEY.json``: a validated problem's numbers (start, goal, k,
  solver settings, obstacles, YAML lines) and its code key, keyed by a hash
  of the file's text and the package version.

A file whose text was seen before is thus solved without importing sympy:
:func:`load_problem_cached` restores both and executes the cached code.
Entries are written atomically; a corrupt or foreign entry counts as a miss.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .compiled import CODE_FORMAT, LIE_DEPTH, CompiledProblem, compile_problem, load_source
from .obstacles import Obstacle
from .problem import Problem, SolverSettings, problem_from_text, read_problem_text

#: Environment variable naming the cache folder.
CACHE_ENV = "MSKETCH_CACHE_DIR"

_CODE_FIELDS = ("field_names", "n", "m", "p", "n_holonomic", "form", "has_barrier",
                "bracket_labels", "bracket_depths", "lie_depth", "guards", "fields_given")


def cache_dir() -> Path:
    """``$MSKETCH_CACHE_DIR``, else ``$XDG_CACHE_HOME/motionsketch``, else ``~/.cache/...``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "motionsketch"


def _hash(*parts: Any) -> str:
    return hashlib.sha256(json.dumps([__version__, CODE_FORMAT, *parts]).encode()).hexdigest()[:32]


def symbolic_key(problem: Problem, lie_depth: int = LIE_DEPTH) -> str:
    """Hash of everything the generated code depends on (not start, goal, k or the grid)."""
    import sympy as sp

    def text(exprs: Any) -> str:
        return sp.srepr(exprs)

    obstacles = [[o.type, list(o.coords), _listed(o.center), o.radius, _listed(o.lower),
                  _listed(o.upper), o.margin] for o in problem.obstacles]
    return _hash("code", lie_depth, problem.form, list(problem.state_names),
                 text(problem.holonomic), text(problem.nonholonomic),
                 [[name, text(f)] for name, f in problem.vector_fields], text(problem.sketch),
                 obstacles, list(problem.barrier))


def _listed(a: np.ndarray | None) -> list[float] | None:
    return None if a is None else [float(v) for v in a]


def _read(path: Path) -> dict | None:
    try:
        entry = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return entry if isinstance(entry, dict) and entry.get("version") == __version__ else None


def _write(path: Path, entry: dict) -> None:
    """Write atomically; a cache that cannot be written is silently skipped."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump({"version": __version__, **entry}, f)
        os.replace(tmp, path)
    except OSError:
        pass


def load_code(key: str, problem: Problem) -> CompiledProblem | None:
    """The cached code of ``key`` as a CompiledProblem with ``problem``'s numbers, or None."""
    entry = _read(cache_dir() / "code" / f"{key}.json")
    if entry is None:
        return None
    meta = entry["meta"]
    for name in ("field_names", "bracket_labels", "bracket_depths"):
        meta[name] = tuple(meta[name])
    meta["guards"] = tuple(tuple(g) for g in meta["guards"])
    return CompiledProblem(
        name=problem.name, state_names=problem.state_names, k=problem.k, start=problem.start,
        goal=problem.goal, obstacles=problem.obstacles, source=entry["source"],
        functions=load_source(entry["source"]), cached=True, **meta,
    )


def save_code(key: str, compiled: CompiledProblem) -> None:
    meta = {name: getattr(compiled, name) for name in _CODE_FIELDS}
    _write(cache_dir() / "code" / f"{key}.json", {"meta": meta, "source": compiled.source})


def _problem_entry(problem: Problem, code_key: str) -> dict:
    return {
        "code": code_key,
        "problem": {
            "name": problem.name, "description": problem.description,
            "state_names": list(problem.state_names), "k": problem.k, "form": problem.form,
            "start": _listed(problem.start), "goal": _listed(problem.goal),
            "solver": dataclasses.asdict(problem.solver), "barrier": list(problem.barrier),
            "lines": dict(problem.lines),
            "obstacles": [{"type": o.type, "coords": list(o.coords),
                           "coord_names": list(o.coord_names), "center": _listed(o.center),
                           "radius": o.radius, "lower": _listed(o.lower),
                           "upper": _listed(o.upper), "margin": o.margin}
                          for o in problem.obstacles],
        },
    }


def _restore_problem(entry: dict, text: str, source: str) -> Problem:
    p = entry["problem"]
    obstacles = tuple(
        Obstacle(type=o["type"], coords=tuple(o["coords"]), coord_names=tuple(o["coord_names"]),
                 center=None if o["center"] is None else np.array(o["center"]),
                 radius=o["radius"], lower=None if o["lower"] is None else np.array(o["lower"]),
                 upper=None if o["upper"] is None else np.array(o["upper"]), margin=o["margin"])
        for o in p["obstacles"])
    return Problem(
        name=p["name"], description=p["description"], state_names=tuple(p["state_names"]),
        k=p["k"], form=p["form"], start=np.array(p["start"]), goal=np.array(p["goal"]),
        solver=SolverSettings(**p["solver"]), obstacles=obstacles, barrier=tuple(p["barrier"]),
        source=source, text=text, lines=p["lines"], symbolic=False,
    )


def load_problem_cached(
    path: str | Path, *, lie_depth: int = LIE_DEPTH, use_cache: bool = True
) -> tuple[Problem, CompiledProblem]:
    """Read, validate and compile the problem at ``path``, through the cache.

    A file whose text (and the package version) was compiled before is restored
    without sympy; otherwise it is validated and compiled as usual
    (:func:`problem.load_problem`, :func:`compiled.compile_problem`) and cached.
    """
    begin = time.perf_counter()
    source = str(path)
    text = read_problem_text(path)
    text_key = _hash("problem", lie_depth, text)
    if use_cache:
        entry = _read(cache_dir() / "problems" / f"{text_key}.json")
        if entry is not None:
            problem = _restore_problem(entry, text, source)
            compiled = load_code(entry["code"], problem)
            if compiled is not None:
                return problem, dataclasses.replace(
                    compiled, compile_time_s=time.perf_counter() - begin)
    problem = problem_from_text(text, source)
    compiled = compile_problem(problem, lie_depth=lie_depth, cache=use_cache)
    if use_cache:
        _write(cache_dir() / "problems" / f"{text_key}.json",
               _problem_entry(problem, symbolic_key(problem, lie_depth)))
    return problem, dataclasses.replace(compiled, compile_time_s=time.perf_counter() - begin)


def clear_cache() -> int:
    """Remove every cache entry; returns how many files were removed."""
    removed = 0
    for sub in ("code", "problems"):
        for entry in (cache_dir() / sub).glob("*.json"):
            entry.unlink(missing_ok=True)
            removed += 1
    return removed
