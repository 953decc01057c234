"""Hypothesis over result files (issue 30): a real small result, mutated -- datasets and
attributes deleted, types and shapes changed, nan and inf put in, text with control
characters and rich markup, links of every kind, obstacles with odd attributes -- and
``msketch report`` (table and ``--json``), ``report --dir`` and ``plot`` either succeed with
nothing raw on the terminal or end in one line naming the file, exit 2: never a traceback,
an internal error or a hang.

(``msketch check`` reads problem files, which ``tests/test_fuzz.py`` fuzzes.)
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motionsketch_cli.cli.app import run

from .conftest import PROBLEMS

RAW = ("\x1b", "\x9b", "\x07", "\x08", "\u202e")  # what must never reach the terminal raw


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """The unicycle solved once (steady, 20 points, landed: every group of the layout but a
    robot's frames and the Chebyshev nodes), with a circle added to its obstacles."""
    folder = tmp_path_factory.mktemp("fuzz-good")
    out = folder / "good.h5"
    assert run(["solve", str(PROBLEMS / "unicycle_parallel_park.yaml"), "-o", str(out), "-q",
                "--method", "steady", "--points", "20"]) == 0
    with h5py.File(out, "a") as f:
        f["obstacles"].create_group("0").attrs.update(
            {"type": "circle", "coords": ["x", "y"], "center": [1.0, 0.4], "radius": 0.1,
             "margin": 0.01})
    return out


def _keys(path: Path) -> tuple[list[str], list[str]]:
    """The file's datasets and its objects (groups and datasets, the root as ``/``)."""
    datasets, objects = [], ["/"]
    with h5py.File(path, "r") as f:
        def visit(name, node):
            objects.append(name)
            if isinstance(node, h5py.Dataset):
                datasets.append(name)
        f.visititems(visit)
    return sorted(datasets), sorted(objects)


HOSTILE_TEXT = st.one_of(
    st.sampled_from(["\x1b[2J\x1b[Hfake report", "\x9b31m", "[red]x[/red]", "[link=x]y[/link]",
                     "[bold", r"$\frac{a}{$", "$x^2$", "=HYPERLINK(\"x\")", "", "x\ny",
                     "\u202egnp.", "\x00", "é" * 300]),
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=20),
)
VALUES = st.one_of(
    HOSTILE_TEXT,
    st.sampled_from([np.nan, np.inf, -np.inf, 0, -1, 1e308, True]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-2**63, 2**63 - 1),
    st.lists(HOSTILE_TEXT, max_size=4),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
)


