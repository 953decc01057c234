"""The compile cache: models' code and validated problems on disk, trusting nothing.

Two kinds of entries, JSON files under :func:`spec.settings.cache_dir`:

* ``code/KEY.json``: a model's code and what describes it (a backend's
  :meth:`backends.base.Backend.save`), keyed by what the code depends on
  (:meth:`backends.base.Backend.code_key`: for the symbolic backend the states,
  constraints, fields, metric form, obstacles and Lie depth -- not the start, k, the
  sketch or the grid), so that changing those reuses the code;
* ``problems/KEY.json``: a validated problem's numbers (:meth:`spec.problem.Problem.to_dict`)
  and its code key, keyed by the file's text *and* its default name (the file's stem, which
  names the result of a file without ``name:``).

Every key also holds :func:`code_hash`, a hash of the package's own source files, so that
entries written by other code (another commit, an edited install) are never loaded.  Every
entry carries the SHA-256 of its content: an entry that fails it, does not parse, lacks a
key or whose code does not load is discarded and recompiled, with a one-line
:class:`CacheWarning`.  Entries are written atomically, in a folder only the user can read.

A file whose text was seen before is thus solved without importing sympy:
:func:`load_problem_cached` restores both and executes the cached code.  The build itself
(:func:`load.compile_problem`) knows nothing of this module: the cache wraps it from
outside.  A backend that keys no code (a robot's, built in milliseconds) is not cached.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.backends import backend
from motionsketch_cli.backends.base import Backend
from motionsketch_cli.checks import verify
from motionsketch_cli.errors import CacheWarning, display_path
from motionsketch_cli.files import read_regular
from motionsketch_cli.load import compile_problem, problem_from_text
from motionsketch_cli.model.base import Model
from motionsketch_cli.spec.problem import Problem
from motionsketch_cli.spec.sections import default_name
from motionsketch_cli.spec.settings import (
    CACHE_ENV,
    NATIVE_FOLDER,
    NativeOptions,
    cache_dir,
    native_options,
    reading_with,
)
from motionsketch_cli.spec.yaml import read_problem_text
from motionsketch_cli.version import code_hash, package_sources

__all__ = ["CACHE_ENV", "cache_dir", "clear_cache", "code_hash", "load_problem_cached",
           "model_cached", "native_libraries", "package_sources"]

#: Version of the entries' layout (the keys hold :func:`code_hash` besides).
ENTRY_FORMAT = 3
#: Models loaded in this process, by cache folder, code key and native switches: a sweep's
#: runs of one file differ in numbers (k, points, start), not in their code, and a model
#: holds no problem numbers.  An entry changed on disk after it was loaded here is read again
#: only by a new process (or after :func:`clear_cache`).
_LOADED: dict[tuple[Path, str, NativeOptions], Model] = {}
#: How many of them are kept.
LOADED_MAX = 16
#: The largest entry read (the 16-link chain's code is a few MiB).
ENTRY_BYTES = 256 * 2**20


def _key(*parts: Any) -> str:
    text = json.dumps([ENTRY_FORMAT, code_hash(), *parts])
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def text_key(text: str, source: str, lie_depth: int | None = None) -> str:
    """Key of a problem file: its text and what its path gives it (the default name)."""
    return _key("problem", lie_depth, text, default_name(source))


def code_key(problem: Problem, lie_depth: int | None = None) -> str | None:
    """Key of the problem's model code (:meth:`backends.base.Backend.code_key`), or None
    where its backend caches none."""
    parts = backend(problem.backend).code_key(problem, lie_depth)
    return None if parts is None else _key(*parts)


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
    try:  # a regular file written here (no link, no pipe that would block), capped
        text = read_regular(path, ENTRY_BYTES, follow=False).decode("utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        _discard(path, f"cannot be read ({exc.strerror if isinstance(exc, OSError) else exc})")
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


def load_code(key: str, owner: Backend, native: NativeOptions) -> Model | None:
    """The cached model of ``key`` (:meth:`backends.base.Backend.restore`), or None."""
    found = _LOADED.get((cache_dir(), key, native))
    if found is not None:
        return found
    path = cache_dir() / "code" / f"{key}.json"
    body = _read(path)
    if body is None:
        return None
    try:
        model = owner.restore(body, native)
        with np.errstate(all="ignore"):  # the code runs, and gives F its shape
            shape = model.F(np.zeros(model.n)).shape
        if shape != (model.n, model.m + model.p):
            raise ValueError("its F has the wrong shape")
    except Exception as exc:  # noqa: BLE001 -- anything wrong with an entry means: recompile
        _discard(path, f"does not load ({type(exc).__name__}: {exc})")
        return None
    _remember(key, native, model)
    return model


def _remember(key: str, native: NativeOptions, model: Model) -> None:
    if len(_LOADED) >= LOADED_MAX:
        _LOADED.pop(next(iter(_LOADED)))
    _LOADED[(cache_dir(), key, native)] = model


def model_cached(problem: Problem, *, native: NativeOptions | None = None,
                 use_cache: bool = True, lie_depth: int | None = None) -> Model:
    """The model of ``problem`` through the cache of code: loaded where its key was built
    before, else built (:func:`load.compile_problem`), checked on the sketch and saved; a
    backend that caches no code, or ``use_cache`` False: built and checked."""
    begin = time.perf_counter()
    native = native_options(use_cache=use_cache) if native is None else native
    key = code_key(problem, lie_depth) if use_cache else None
    if key is None:
        return compile_problem(problem, native=native, lie_depth=lie_depth)
    owner = backend(problem.backend)
    model = load_code(key, owner, native)
    if model is None:
        model = compile_problem(problem, check=False, native=native, lie_depth=lie_depth)
        verify(model, problem)  # the entry is saved only for a problem that checks out
        _write(cache_dir() / "code" / f"{key}.json", owner.save(model))
        _remember(key, native, dataclasses.replace(model, cached=True))
    return dataclasses.replace(model, compile_time_s=time.perf_counter() - begin)


def load_problem_cached(
    path: str | Path, *, lie_depth: int | None = None, use_cache: bool = True,
    native: NativeOptions | None = None, allow: tuple[str, ...] = (),
) -> tuple[Problem, Model]:
    """Read, validate and compile the problem at ``path``, through the cache.

    A file whose text and default name were compiled before by this code is restored
    without sympy; otherwise it is validated and compiled as usual
    (:func:`load.problem_from_text`, :func:`model_cached`) and cached.  A damaged entry is
    discarded with a :class:`CacheWarning`.  ``native``: the native switches the model is
    built with (default: this process's, without a folder where ``use_cache`` is False);
    ``allow``: the paths outside the file's folder its fields may name
    (:func:`load.problem_from_text`).
    """
    begin = time.perf_counter()
    native = native_options(use_cache=use_cache) if native is None else native
    source = display_path(path)
    text = read_problem_text(path)
    entry_path = cache_dir() / "problems" / f"{text_key(text, source, lie_depth)}.json"
    if use_cache:
        body = _read(entry_path)
        if body is not None:
            try:
                problem = Problem.from_dict(body["problem"], text=text, source=source)
                key = body["code"]
                if not isinstance(key, str):
                    raise ValueError("its code key is not text")
            except Exception as exc:  # noqa: BLE001 -- a damaged entry means: recompile
                _discard(entry_path, f"does not load ({type(exc).__name__}: {exc})")
            else:
                model = load_code(key, backend(problem.backend), native)
                if model is not None and model.n == problem.n:
                    return problem, dataclasses.replace(
                        model, compile_time_s=time.perf_counter() - begin)
    with reading_with(native):  # --no-cache: nor what the reading builds (a planner's check)
        problem = problem_from_text(text, source, allow=allow)
    model = model_cached(problem, native=native, use_cache=use_cache, lie_depth=lie_depth)
    key = code_key(problem, lie_depth) if use_cache else None
    if key is not None:
        _write(entry_path, {"code": key, "problem": problem.to_dict()})
    return problem, dataclasses.replace(model, compile_time_s=time.perf_counter() - begin)


def native_libraries() -> list[Path]:
    """The native libraries in the cache (each with its recorded digest beside it)."""
    return sorted((cache_dir() / NATIVE_FOLDER).glob("*.so"))


def clear_cache() -> int:
    """Remove every cache entry and native library; returns how many were removed."""
    _LOADED.clear()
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
