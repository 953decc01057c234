"""The contract of the result file's layout (``motionsketch_cli/io/store.py``, its
:data:`LAYOUT` table) and of the ``solver:`` block's schema (``spec/solver.py``,
:data:`SCHEMA`): the two tables the docs are generated from and users' scripts read by.

Small problems of every kind are solved and written with :func:`write_result` (a flow with a
sweep's attributes, a Chebyshev steady solve, drift, a robot with tasks and an obstacle),
and each file is walked with h5py:

* every key written (root attributes, groups, datasets, the attributes of groups and
  datasets) is declared by a row of LAYOUT, of the row's kind and shape (N, n, p, S, M read
  off the file) -- a dataset's attributes are declared in its row's meaning
  (``attr names``), and a row of "the keys of errors/" declares those in its place;
* every row marked ``always`` is there, and so is every row whose condition the case meets
  (``CASES``: a Chebyshev steady solve, a robot, drift, ...);
* the file reads back (:func:`read_result`);
* every shape's attributes (:meth:`Obstacle.to_dict`, a robot's ``frames``) have their rows.

And SCHEMA's keys are :class:`SolverSettings`' fields, in their order.

A new key written to a result file needs its row in LAYOUT (this test fails until then); a
new kind of result, a case here meeting its condition.  A new key of ``solver:`` needs its
row in SCHEMA and its field in SolverSettings.
"""

from __future__ import annotations

import dataclasses
import re

import h5py
import numpy as np
import pytest

from motionsketch_cli import load_problem, problem_from_text, read_result, solve, write_result
from motionsketch_cli.io.store import ERROR_KEYS, LAYOUT, SOLVER_TEXT, Entry
from motionsketch_cli.spec.obstacles import SHAPES
from motionsketch_cli.spec.solver import SCHEMA, SolverSettings

from ..conftest import PROBLEMS, SMALL_ARM

ALWAYS = "always"
#: case -> (problem, solve's options, the result's extra root attributes, the conditions of
#: LAYOUT's ``when`` it meets besides ``always``).
STEADY = {"methods steady and auto", "method steady"}
CASES = {
    "small_arm-flow": ("small_arm", {},
                       {"sweep_overrides": '{"metric.k": 100}', "sweep_problem_sha256": "0" * 64},
                       {"solver.correct", "a run of msketch sweep"}),
    "small_arm-chebyshev": ("small_arm", {"method": "steady"}, {},
                            {"solver.correct", *STEADY, "a Chebyshev steady solve",
                             "a Chebyshev steady solve, landed"}),
    "double_integrator": ("double_integrator", {"points": 40}, {},
                          {"solver.correct", *STEADY, "a system with drift"}),
    "panda_obstacle": ("panda_obstacle", {"points": 40}, {},
                       {"solver.correct", *STEADY, "a Chebyshev steady solve",
                        "a Chebyshev steady solve, landed", "a robot", "a robot with tasks"}),
}


def problem_of(name: str):
    if name == "small_arm":
        return problem_from_text(SMALL_ARM, "small_arm.yaml")
    return load_problem(PROBLEMS / f"{name}.yaml")


@pytest.fixture(scope="module", params=sorted(CASES))
def result(request, tmp_path_factory):
    """The case's result file, solved and written once for the module."""
    name, options, attrs, conditions = CASES[request.param]
    solution = solve(problem_of(name), **options)
    path = write_result(tmp_path_factory.mktemp("layout") / f"{request.param}.h5", solution,
                        attrs=attrs)
    return path, {ALWAYS, *conditions}


def pattern(key: str) -> re.Pattern:
    """A LAYOUT key as a regular expression: ``{J}`` an index, ``{NAME}`` and ``*`` a name."""
    parts = re.split(r"(\{J\}|\{NAME\}|\*)", key)
    wild = {"{J}": r"\d+", "{NAME}": r"[^/.]+", "*": r"[^/.]+"}
    return re.compile("".join(wild.get(p, re.escape(p)) for p in parts) + r"\Z")


def row_of(key: str) -> Entry | None:
    """The row declaring ``key``, with "the keys of P/" followed to P's rows."""
    for entry in LAYOUT:
        if pattern(entry.key).match(key):
            follow = re.search(r"the keys of (\w+)/", entry.meaning)
            if follow and "*" in entry.key:
                prefix = entry.key[: entry.key.index("*")]
                return row_of(follow.group(1) + "/" + key[len(prefix):])
            return entry
    return None


def written(f: h5py.File) -> dict[str, tuple[str, object]]:
    """Every key of the file -> (its kind as LAYOUT names them, the object or value)."""
    out: dict[str, tuple[str, object]] = {f"/.{a}": ("attr", v) for a, v in f.attrs.items()}

    def visit(name: str, obj) -> None:
        if isinstance(obj, h5py.Group):
            out[name] = ("group", obj)
        else:
            out[name] = ("scalar" if obj.shape == () else "dataset", obj)
        for a, v in obj.attrs.items():
            out[f"{name}.{a}"] = ("attr", v)

    f.visititems(visit)
    return out


