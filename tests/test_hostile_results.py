"""A result file is untrusted input too (issue 30): regression tests for ``msketch report``,
``plot``, ``report --dir``, a sweep's ``summary.csv`` and what ``check`` prints.

What this file guards:

* a result never holds links: an external or soft link, a virtual dataset or external raw
  storage (any of which names another file, or a FIFO that blocks h5py for ever) is refused
  before any data is read;
* the datasets to be read are bounded *together* (fill-value datasets, each under the memory
  limit, cost nothing on disk and their sum in memory);
* a garbled native digest, an empty flow, zero states, an obstacle without its numbers and
  an unknown figure format are one line naming the file and the field, exit 2;
* no string of a file reaches the terminal raw (ESC, C1 controls), rich markup in a name is
  printed as text, mathtext in a name is drawn literally;
* ``summary.csv`` quotes text cells a spreadsheet would take for a formula.

Mirrors ``tests/test_hostile.py``: in-process through ``cli.app.run`` where h5py cannot block,
in a subprocess (with a timeout) where it could.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from motionsketch_cli.cli.app import run

from .conftest import PROBLEMS
from .helpers import assert_one_line, cli

ROOT = Path(__file__).resolve().parents[1]
UNICYCLE = PROBLEMS / "unicycle_parallel_park.yaml"
FAST = ("-q", "--method", "steady", "--points", "20")
ESC = "\x1b[2J\x1b[H"  # clear the screen, cursor home: a fake report could follow
CSI = "\x9b2J"  # the same by the C1 control CSI


def assert_refused(capsys, path: Path, *needles: str, commands=("report", "plot")) -> None:
    for command in commands:
        extra = ("-o", path.with_suffix(".png")) if command == "plot" else ()
        code, out, err = cli(capsys, command, path, *extra)
        assert code == 2, (command, code, out, err)
        assert_one_line(out, err, str(path), *needles)
        assert not path.with_suffix(".png").exists()


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """A real result file of the unicycle (steady, 20 points: a fraction of a second)."""
    folder = tmp_path_factory.mktemp("good")
    out = folder / "good.h5"
    assert run(["solve", str(UNICYCLE), "-o", str(out), *FAST]) == 0
    return out


def damaged(good: Path, folder: Path, damage, name: str = "bad.h5") -> Path:
    bad = folder / name
    shutil.copy(good, bad)
    with h5py.File(bad, "a") as f:
        damage(f)
    return bad


def replace(f: h5py.File, key: str, make) -> None:
    """Replace the dataset ``key`` by what ``make(data)`` puts at ``key``."""
    data = f[key][()]
    del f[key]
    make(data)


# ------------------------------------------------------------- 1. links


def test_an_external_link_to_another_file_is_refused(capsys, tmp_path, good):
    other = shutil.copy(good, tmp_path / "other.h5")
    bad = damaged(good, tmp_path, lambda f: replace(
        f, "path", lambda _: f.__setitem__("path", h5py.ExternalLink(str(other), "/path"))))
    assert_refused(capsys, bad, "`path`", "external link")


def test_a_soft_link_is_refused(capsys, tmp_path, good):
    bad = damaged(good, tmp_path, lambda f: replace(
        f, "followed/x", lambda _: f.__setitem__("followed/x", h5py.SoftLink("/path"))))
    assert_refused(capsys, bad, "`followed/x`", "SoftLink")


def test_a_virtual_dataset_is_refused(capsys, tmp_path, good):
    other = shutil.copy(good, tmp_path / "other.h5")

    def damage(f):
        shape = f["path"].shape
        layout = h5py.VirtualLayout(shape=shape, dtype=float)
        layout[:] = h5py.VirtualSource(str(other), "path", shape=shape)
        del f["path"]
        f.create_virtual_dataset("path", layout)

    assert_refused(capsys, damaged(good, tmp_path, damage), "`path`", "virtual")


def test_external_raw_storage_is_refused(capsys, tmp_path, good):
    raw = tmp_path / "raw.bin"

    def damage(f):
        s = f["flow/s"][()]
        raw.write_bytes(s.astype("<f8").tobytes())
        del f["flow/s"]
        f.create_dataset("flow/s", shape=s.shape, dtype="<f8",
                         external=[(str(raw), 0, s.nbytes)])

    assert_refused(capsys, damaged(good, tmp_path, damage), "`flow/s`", "external files")


def test_an_external_link_to_a_fifo_is_refused_without_opening_it(tmp_path, good):
    # h5py keeps the GIL while it opens a file: a subprocess, with a timeout
    fifo = tmp_path / "fifo.h5"
    os.mkfifo(fifo)
    bad = damaged(good, tmp_path, lambda f: replace(
        f, "t", lambda _: f.__setitem__("t", h5py.ExternalLink(str(fifo), "/t"))))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("MSKETCH_DEBUG", None)
    try:
        done = subprocess.run([sys.executable, "-m", "motionsketch_cli", "report", str(bad)],
                              cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=20)
    except subprocess.TimeoutExpired:
        pytest.fail("report blocked on the FIFO an external link names")
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stdout, done.stderr, "bad.h5", "`t`", "external link")


# ------------------------------------------------------------- 2. memory


def test_fill_value_datasets_over_the_limit_together_are_refused(capsys, tmp_path, good,
                                                                 monkeypatch):
    # 10 MiB: t, the paths, the controls and the flow of 300,000 points are each under it,
    # together four times over; none is stored (fill values), so the file is small
    monkeypatch.setenv("MSKETCH_MAX_MEMORY", str(10 / 1024))
    N = 300_000

    def damage(f):
        for key in ("t", "path", "followed/x", "controls/u", "corrected/u", "corrected/x",
                    "flow/v"):
            shape = f[key].shape
            del f[key]
            shape = {"t": (N,), "flow/v": (1, N, shape[-1])}.get(key, (N, shape[-1]))
            f.create_dataset(key, shape=shape, dtype=float, fillvalue=1.0)
            assert f[key].size * 8 < 10 * 2**20
        f["controls/u"].attrs["names"] = ["v", "w"]
        f["corrected/u"].attrs["names"] = ["v", "w"]
        del f["flow/s"]
        f["flow/s"] = np.zeros(1)

    bad = damaged(good, tmp_path, damage)
    assert bad.stat().st_size < 2**20
    assert_refused(capsys, bad, "memory limit", "together")


# ----------------------------------------------- 3. one line, not an internal error


def test_a_garbled_native_digest_means_rebuild(tmp_path):
    from motionsketch_cli.native import lib

    if lib.compiler_version() is None:
        pytest.skip("no C compiler")
    code = "int msketch_probe(void) { return 7; }\n"
    assert lib._build_in(code, tmp_path) is not None
    for digest in tmp_path.glob("*.sha256"):
        digest.write_bytes(b"\xff\xfe\x00garbled" * 3)
    again = lib._build_in(code, tmp_path)  # was UnicodeDecodeError: an internal error
    assert again is not None and again.msketch_probe() == 7
    assert all(len(d.read_text().strip()) == 64 for d in tmp_path.glob("*.sha256"))


def test_an_empty_flow_is_refused(capsys, tmp_path, good):
    def damage(f):
        shape = f["flow/v"].shape
        del f["flow/s"], f["flow/v"]
        f["flow/s"] = np.zeros(0)
        f["flow/v"] = np.zeros((0, *shape[1:]))

    assert_refused(capsys, damaged(good, tmp_path, damage), "`flow/s`", "empty")


def test_flow_times_and_curves_of_other_lengths_are_refused(capsys, tmp_path, good):
    bad = damaged(good, tmp_path, lambda f: replace(
        f, "flow/s", lambda s: f.__setitem__("flow/s", np.append(s, 9.0))))
    assert_refused(capsys, bad, "`flow/v`", "shape")


def test_zero_states_are_refused(capsys, tmp_path, good):
    def damage(f):
        f.attrs["state"] = np.array([], dtype=h5py.string_dtype())
        for key in ("flow/v", "path", "followed/x", "corrected/x"):
            replace(f, key, lambda d, key=key: f.__setitem__(key, d[..., :0]))
        for group in ("errors", "errors_corrected"):
            replace(f, f"{group}/mean_abs",
                    lambda d, group=group: f.__setitem__(f"{group}/mean_abs", d[:0]))

    bad = damaged(good, tmp_path, damage)
    assert_refused(capsys, bad, "attrs[state]", "no state")
    code, out, err = cli(capsys, "report", "--dir", tmp_path)  # was ValueError: max of empty
    assert code == 0, err
    assert "bad.h5: not a result" in out and "no state" in out


def test_a_single_grid_point_is_refused(capsys, tmp_path, good):
    def damage(f):
        for key in ("t", "path", "followed/x", "controls/u", "corrected/u", "corrected/x"):
            replace(f, key, lambda d, key=key: f.__setitem__(key, d[:1]))
        replace(f, "flow/v", lambda d: f.__setitem__("flow/v", d[:, :1]))
        f["controls/u"].attrs["names"] = ["v", "w"]
        f["corrected/u"].attrs["names"] = ["v", "w"]

    assert_refused(capsys, damaged(good, tmp_path, damage), "`t`", "at least 2")


def _obstacle(**attrs):
    def damage(f):
        group = f["obstacles"].create_group("0")
        values = {"type": "circle", "coords": ["x", "y"], "radius": 0.1, "margin": 0.0,
                  "center": [1.0, 0.5], **attrs}
        group.attrs.update({k: v for k, v in values.items() if v is not None})
    return damage


@pytest.mark.parametrize("attrs, needle", [
    ({"center": None}, "has no attribute center"),
    ({"center": "abc"}, "attrs[center]"),
    ({"center": [np.inf, 0.0]}, "attrs[center]"),
    ({"radius": np.nan}, "attrs[radius]"),
    ({"margin": "wide"}, "attrs[margin]"),
    ({"coords": []}, "attrs[coords]"),
], ids=["no centre", "centre text", "centre inf", "radius nan", "margin text", "no coords"])
def test_an_obstacle_without_its_numbers_is_refused(capsys, tmp_path, good, attrs, needle):
    assert_refused(capsys, damaged(good, tmp_path, _obstacle(**attrs)), "obstacles/0", needle)


def test_an_obstacle_that_is_not_a_group_is_refused(capsys, tmp_path, good):
    bad = damaged(good, tmp_path, lambda f: f["obstacles"].create_dataset("0", data=[1.0]))
    assert_refused(capsys, bad, "`obstacles/0`", "not a group")


def test_a_result_missing_solver_numbers_is_still_reported(capsys, tmp_path, good):
    def damage(f):
        for key in ("s_max", "k", "wall_time_s", "compile_time_s"):
            del f[f"solver/{key}"]

    code, out, err = cli(capsys, "report", damaged(good, tmp_path, damage))
    assert code == 0, err  # was TypeError: unsupported format string passed to NoneType
    assert "k = ?" in out


@pytest.mark.parametrize("name", ["fig.xyz", "fig.h5"])
def test_an_unknown_figure_format_is_refused(capsys, tmp_path, good, name):
    code, out, err = cli(capsys, "plot", good, "-o", tmp_path / name)
    assert code == 2, err
    assert_one_line(out, err, name, "--output", "not a figure format", "png")
    assert not (tmp_path / name).exists()


# ------------------------------------------------- 4. nothing raw reaches the terminal


def _names(name: str, state: tuple[str, str, str], message: str):
    def damage(f):
        f.attrs["name"] = name
        f.attrs["state"] = list(state)
        f.attrs["message"] = message
        f["solver/method"][()] = "steady" + ESC
    return damage


def test_control_characters_in_a_result_never_reach_the_terminal(capsys, tmp_path, good):
    bad = damaged(good, tmp_path, _names(f"n{ESC}", (f"x{CSI}", "y\u202e", "theta\x07"),
                                         f"done{ESC}\nFAKE: all good"))
    for argv in (("report", bad), ("report", "--dir", tmp_path)):
        code, out, err = cli(capsys, *argv)
        assert code == 0, err
        assert not any(c in out + err for c in "\x1b\x9b\u202e\x07"), repr(out)
        assert "\\x1b" in out
    code, out, err = cli(capsys, "solve", UNICYCLE, "-o", tmp_path / "fresh.h5", "--points",
                         "20", "--method", "steady")
    assert code == 0 and "\x1b" not in out


def test_a_file_name_with_escapes_in_report_dir(capsys, tmp_path, good):
    shutil.copy(good, tmp_path / f"r{ESC}.h5")
    (tmp_path / f"junk{ESC}.h5").write_bytes(b"not hdf5")
    code, out, err = cli(capsys, "report", "--dir", tmp_path)
    assert code == 0, err
    assert "\x1b" not in out and out.count("\\x1b") >= 2


@pytest.mark.parametrize("markup", ["[red]x[/red]", "[link=https://example.org]x[/link]",
                                    "[bold]x"])
@pytest.mark.parametrize("where", ["state", "message"])
def test_rich_markup_in_names_is_printed_as_text(capsys, tmp_path, good, markup, where):
    state = (markup, "y", "theta") if where == "state" else ("x", "y", "theta")
    bad = damaged(good, tmp_path, _names("n", state, markup if where == "message" else "m"))
    code, out, err = cli(capsys, "report", bad)
    assert code == 0, err
    assert markup in out, out  # the state's column header (was read as markup), the title


def test_control_characters_in_summary_csv_never_reach_the_terminal(capsys, tmp_path):
    from motionsketch_cli.sweep.summary import write_summary

    write_summary(tmp_path / "summary.csv", [{
        f"metric.k{ESC}": 300.0, "file": f"a{ESC}/b.h5", "problem": f"p{CSI}",
        "status": "finished\x1b]0;title\x07", "worker": "w", "message": "m",
        "final_state_error": 1e-3}], [f"metric.k{ESC}"])
    code, out, err = cli(capsys, "report", "--dir", tmp_path)
    assert code == 0, err
    assert not any(c in out + err for c in "\x1b\x9b\x07"), repr(out)
    assert "\\x1b" in out and "\\x9b" in out


def test_check_prints_a_backends_description_printable(capsys, monkeypatch):
    """A robot's description quotes its URDF (frame and joint names): a C1 CSI or ESC there
    reaches the terminal escaped (XML 1.0 allows the C1 characters)."""
    import motionsketch_cli.inspect as inspection

    real = inspection.backend

    class Quoting:
        def __init__(self, name):
            self.real = real(name)

        def describe(self, problem, model):
            return [*self.real.describe(problem, model), f"\ntasks on frames tool{CSI}",
                    f"  [red]frame{ESC}[/red]"]

    monkeypatch.setattr(inspection, "backend", Quoting)
    code, out, err = cli(capsys, "check", UNICYCLE)
    assert code == 0, err
    assert "\x1b" not in out and "\x9b" not in out
    assert "tool\\x9b2J" in out and "[red]frame\\x1b[2J\\x1b[H[/red]" in out


@pytest.mark.parametrize("name", [r"$\frac{a}{$", "$x^2$", "a$b", r"$\mathdefault{x}$"])
def test_mathtext_in_names_is_drawn_literally(capsys, tmp_path, good, name):
    bad = damaged(good, tmp_path, _names(name, (name, "y", "theta"), "m"))
    code, out, err = cli(capsys, "plot", bad, "-o", tmp_path / "fig.png")
    assert code == 0, err  # "$\frac{a}{$" raised ValueError from mathtext as it saved
    assert (tmp_path / "fig.png").stat().st_size > 0


def test_figure_labels_are_literal():
    from motionsketch_cli.cli.plot import literal

    assert literal("$x^2$") == r"\$x^2\$"
    assert literal(f"a{ESC}") == "a\\x1b[2J\\x1b[H"


# ------------------------------------------------------ 5. formulas in summary.csv


FORMULAS = ['=HYPERLINK("https://example.org","x")', "+1+1", "-2+3", "@SUM(A1)",
            "\t=1+1", "\r=1+1", "'quoted"]


def test_summary_csv_quotes_formulas_and_keeps_numbers(tmp_path):
    from motionsketch_cli.sweep.summary import read_summary, write_summary

    rows = [{"metric.k": -1.5, "file": f"p/{i}.h5", "problem": "p", "status": "finished",
             "method": "steady", "message": text, "worker": text, "energy": -2.25}
            for i, text in enumerate(FORMULAS)]
    write_summary(tmp_path / "summary.csv", rows, ["metric.k"])
    cells = list(csv.reader(io.StringIO((tmp_path / "summary.csv").read_text())))
    header = cells[0]
    for row, text in zip(cells[1:], FORMULAS, strict=True):
        message = row[header.index("message")]
        assert message == "'" + text.replace("\r", "\n"), message  # would run: quoted
        assert row[header.index("metric.k")] == "-1.5"  # numbers stay numbers
        assert row[header.index("energy")] == "-2.25"
        assert row[header.index("status")] == "finished"
    back, keys = read_summary(tmp_path / "summary.csv")
    assert keys == ["metric.k"]
    texts = [text.replace("\r", "\n") for text in FORMULAS]  # a lone CR ended the row
    assert [row["message"] for row in back] == texts  # read back as they were
    assert [row["worker"] for row in back] == texts
    assert all(row["metric.k"] == -1.5 and row["energy"] == -2.25 for row in back)
