"""A sweep's plan: the Cartesian product of ``--set`` values over problem files, every run
validated before the first is dispatched (a bad value is a one-line error naming the run,
exit 2).  Pure: no run is solved here (:mod:`run`), nothing is written."""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from motionsketch_cli.errors import ProblemValueError, display_path, shorten
from motionsketch_cli.io.atomic import check_target
from motionsketch_cli.load import problem_from_data, problem_from_text
from motionsketch_cli.spec.yaml import read_problem_text, read_yaml

#: Most runs one sweep may plan (a typo in a range must not plan a million solves).
MAX_RUNS = 5_000  # validating a run costs 6-11 ms: 5,000 are planned within a minute
_SAFE = re.compile(r"[^A-Za-z0-9._+-]")
#: Longest result file name (most file systems allow 255 bytes).
NAME_BYTES = 200
#: The runs' YAML is written by libyaml where PyYAML has it (ten times faster than the pure
#: Python emitter; the same safe subset: plain mappings, lists and scalars).
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


@dataclass(frozen=True)
class Run:
    """One solve of a sweep: the problem text with its overrides applied."""

    source: str  # the problem file
    text: str  # its text with the overrides (YAML)
    sha256: str  # of the original file's text
    overrides: tuple[tuple[str, Any], ...]
    name: str
    label: str
    path: Path
    cost: float = 1.0  # a guess of its work (its grid points): the larger ones start first
    allow: tuple[str, ...] = ()  # the paths outside its folder its fields may name

    @property
    def overrides_json(self) -> str:
        return json.dumps(dict(self.overrides), sort_keys=False)


def parse_values(spec: str) -> tuple[str, list[Any]]:
    """``--set KEY=V1,V2,...`` or ``--set KEY=A:B:N`` -> (KEY, values)."""
    if "=" not in spec:
        raise ProblemValueError(f"`{shorten(spec)}` is not KEY=VALUES (e.g. metric.k=100,300 "
                                "or solver.points=100:400:4)", field="--set")
    key, raw = (part.strip() for part in spec.split("=", 1))
    if not key or not all(part.isidentifier() for part in key.split(".")):
        raise ProblemValueError(f"`{shorten(key)}` is not a dotted key of the problem file "
                                "(e.g. metric.k)", field="--set")
    range_match = re.fullmatch(r"([^:,]+):([^:,]+):([^:,]+)", raw.strip())
    if range_match:
        try:
            a, b, n = float(range_match[1]), float(range_match[2]), int(range_match[3])
        except ValueError:
            raise ProblemValueError(f"`{shorten(raw)}` is not a range A:B:N of numbers",
                                    field=f"--set {key}") from None
        if not (1 <= n <= MAX_RUNS and math.isfinite(a) and math.isfinite(b)):
            raise ProblemValueError(f"a range A:B:N needs finite ends and 1 <= N <= {MAX_RUNS}",
                                    field=f"--set {key}")
        values = [float(v) for v in np.linspace(a, b, n)]
        if all(v.is_integer() for v in values):  # solver.points=100:400:4 gives whole numbers
            values = [int(v) for v in values]
        return key, values
    values = [_scalar(item, key) for item in raw.split(",")]
    return key, values


def _scalar(item: str, key: str) -> Any:
    """One value of ``--set``: an integer, a number, true/false, or text (a word such as
    ``steady``, an expression such as ``0.5*sin(pi*t)``) -- read strictly, not as YAML 1.1
    (where ``1:30`` is the base-60 number 90)."""
    text = item.strip()
    for kind in (int, float):
        try:
            value = kind(text)
        except ValueError:
            continue
        if kind is float and not math.isfinite(value):
            break
        return value
    if text in ("true", "false"):
        return text == "true"
    if text and text[0] not in "[{" and text.lower().lstrip("+-") not in ("nan", "inf",
                                                                         "infinity"):
        return text  # a word or an expression (`0.5*sin(pi*t)`): the problem's checks judge it
    raise ProblemValueError(f"`{shorten(item)}` is not a value (a number, true/false, a word or "
                            "an expression; a range is A:B:N)", field=f"--set {key}")


def _labels(keys: list[str]) -> list[str]:
    """Short names of the keys for file names: the last part where that is unambiguous."""
    last = [k.split(".")[-1] for k in keys]
    return [lk if last.count(lk) == 1 else k for lk, k in zip(last, keys, strict=True)]


def _value_text(value: Any) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return _SAFE.sub("_", text)


def _apply(data: dict, key: str, value: Any) -> None:
    node = data
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ProblemValueError(f"`{part}` is not a mapping in this file, so `{key}` "
                                    "cannot be set", field=f"--set {key}")
        node = child
    node[parts[-1]] = value


