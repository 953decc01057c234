"""The compile cache: bit-identical results, no sympy on a hit, invalidation (issue 4)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from motionsketch_cli import solve
from motionsketch_cli.cli.app import app
from motionsketch_cli.io import cache
from motionsketch_cli.io.cache import load_problem_cached, native_libraries
from motionsketch_cli.spec.settings import CACHE_ENV, cache_dir

from .conftest import ROOT, SMALL_ARM


@pytest.mark.slow
def test_a_hit_gives_bit_identical_results(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    path = tmp_path / "arm.yaml"
    path.write_text(SMALL_ARM)
    p1, c1 = load_problem_cached(path)
    p2, c2 = load_problem_cached(path)
    assert not c1.cached and c2.cached
    assert p1.system is not None and p2.system is None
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
    assert problem.system is not None and second.cached and problem.k == 30
    # a new sketch: the problem's own (numpy code of its own), the model's code reused
    path.write_text(SMALL_ARM.replace("th2: -pi/4 + pi/2*t", "th2: -pi/4 + pi/2*t**2"))
    bent, again = load_problem_cached(path)
    assert again.cached and again.source == first.source
    t = np.linspace(0, 1, 7)
    assert not np.array_equal(bent.sketch(t), problem.sketch(t))  # new sketch
    # a changed expression: compiled afresh, and the geometry really differs (the same
    # constraint, its covector doubled)
    path.write_text(SMALL_ARM.replace("cos(th1) + cos(th2) - x", "2*(cos(th1) + cos(th2) - x)"))
    _, third = load_problem_cached(path)
    assert not third.cached and third.source != first.source
    x = np.array([[0.3, 0.2, 1.0, -0.5]])
    np.testing.assert_allclose(third.F(x)[..., 0], 2 * first.F(x)[..., 0], rtol=1e-15)


@pytest.mark.slow
def test_a_cached_solve_does_not_import_sympy(tmp_path):
    env = {**os.environ, CACHE_ENV: str(tmp_path / "cache")}
    code = ("import sys\n"
            "from motionsketch_cli.io.cache import load_problem_cached\n"
            "from motionsketch_cli import solve\n"
            f"p, c = load_problem_cached({str(ROOT / 'problems' / 'two_link_vertical.yaml')!r})\n"
            "s = solve(p, compiled=c, points=40, s_max=0.5)\n"
            "print(c.cached, 'sympy' in sys.modules, s.status)\n")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=env, cwd=ROOT, check=True).stdout.split() for _ in range(2)]
    assert runs[0] == ["False", "True", "finished"]
    assert runs[1] == ["True", "False", "finished"]


@pytest.mark.slow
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
    libraries = len(native_libraries())  # built here unless this process loaded them before
    cleared = runner.invoke(app, ["cache", "clear"])
    assert cleared.exit_code == 0 and f"removed {2 + libraries} entries" in cleared.stdout
    assert not any(cache_dir().glob("*/*.json")) and not native_libraries()


# ---- a cache that trusts nothing (issue 8) ------------------------------------------------


def _entries(kind: str):
    return sorted((cache_dir() / kind).glob("*.json"))


def _rewrite(path, body_change=None, text_change=None, fix_checksum=False):
    import hashlib
    import json

    entry = json.loads(path.read_text())
    if body_change:
        body_change(entry["body"])
    if fix_checksum:  # a well-formed entry that lies: only the content checks can catch it
        entry["checksum"] = hashlib.sha256(
            json.dumps(entry["body"], sort_keys=True).encode()).hexdigest()
    text = json.dumps(entry)
    path.write_text(text_change(text) if text_change else text)


DAMAGE = {
    "a digit of k edited": ("problems", dict(text_change=lambda t: t.replace(
        '"k": 300.0', '"k": 30.0'))),
    "truncated": ("problems", dict(text_change=lambda t: t[: len(t) // 2])),
    "not an entry": ("problems", dict(text_change=lambda t: "[1, 2, 3]")),
    "a key missing": ("problems", dict(body_change=lambda b: b["problem"].pop("goal"),
                                       fix_checksum=True)),
    "a start of the wrong length": ("problems", dict(
        body_change=lambda b: b["problem"].update(start=[0.0]), fix_checksum=True)),
    "garbled source": ("code", dict(text_change=lambda t: t.replace("numpy.", "nump.", 1))),
    "source that does not run": ("code", dict(
        body_change=lambda b: b.update(source=b["source"].replace("numpy.", "nump.")),
        fix_checksum=True)),
    "facts missing": ("code", dict(body_change=lambda b: b.pop("facts"), fix_checksum=True)),
    "binary junk": ("code", dict(text_change=lambda t: "\x00\xff" * 10)),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_a_damaged_entry_is_discarded_with_a_note_and_recompiled(case, tmp_path, monkeypatch):
    from motionsketch_cli.errors import CacheWarning

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    path = tmp_path / "arm.yaml"
    path.write_text(SMALL_ARM)
    cold_problem, cold = load_problem_cached(path, use_cache=False)
    load_problem_cached(path)  # fill the cache
    kind, change = DAMAGE[case]
    (entry,) = _entries(kind)
    _rewrite(entry, **change)
    monkeypatch.setattr(cache, "_LOADED", {})  # as a new process: nothing loaded yet
    with pytest.warns(CacheWarning, match="discarded, compiling afresh"):
        problem, compiled = load_problem_cached(path)
    assert not compiled.cached or kind == "problems"  # the code entry may still serve
    assert problem.k == cold_problem.k == 300
    np.testing.assert_array_equal(problem.goal, cold_problem.goal)
    x = np.array([[0.3, 0.2, 1.0, -0.5], [0.1, 0.9, 0.4, 2.0]])
    np.testing.assert_array_equal(compiled.G(x, 300.0), cold.G(x, 300.0))
    s1, s2 = solve(problem, model=compiled), solve(cold_problem, model=cold)
    np.testing.assert_array_equal(s1.flow.v, s2.flow.v)
    # and the mended entry serves the next run again, silently
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again_problem, again = load_problem_cached(path)
    assert again.cached and again_problem.system is None


def test_identical_files_keep_their_own_default_names(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    text = SMALL_ARM.replace("name: small_arm\n", "")
    for stem in ("alpha", "beta"):
        (tmp_path / f"{stem}.yaml").write_text(text)
    names = [load_problem_cached(tmp_path / f"{stem}.yaml")[0].name for stem in ("alpha", "beta")]
    again = [load_problem_cached(tmp_path / f"{stem}.yaml")[0] for stem in ("alpha", "beta")]
    assert names == ["alpha", "beta"] == [p.name for p in again]
    assert not any(p.system is not None for p in again)  # both were restored from the cache
    assert len(_entries("problems")) == 2 and len(_entries("code")) == 1  # one code, shared


def test_entries_of_other_code_are_never_loaded(tmp_path, monkeypatch):
    from motionsketch_cli.io import cache

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    path = tmp_path / "arm.yaml"
    path.write_text(SMALL_ARM)
    load_problem_cached(path)
    assert load_problem_cached(path)[1].cached
    monkeypatch.setattr(cache, "code_hash", lambda: "another commit")
    problem, compiled = load_problem_cached(path)
    assert problem.system is not None and not compiled.cached
    assert len(_entries("code")) == 2


def test_the_code_hash_covers_the_package_sources():
    from pathlib import Path

    from motionsketch_cli.io import cache

    package = Path(cache.__file__).resolve().parent.parent
    sources = {p.relative_to(package).as_posix() for p in cache.package_sources()}
    assert sources >= {"backends/symbolic/codegen.py", "backends/symbolic/geometry.py",
                       "io/cache.py", "spec/problem.py", "native/c/metric.c"}
    assert len(cache.code_hash()) == 64
