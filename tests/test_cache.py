"""The compile cache: bit-identical results, no sympy on a hit, invalidation (issue 4)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
from typer.testing import CliRunner

from motionsketch_cli import solve
from motionsketch_cli.cache import CACHE_ENV, cache_dir, load_problem_cached
from motionsketch_cli.cli import app

from .conftest import ROOT, SMALL_ARM


def test_a_hit_gives_bit_identical_results(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    path = tmp_path / "arm.yaml"
    path.write_text(SMALL_ARM)
    p1, c1 = load_problem_cached(path)
    p2, c2 = load_problem_cached(path)
    assert not c1.cached and c2.cached
    assert p1.symbolic and not p2.symbolic
    assert c2.source == c1.source
    s1, s2 = solve(p1, compiled=c1), solve(p2, compiled=c2)
    np.testing.assert_array_equal(s1.flow.v, s2.flow.v)
    np.testing.assert_array_equal(s1.controls.u, s2.controls.u)
    np.testing.assert_array_equal(s1.corrected.followed, s2.corrected.followed)
    for key, value in vars(s1.controls.errors).items():
        np.testing.assert_array_equal(value, getattr(s2.controls.errors, key))
    np.testing.assert_array_equal(p1.start, p2.start)
    assert p1.solver == p2.solver and p1.lines == p2.lines


def test_changes_invalidate_what_they_touch(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    path = tmp_path / "arm.yaml"
    path.write_text(SMALL_ARM)
    _, first = load_problem_cached(path)
    # a new k (or start, grid): the text changes, the symbolic content does not -> code reused
    path.write_text(SMALL_ARM.replace("{k: 300}", "{k: 30}"))
    problem, second = load_problem_cached(path)
    assert problem.symbolic and second.cached and second.k == 30
    # a changed expression: compiled afresh, and the geometry really differs
    path.write_text(SMALL_ARM.replace("cos(th1) + cos(th2) - x", "cos(th1) + cos(th2) - x + 0"
                                      ).replace("th2: -pi/4 + pi/2*t", "th2: -pi/4 + pi/2*t**2"))
    _, third = load_problem_cached(path)
    assert not third.cached and third.source != first.source
    x = np.array([[0.3, 0.2, 1.0, -0.5]])
    np.testing.assert_array_equal(third.F(x), first.F(x))  # same constraints
    t = np.linspace(0, 1, 7)
    assert not np.array_equal(third.sketch(t), first.sketch(t))  # new sketch


def test_a_cached_solve_does_not_import_sympy(tmp_path):
    env = {**os.environ, CACHE_ENV: str(tmp_path / "cache")}
    code = ("import sys\n"
            "from motionsketch_cli.cache import load_problem_cached\n"
            "from motionsketch_cli import solve\n"
            f"p, c = load_problem_cached({str(ROOT / 'problems' / 'two_link_vertical.yaml')!r})\n"
            "s = solve(p, compiled=c, points=40, s_max=0.5)\n"
            "print(c.cached, 'sympy' in sys.modules, s.status)\n")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=env, cwd=ROOT, check=True).stdout.split() for _ in range(2)]
    assert runs[0] == ["False", "True", "finished"]
    assert runs[1] == ["True", "False", "finished"]


def test_cli_no_cache_and_clear(small_arm, tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    runner = CliRunner()
    out = tmp_path / "o.h5"
    assert runner.invoke(app, ["solve", str(small_arm), "-o", str(out), "-q",
                               "--no-cache"]).exit_code == 0
    assert not any(cache_dir().glob("*/*.json"))
    assert runner.invoke(app, ["solve", str(small_arm), "-o", str(out), "-q"]).exit_code == 0
    assert len(list(cache_dir().glob("*/*.json"))) == 2
    info = runner.invoke(app, ["cache", "info"])
    assert "1 compiled problems, 1 problem files" in info.stdout
    cleared = runner.invoke(app, ["cache", "clear"])
    assert cleared.exit_code == 0 and "removed 2 entries" in cleared.stdout
    assert not any(cache_dir().glob("*/*.json"))
