"""The values of constant expressions that problem files write as text (``-3*pi/4``), kept
in the cache folder across runs, so that a problem read again needs no sympy for them.

A robot problem is read afresh on every run (its model is built in milliseconds and not
cached), and its joint values are often text: parsing them imports sympy, 0.4 s of a
0.1 s solve's command (issue 34).  Inside :func:`remembering`, :func:`sections.value_of`
looks a text up here first and keeps what it computed: the same float, since it is the one
that sympy's evaluation gave the first time.  Only texts evaluated without parameters are
kept (a parameter's value is the file's own), and only successful evaluations (a text that
fails is parsed again and fails with its located error).

The values live in ``FOLDER/CODE.json`` (CODE: :func:`version.code_hash`, the package's
sources, so that another version's values are never used), at most :data:`MAX_VALUES`, read
once when :func:`remembering` begins and written whole at its end if it learnt any (a
concurrent writer's additions may be lost: they are computed again), with the SHA-256 of
its values as the compile cache's entries carry theirs: a file that fails it, or does not
parse, is read as empty; a value that is not a finite float is ignored.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from motionsketch_cli.files import cached_json, keep_json
from motionsketch_cli.version import code_hash

#: The most values kept (older ones are dropped first).
MAX_VALUES = 10_000
#: The longest text kept (bytes of UTF-8); a longer one is parsed each time.
MAX_TEXT = 200
#: The largest values file read.
MAX_BYTES = 4 * 2**20


@dataclass
class _Store:
    folder: Path
    values: dict[str, float]
    learnt: dict[str, float] = field(default_factory=dict)


_STORE: contextvars.ContextVar[_Store | None] = contextvars.ContextVar(
    "msketch_remembered", default=None)


def _name() -> str:
    return f"{code_hash()[:32]}.json"


def _digest(values: dict) -> str:
    return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()


def _read(folder: Path) -> dict[str, float]:
    raw = cached_json(folder, _name(), MAX_BYTES)
    values = raw.get("values") if isinstance(raw, dict) else None
    if not isinstance(values, dict) or raw.get("sha256") != _digest(values):
        return {}
    return {text: value for text, value in values.items()
            if isinstance(text, str) and isinstance(value, float) and math.isfinite(value)}


@contextlib.contextmanager
def remembering(folder: Path | None) -> Iterator[None]:
    """Look texts up in, and keep their values to, the folder ``folder`` (None: neither, as
    ``--no-cache`` asks) while the block runs."""
    if folder is None:
        yield
        return
    store = _Store(folder, _read(folder))
    token = _STORE.set(store)
    try:
        yield
    finally:
        _STORE.reset(token)
        if store.learnt:  # (the newest last)
            values = dict(list(store.values.items())[-MAX_VALUES:])
            keep_json(folder, _name(), {"values": values, "sha256": _digest(values)})


def lookup(text: str) -> float | None:
    """The value kept for ``text``, or None (none kept, or not inside :func:`remembering`)."""
    store = _STORE.get()
    return None if store is None else store.values.get(text)


def remember(text: str, value: float) -> None:
    """Keep ``value`` as the value of ``text`` (inside :func:`remembering`; not a long text or
    a value that is not finite)."""
    store = _STORE.get()
    if store is not None and math.isfinite(value) and len(text.encode()) <= MAX_TEXT:
        store.values[text] = store.learnt[text] = value