def sizes(f: h5py.File) -> dict[str, int]:
    """The letters of LAYOUT's shapes, read off the file."""
    out = {"N": len(f["t"]), "n": len(f.attrs["state"]), "p": f["controls/u"].shape[1],
           "S": len(f["flow/s"])}
    if "nodes/t" in f:
        out["M"] = len(f["nodes/t"])
    for group, letter in (("controls", "K"), ("corrected", "L")):  # their knots
        if f"{group}/knots_t" in f:
            out[letter] = len(f[f"{group}/knots_t"])
    if "sketch/waypoints" in f:  # a planner's sketch
        out["W"] = len(f["sketch/waypoints"])
    if "body/radius" in f:  # a robot's collision spheres
        out["B"] = len(f["body/radius"])
    if "trajectory/t" in f:  # a timed path
        out["Q"] = len(f["trajectory/t"])
    if "skeleton/parents" in f:  # a robot's joints
        out["J"] = len(f["skeleton/parents"])
    return out


def shape_of(text: str, letters: dict[str, int]) -> tuple[int, ...]:
    dims = [d.strip() for d in text.strip("[]").split(",") if d.strip()]
    return tuple(int(d) if d.isdigit() else letters[d] for d in dims)


def parents(key: str) -> set[str]:
    parts = key.split("/")
    return {"/".join(parts[:i]) for i in range(1, len(parts))}


def test_every_written_key_is_declared(result):
    path, _ = result
    with h5py.File(path, "r") as f:
        keys, letters = written(f), sizes(f)
        # the groups the rows imply: their parents, and those whose attributes they are
        groups = {g for e in LAYOUT for g in parents(e.key)} | {
            e.key.rpartition(".")[0] for e in LAYOUT if e.kind == "attr" and e.key[0] != "/"}
        for key, (kind, obj) in keys.items():
            if kind == "group" and any(pattern(g).match(key) for g in groups):
                continue
            owner, _, attribute = key.rpartition(".")
            if kind == "attr" and owner in keys and keys[owner][0] != "group":
                # a dataset's attribute: named in its row's meaning
                row = row_of(owner)
                assert row is not None and f"attr {attribute}" in row.meaning, \
                    f"{key}: not declared in LAYOUT"
                continue
            row = row_of(key)
            assert row is not None, f"{key}: not declared in LAYOUT"
            assert row.kind == kind, f"{key}: a {kind}, LAYOUT says {row.kind}"
            if kind == "dataset":
                assert obj.shape == shape_of(row.shape, letters), f"{key}: shape {obj.shape}"
            if kind == "attr" and row.shape:
                assert np.shape(obj) == shape_of(row.shape, letters), key


def test_the_rows_of_its_conditions_are_present(result):
    """Every row marked always, and every row whose condition the case meets (obstacles'
    attributes aside: their ``an obstacle`` names the shapes', not every obstacle's)."""
    path, conditions = result
    with h5py.File(path, "r") as f:
        keys = written(f)
    for entry in LAYOUT:
        if entry.when not in conditions:
            continue
        found = [k for k in keys if pattern(entry.key).match(k)]
        assert found, f"{entry.key} ({entry.when}) is missing"
        assert all(keys[k][0] == entry.kind or "*" in entry.key for k in found), entry.key


def test_the_file_reads_back(result):
    path, conditions = result
    stored = read_result(path)
    assert stored.v.shape[1:] == stored.planned.shape
    assert (stored.corrected_u is not None) == ("solver.correct" in conditions)


def test_the_layout_table_is_well_formed():
    keys = [e.key for e in LAYOUT]
    assert len(keys) == len(set(keys)), "a key declared twice"
    letters = dict.fromkeys("NnpSMKLWBQJ", 1)
    for entry in LAYOUT:
        assert entry.kind in ("attr", "dataset", "scalar", "group"), entry.key
        assert entry.when and entry.meaning, entry.key
        if entry.kind == "dataset":
            shape_of(entry.shape, letters)  # only the letters the file defines
        if entry.kind in ("scalar", "group"):
            assert entry.shape == "", entry.key
    assert {f"errors/{key}" for key in ERROR_KEYS} <= set(keys)
    assert {f"solver/{key}" for key in SOLVER_TEXT} <= set(keys)


@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_every_shapes_attributes_are_declared(kind):
    """``obstacles/J`` holds an obstacle's :meth:`Obstacle.to_dict` (a robot's with its
    frames): every shape's keys, not only those of the shapes solved above."""
    keys = {"type", "coords", "margin", *SHAPES[kind].keys, "frames"}
    assert {f"obstacles/{{J}}.{key}" for key in keys} <= {e.key for e in LAYOUT}


def test_the_solver_schema_is_the_settings():
    assert tuple(o.key for o in SCHEMA) == tuple(
        f.name for f in dataclasses.fields(SolverSettings))