def plan(files: Iterable[str | Path], sets: list[tuple[str, list[Any]]],
         out_dir: Path, *, allow: tuple[str, ...] = ()) -> list[Run]:
    """Every run of the sweep, validated (see the module docstring); ``allow``: the paths
    outside a problem file's folder its fields may name (``--allow-outside``).

    Raises
    ------
    ProblemError
        A file that does not load, or a run whose overrides make it invalid (the message
        names the run).
    """

    keys = [key for key, _ in sets]
    if len(set(keys)) != len(keys):
        raise ProblemValueError("a key is set twice", field="--set")
    count = math.prod(len(values) for _, values in sets) if sets else 1
    files = [Path(f) for f in files]
    if count * len(files) > MAX_RUNS:
        raise ProblemValueError(f"{count * len(files)} runs; at most {MAX_RUNS} per sweep",
                                field="--set")
    labels = _labels(keys)
    runs: list[Run] = []
    for file in files:
        original = read_problem_text(file)
        source = display_path(file)
        base = problem_from_text(original, source, allow=allow)  # the file must be valid
        lines = base.lines
        sha = hashlib.sha256(original.encode()).hexdigest()
        original_data, _ = read_yaml(original, source)  # read once, copied per run
        for combo in itertools.product(*(values for _, values in sets)):
            data = copy.deepcopy(original_data)
            overrides = tuple(zip(keys, combo, strict=True))
            for key, value in overrides:
                _apply(data, key, value)
            label = ",".join(f"{lab}={_value_text(v)}" for lab, v in zip(labels, combo,
                                                                         strict=True)) or "run"
            text = yaml.dump(data, Dumper=_DUMPER, sort_keys=False)
            try:  # the data the worker will read back from the text (safe YAML round trip)
                problem = problem_from_data(data, lines, text, f"{source} [{label}]",
                                            allow=allow)
            except ProblemValueError as exc:
                raise ProblemValueError(f"run {label}: {exc.message}", source=source,
                                        field=exc.field, line=lines.get(exc.field or "")
                                        ) from None
            name = problem.name if problem.name else base.name
            runs.append(Run(source=source, text=text, sha256=sha, overrides=overrides,
                            name=name, label=label, path=out_dir / name / f"{label}.h5",
                            cost=float(problem.solver.points), allow=allow))
    long = [run for run in runs if len(run.path.name.encode()) > NAME_BYTES]
    if long:
        raise ProblemValueError(f"the result file name of run {shorten(long[0].label)} would "
                                f"be longer than {NAME_BYTES} bytes; sweep fewer keys at once",
                                field="--set")
    paths = [run.path for run in runs]
    if len(set(paths)) != len(paths):
        raise ProblemValueError("two runs would write the same result file (two files with "
                                "the same problem name?); sweep them apart", field="--set")
    return runs


def check_outputs(runs: list[Run], out_dir: Path,
                  avoid: Iterable[tuple[str | Path, str]] = ()) -> None:
    """Refuse, before any run, a sweep that would write outside its folder or over its
    inputs: the folder ``out_dir`` and each problem's folder in it must be real folders
    (or absent), never symbolic links (a planted link would take the results, and the
    removal of stale temporaries, elsewhere); ``summary.csv`` and every result file must
    be none of the inputs ``avoid`` (pairs of a path and what it is), no link, no special
    file (:func:`io.atomic.check_target`).

    Raises
    ------
    OutputError
        Naming the path and what is wrong with it.
    """
    avoid = list(avoid)
    hint = "remove it, or give another folder with `-o`"
    for folder in [out_dir, *sorted({run.path.parent for run in runs})]:
        check_target(folder, avoid=avoid, hint=hint, folder=True)
    for path in [out_dir / "summary.csv", *(run.path for run in runs)]:
        check_target(path, avoid=avoid, hint=hint)


def grid_sets(path: Path) -> list[str]:
    """``--grid FILE``: {KEY: [values] or 'A:B:N'} as --set specifications (the file read
    by the one YAML reader, :func:`spec.yaml.read_yaml`, with its limits)."""
    where = display_path(path)
    text = read_problem_text(path)
    data, _ = read_yaml(text, where, "expected a mapping KEY: [values] or KEY: 'A:B:N'")
    if not data:
        raise ProblemValueError("expected a mapping KEY: [values] or KEY: 'A:B:N'",
                                source=where)
    specs = []
    for key, values in data.items():
        if isinstance(values, list) and values:
            specs.append(f"{key}=" + ",".join(str(v) for v in values))
        elif isinstance(values, (str, int, float)) and not isinstance(values, bool):
            specs.append(f"{key}={values}")
        else:
            raise ProblemValueError(f"`{shorten(key)}`: expected a list of values or "
                                    "'A:B:N'", source=where, field=str(key))
    return specs
