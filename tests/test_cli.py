"""The msketch command through typer's CliRunner: exit codes, messages, files."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from motionsketch_cli.cli.app import app

from .conftest import SMALL_ARM

runner = CliRunner()


def run(*args: str):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


@pytest.mark.slow
def test_solve_then_report_json_reads_back_the_stored_numbers(small_arm, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = run("solve", small_arm)
    assert result.exit_code == 0, result.output
    out = tmp_path / "results" / "small_arm.h5"
    assert out.is_file()
    assert "small_arm" in result.stdout and "final-state error" in result.stdout

    report = run("report", out, "--json")
    assert report.exit_code == 0
    data = json.loads(report.stdout)
    with h5py.File(out) as f:
        assert data["status"] == f.attrs["status"] == "finished"
        assert data["state"] == list(f.attrs["state"])
        stored = f["errors/mean_abs"][()]
        assert [data["errors"]["mean_abs"][n] for n in data["state"]] == stored.tolist()
        for key in ("final_state_error", "max_admissibility", "max_constraint", "length",
                    "energy"):
            assert data["errors"][key] == f[f"errors/{key}"][()]
        assert data["solver"]["points"] == f["solver/points"][()] == 60
        assert data["solver"]["wall_time_s"] == f["solver/wall_time_s"][()] > 0
        assert f["flow/v"].shape == (6, 60, 4)
        assert f.attrs["problem_yaml"] == SMALL_ARM

    table = run("report", out)
    assert table.exit_code == 0
    for name in ("x", "y", "th1", "th2", "final-state error", "Table II"):
        assert name in table.stdout


def test_solve_options_override_the_file(small_arm, tmp_path):
    out = tmp_path / "deep" / "folder" / "o.h5"
    result = run("solve", small_arm, "-o", out, "--points", 31, "--s-max", 0.5, "--k", 50,
                 "--snapshots", 3, "-q")
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    with h5py.File(out) as f:
        assert f["t"].shape == (31,)
        np.testing.assert_allclose(f["flow/s"][()], [0, 0.25, 0.5])
        assert f["solver/k"][()] == 50 and f["solver/s_max"][()] == 0.5


BAD = {
    "missing key": (SMALL_ARM.replace("state: [x, y, th1, th2]\n", ""), "`state`"),
    "unknown symbol": (SMALL_ARM.replace("sin(th2) - y", "sin(th2) - z"),
                       ":6: `constraints.holonomic[1]`: unknown symbol `z`"),
    "start of other length": (SMALL_ARM.replace(
        "start: {x: sqrt(2)/2, y: 1 - sqrt(2)/2, th1: pi/2, th2: -pi/4}", "start: [0, 1]"),
        ":8: `start`: expected 4 values"),
    "state of other length": (SMALL_ARM.replace("[x, y, th1, th2]", "[x, y, th1, th2, th3]"),
                              "`start`: expected 5 values"),
    "start off the constraint": (SMALL_ARM.replace("y: 1 - sqrt(2)/2,", "y: 1 - sqrt(2)/2 + 1e-8,"),
                                 ":8: `start`: violates `constraints.holonomic[1]`"),
    "malformed yaml": ("state: [x, y\nstart: 1\n", ":2: not valid YAML"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_exits_2_with_one_line_and_no_output(case, tmp_path, monkeypatch):
    text, expected = BAD[case]
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    result = run("solve", path)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(str(path)) and expected in lines[0], lines[0]
    assert "Traceback" not in result.output
    assert not (tmp_path / "results").exists() or not any((tmp_path / "results").iterdir())


def test_unwritable_output_path(small_arm, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    target = blocker / "out.h5"
    result = run("solve", small_arm, "-o", target)
    assert result.exit_code == 2
    assert result.stderr.strip().startswith(str(target))
    assert "cannot write" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not target.exists()
    folder = run("solve", small_arm, "-o", tmp_path)
    assert folder.exit_code == 2 and "is a folder" in folder.stderr


def test_missing_problem_file(tmp_path):
    result = run("solve", tmp_path / "nope.yaml")
    assert result.exit_code == 2
    assert result.stderr.strip() == f"{tmp_path / 'nope.yaml'}: no such file"


def test_report_of_a_file_that_is_not_a_result(tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"definitely not hdf5")
    result = run("report", junk)
    assert result.exit_code == 2 and result.stderr.startswith(str(junk))
    with h5py.File(tmp_path / "empty.h5", "w"):
        pass
    result = run("report", tmp_path / "empty.h5")
    assert result.exit_code == 2 and "not a motionsketch result" in result.stderr


def test_check_prints_the_geometry(problems_dir):
    result = run("check", problems_dir / "two_link_vertical.yaml")
    assert result.exit_code == 0, result.output
    assert "F_c" in result.stdout and "F_f" in result.stdout
    assert "G[x,x] = 2*k" in result.stdout  # two unit covectors in x: k*(1 + 1)
    assert "full rank" in result.stdout


def test_plot_writes_a_png(small_arm, tmp_path):
    out = tmp_path / "r.h5"
    assert run("solve", small_arm, "-o", out, "-q").exit_code == 0
    fig = tmp_path / "fig.png"
    result = run("plot", out, "-o", fig, "--coords", "th1,th2")
    assert result.exit_code == 0, result.output
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = run("plot", out, "-o", fig, "--coords", "th1,zz")
    assert bad.exit_code == 2 and "`--coords`" in bad.stderr


def test_version():
    result = run("--version")
    assert result.exit_code == 0 and result.stdout.startswith("msketch ")


def test_python_dash_m(small_arm, tmp_path):
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "motionsketch_cli", "report",
                           str(tmp_path / "none.h5")], capture_output=True, text=True)
    assert done.returncode == 2 and "no such file" in done.stderr
    assert Path(small_arm).exists()


def test_report_without_a_file_summarises_the_results_folder(small_arm, tmp_path, monkeypatch):
    import os
    import time

    monkeypatch.chdir(tmp_path)
    assert run("report").stdout.startswith("no results in results")
    assert run("solve", small_arm, "-q", "--method", "steady").exit_code == 0
    older = tmp_path / "results" / "older.h5"
    assert run("solve", small_arm, "-q", "-o", older).exit_code == 0
    os.utime(older, (time.time() - 100, time.time() - 100))
    (tmp_path / "results" / "junk.h5").write_bytes(b"not hdf5")
    result = run("report")
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0] == "results in results (newest first)"
    assert lines[1].split() == ["file", "status", "method", "N", "k", "form", "final", "err",
                                "landed", "mean_abs", "energy", "solve", "s"]
    rows = [line.split() for line in lines[3:5]]
    assert [r[0] for r in rows] == ["small_arm.h5", "older.h5"]  # newest first
    assert rows[0][1:3] == ["finished", "steady"] and rows[1][2] == "flow"
    assert any(line.startswith("junk.h5: not a result:") for line in lines)
    data = json.loads(run("report", "--json").stdout)
    assert [row["file"] for row in data] == ["junk.h5", "small_arm.h5", "older.h5"]
    with h5py.File(tmp_path / "results" / "small_arm.h5") as f:
        assert data[1]["final_state_error"] == f["errors/final_state_error"][()]
        assert data[1]["points"] == 60 and data[1]["form"] == "projector"
    assert "error" in data[0] and "energy" in data[2]


def test_the_command_line_freezes_its_objects_before_exit_and_a_call_from_python_does_not(
        monkeypatch, capsys):
    # the interpreter's exit then skips collecting them (0.4 s of sympy/scipy/Dask objects)
    import gc
    import sys

    from motionsketch_cli.__main__ import main

    before = gc.get_freeze_count()
    try:
        assert main(["--version"]) == 0
        assert gc.get_freeze_count() == before  # a caller's objects stay collectable
        monkeypatch.setattr(sys, "argv", ["msketch", "--version"])
        # (as a command that planned does not: OMPL's bindings report frozen objects as leaks)
        monkeypatch.delitem(sys.modules, "ompl", raising=False)
        assert main() == 0
        assert gc.get_freeze_count() > before
        monkeypatch.setitem(sys.modules, "ompl", sys)  # a planner's process
        gc.unfreeze()
        assert main() == 0 and gc.get_freeze_count() == 0
    finally:
        gc.unfreeze()
    assert capsys.readouterr().out.count("msketch") == 3