@st.composite
def mutation(draw, datasets: list[str], objects: list[str]):
    """One change to a result file, as (description, function of the open file)."""
    kind = draw(st.sampled_from(["delete", "attr", "del_attr", "dtype", "shape", "nonfinite",
                                 "link", "value", "obstacle"]))
    key = draw(st.sampled_from(datasets))
    where = draw(st.sampled_from(objects))
    if kind == "delete":
        target = draw(st.sampled_from([o for o in objects if o != "/"]))
        return f"delete {target}", lambda f: f.__delitem__(target) if target in f else None
    if kind in ("attr", "del_attr"):
        name = draw(st.sampled_from(["name", "state", "message", "status", "version", "names",
                                     "type", "coords", "center", "radius", "margin", "frames",
                                     "cached", "problem_yaml", "source"]))
        if kind == "del_attr":
            return f"del {where}.{name}", lambda f: (
                f[where].attrs.__delitem__(name) if where in f and name in f[where].attrs
                else None)
        value = draw(VALUES)
        return f"{where}.{name} = {value!r}", lambda f: (
            f[where].attrs.__setitem__(name, value) if where in f else None)
    if kind == "dtype":
        to = draw(st.sampled_from(["i1", "u8", "f2", "c16", "S3", "bool", "str"]))

        def retype(f):
            data = f[key][()]
            del f[key]
            if to == "str":
                f[key] = np.asarray(data).astype(str).astype(object) if np.ndim(data) \
                    else str(data)
                return
            with np.errstate(all="ignore"):
                f[key] = np.asarray(data).astype(to)
        return f"{key} as {to}", retype
    if kind == "shape":
        how = draw(st.sampled_from(["truncate", "empty", "extend", "transpose", "flatten",
                                    "scalar", "extra axis"]))

        def reshape(f):
            data = np.asarray(f[key][()])
            del f[key]
            if how == "truncate" and data.ndim:
                data = data[: max(len(data) // 2, 1)]
            elif how == "empty" and data.ndim:
                data = data[:0]
            elif how == "extend" and data.ndim:
                data = np.concatenate([data, data[:1]])
            elif how == "transpose":
                data = data.T
            elif how == "flatten":
                data = data.ravel()
            elif how == "scalar":
                data = data.ravel()[:1].reshape(()) if data.size else np.float64(0)
            else:
                data = data[..., None]
            f[key] = data
        return f"{key} {how}", reshape
    if kind == "nonfinite":
        value = draw(st.sampled_from([np.nan, np.inf, -np.inf, 1e308]))
        at = draw(st.integers(0, 10**6))

        def poison(f):
            data = np.array(f[key][()])
            if data.dtype.kind != "f":
                return
            if data.ndim == 0:
                data = np.float64(value)
            elif data.size:
                data.flat[at % data.size] = value
            del f[key]
            f[key] = data
        return f"{key} gets {value}", poison
    if kind == "link":
        how = draw(st.sampled_from(["external", "soft", "dangling", "hard", "loop"]))

        def link(f):
            if how == "loop":
                f["errors/loop"] = f["errors"]  # a group hard-linked into itself
                return
            del f[key]
            f[key] = {"external": h5py.ExternalLink("/dev/zero", "/x"),
                      "soft": h5py.SoftLink("/path"), "dangling": h5py.SoftLink("/nowhere"),
                      "hard": f["path"]}[how]
        return f"{key} -> {how} link", link
    if kind == "value":
        value = draw(VALUES)

        def set_value(f):
            del f[key]
            f[key] = value if not isinstance(value, list) or value else np.zeros(0)
        return f"{key} = {value!r}", set_value
    attrs = draw(st.dictionaries(st.sampled_from(["type", "coords", "center", "radius",
                                                  "margin", "lower", "upper", "frames"]),
                                 VALUES, max_size=6))
    group = draw(st.sampled_from(["0", "1", "x", "-1"]))

    def obstacle(f):
        if group in f["obstacles"]:
            del f["obstacles"][group]
        f["obstacles"].create_group(group).attrs.update(attrs)
    return f"obstacles/{group} = {attrs!r}", obstacle


def _mutated(good: Path, folder: Path, changes) -> Path:
    bad = folder / "r.h5"
    shutil.copy(good, bad)
    with h5py.File(bad, "a") as f:
        for _, change in changes:
            try:
                change(f)
            except (TypeError, ValueError, KeyError, OSError):
                pass  # a change h5py cannot store (an object list, a name taken): skip it
    return bad


def _assert_clean(code: int, out: str, err: str, path: Path, what: str) -> None:
    assert "Traceback" not in out + err and "internal error" not in err, (what, err)
    assert code in (0, 2), (what, code, err)
    if code == 2:
        assert err.endswith("\n") and err.count("\n") == 1, (what, err)
        assert str(path) in err, (what, err)
    for raw in RAW:
        assert raw not in out and raw not in err, (what, raw, out[-300:], err)


def _check(capsys, good: Path, changes, *, plot: bool) -> None:
    what = "; ".join(text for text, _ in changes)
    with tempfile.TemporaryDirectory() as folder:
        bad = _mutated(good, Path(folder), changes)
        commands = [("report", bad), ("report", bad, "--json"), ("report", "--dir", folder)]
        if plot:
            commands.append(("plot", bad, "-o", Path(folder) / "f.png"))
        for argv in commands:
            capsys.readouterr()
            code = run([str(a) for a in argv])
            out, err = capsys.readouterr()
            _assert_clean(code, out, err, bad if "--dir" not in argv else Path(folder),
                          f"{argv[0]} {argv[2:]}: {what}")


def _changes(good: Path):
    datasets, objects = _keys(good)
    return st.lists(mutation(datasets, objects), min_size=1, max_size=3)


FUZZ = settings(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


def test_report_survives_a_few_mutated_results(capsys, good):
    """The inner loop's sample: four mutations, report only (about a second)."""
    @settings(FUZZ, max_examples=4)
    @given(_changes(good))
    def check(changes):
        _check(capsys, good, changes, plot=False)

    check()


@pytest.mark.slow
def test_report_survives_mutated_results(capsys, good):
    @settings(FUZZ, max_examples=50)
    @given(_changes(good))
    def check(changes):
        _check(capsys, good, changes, plot=False)

    check()


@pytest.mark.slow
def test_plot_survives_mutated_results(capsys, good):
    @settings(FUZZ, max_examples=8)
    @given(_changes(good))
    def check(changes):
        _check(capsys, good, changes, plot=True)

    check()
