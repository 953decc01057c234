"""A problem file is untrusted input: regression tests for the hardening guarantees.

What this file guards (the issue "problem files are untrusted input"):

* bad input gets ONE line on stderr naming the file (``FILE:LINE: `field`: message``
  where a field is involved), exit code 2 and never a traceback;
* no input runs code (expressions are parsed, never evaluated by Python or sympify);
* state names that look like the code generator's internals change nothing;
* the compile cache never mixes up two files with the same content;
* no output file is destroyed: devices, folders, the problem file itself are refused,
  names cannot leave ``results/``, results get the umask's mode;
* every input costs bounded time and memory (YAML alias bombs, deep nesting, huge
  constants and powers, huge grids, huge files);
* every failing or interrupted solve (SIGINT, SIGTERM, a full disk) leaves no temporary
  file, no partial result, and a previous result byte-identical.

Solves that must run use ``--method steady`` and 60 points; signals, disk-full and
start-up tests run ``python -m motionsketch_cli`` in a subprocess.
"""

from __future__ import annotations

import errno
import functools
import json
import math
import os
import re
import resource
import shutil
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from motionsketch_cli.cli.app import run
from motionsketch_cli.errors import ProblemFileError

from .conftest import PROBLEMS
from .helpers import assert_one_line, cli

UNICYCLE = (PROBLEMS / "unicycle_parallel_park.yaml").read_text()
FAST = ("-q", "--method", "steady", "--points", "60")
PY = sys.executable


# ------------------------------------------------------------------ helpers


def edit(text: str, old: str, new: str) -> str:
    """``text`` with ``old`` replaced by ``new``; ``old`` must occur (the edit is real)."""
    assert old in text, f"{old!r} not in the problem text"
    return text.replace(old, new)


def line_of(text: str, needle: str) -> int:
    """1-based number of the first line of ``text`` containing ``needle``."""
    for i, line in enumerate(text.splitlines(), 1):
        if needle in line:
            return i
    raise AssertionError(f"{needle!r} not in the text")


def write(folder: Path, text: str | bytes, name: str = "p.yaml") -> Path:
    path = folder / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def assert_located(err: str, file: str, line: int, field: str) -> None:
    """The line starts with ``FILE:LINE: `field`: ``."""
    prefix = f"{file}:{line}: `{field}`: "
    assert err.startswith(prefix), f"expected {prefix!r}, got {err!r}"


def leftovers(folder: Path) -> list[str]:
    """Temporary files a write may leave: ``.NAME.h5.XXXX.tmp`` and probes."""
    return sorted(p.name for p in folder.iterdir()
                  if p.name.endswith(".tmp") or p.name.startswith(".msketch-probe-"))


def assert_no_result(folder: Path) -> None:
    """Nothing was written: ``results/`` is absent or empty (it may be made and probed before
    the options are checked), and no temporary file is left in ``folder``."""
    results = folder / "results"
    assert not results.exists() or sorted(p.name for p in results.iterdir()) == []
    assert leftovers(folder) == []


def subprocess_env(tmp_path: Path) -> dict[str, str]:
    env = {**os.environ, "MSKETCH_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("MSKETCH_DEBUG", None)
    return env


def msketch(tmp_path: Path, *argv: object, **kwargs) -> subprocess.CompletedProcess:
    """Run ``python -m motionsketch_cli ARGV`` in ``tmp_path`` (text output)."""
    return subprocess.run([PY, "-m", "motionsketch_cli", *map(str, argv)], cwd=tmp_path,
                          env=subprocess_env(tmp_path), capture_output=True, text=True,
                          timeout=120, **kwargs)


@pytest.fixture(scope="module", autouse=True)
def _warm():
    """Import sympy and the package's loaders once, so that time limits measure refusals."""
    import sympy  # noqa: F401

    import motionsketch_cli.io.cache  # noqa: F401
    import motionsketch_cli.io.store  # noqa: F401
    import motionsketch_cli.pipeline  # noqa: F401
    import motionsketch_cli.spec.problem  # noqa: F401


# ------------------------------------------------------- 1. no code execution

HOSTILE = [
    "sin('open(\"PWNED\", \"w\")')",
    "eval('open(\"PWNED\",\"w\")')",
    "exec('open(\"PWNED\",\"w\")')",
    "sympify('open(\"PWNED\",\"w\")')",
    "__import__('os').system('touch PWNED')",
    "(x for x in [1]).gi_frame.f_globals['__builtins__']['open']('PWNED','w')",
    "(lambda: 1)()",
    "x.real",
    "x.__class__",
    "open",
    "[x][0]",
    "x if x else 1",
    "Symbol('PWNED')",
    "S('1')",
    '"abc"',
    "x; import os",
    "lambda x: x",
    "x==1",
    "x[0]",
    "{x}",
    'f"{x}"',
    "x@x",
]


@pytest.mark.parametrize("command", ["check", "solve"])
@pytest.mark.parametrize("expression", HOSTILE)
def test_a_field_expression_never_runs_code(capsys, cwd, tmp_path, command, expression):
    text = f"state: [x]\nvector_fields: {{v: [{json.dumps(expression)}]}}\nstart: [0]\ngoal: [1]\n"
    write(cwd, text)
    code, out, err = cli(capsys, command, "p.yaml")
    assert code == 2
    line = assert_one_line(out, err)
    assert_located(line, "p.yaml", 2, "vector_fields.v[0]")
    for folder in (Path.cwd(), cwd, tmp_path):
        assert not (folder / "PWNED").exists()
    assert_no_result(cwd)


# --------------------------------------------- 2. state names like internals


def rename_states(text: str, mapping: dict[str, str]) -> str:
    """Whole-word substitution of state names (all at once, so x -> x1, x1 untouched)."""
    pattern = re.compile(r"\b(" + "|".join(map(re.escape, mapping)) + r")\b")
    return pattern.sub(lambda m: mapping[m.group(1)], text)


RESULT_KEYS = ("errors/final_state_error", "errors_corrected/final_state_error", "path",
               "controls/u")


def _solve_read(capsys, folder: Path, text: str, stem: str) -> dict[str, np.ndarray]:
    problem, out = write(folder, text, f"{stem}.yaml"), folder / f"{stem}.h5"
    code, _, err = cli(capsys, "solve", problem, "-o", out, "-q", "--method", "steady",
                       "--no-cache")
    assert code == 0, err
    with h5py.File(out) as f:
        return {key: f[key][()] for key in RESULT_KEYS} | {"state": list(f.attrs["state"])}


@pytest.fixture(scope="module")
def original_unicycle(tmp_path_factory) -> dict[str, np.ndarray]:
    folder = tmp_path_factory.mktemp("original")
    out = folder / "orig.h5"
    problem = write(folder, UNICYCLE, "orig.yaml")
    assert run(["solve", str(problem), "-o", str(out), "-q", "--method", "steady",
                "--no-cache"]) == 0
    with h5py.File(out) as f:
        return {key: f[key][()] for key in RESULT_KEYS}


@pytest.mark.parametrize("names", [("x1", "x2", "x0"), ("x2", "x0", "x1")])
def test_states_named_like_generated_code_give_the_same_numbers(capsys, tmp_path, names,
                                                                 original_unicycle):
    mapping = dict(zip(("x", "y", "theta"), names, strict=True))
    text = rename_states(UNICYCLE, mapping)
    assert f"state: [{', '.join(names)}]" in text
    got = _solve_read(capsys, tmp_path, text, "renamed")
    assert got["state"] == list(names)
    want = original_unicycle
    # about 5.0e-3 (4.99e-3 on Chebyshev nodes, 5.08e-3 with differences on 250 points)
    assert 4.9e-3 < want["errors/final_state_error"] < 5.15e-3
    for key in RESULT_KEYS:
        scale = np.abs(want[key]).max()
        np.testing.assert_allclose(got[key], want[key], rtol=1e-12, atol=1e-12 * scale,
                                   err_msg=key)


def test_a_state_name_not_in_nfkc_is_refused(capsys, cwd):
    text = edit(UNICYCLE, "state: [x, y, theta]", "state: [\ufb01, fi]")
    write(cwd, text)
    code, out, err = cli(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    line = assert_one_line(out, err, "NFKC")
    assert_located(line, "p.yaml", line_of(text, "state:"), "state[0]")


# ------------------------------------------------------------- 3. cache identity


def test_identical_files_without_name_get_their_own_results(capsys, cwd):
    text = re.sub(r"(?m)^name:.*\n", "", UNICYCLE)
    assert "name:" not in text
    for stem in ("alpha", "beta"):
        write(cwd, text, f"{stem}.yaml")
    for stem in ("alpha", "beta"):
        code, _, err = cli(capsys, "solve", f"{stem}.yaml", *FAST)  # cache on
        assert code == 0, err
    for stem in ("alpha", "beta"):
        with h5py.File(cwd / "results" / f"{stem}.h5") as f:
            assert f.attrs["name"] == stem
    assert sorted(p.name for p in (cwd / "results").iterdir()) == ["alpha.h5", "beta.h5"]


# ---------------------------------------------------------------- 4. output paths


@pytest.mark.parametrize("name, outside", [("../escape", "escape"),
                                           ("/tmp/abs_xyz", "/tmp/abs_xyz")])
def test_a_name_cannot_leave_results(capsys, cwd, name, outside):
    candidates = [Path(outside), Path(outside + ".h5"), cwd.parent / f"{outside}.h5",
                  cwd / f"{outside}.h5"]
    if any(p.exists() for p in candidates):
        pytest.skip(f"{outside} exists already")
    text = edit(UNICYCLE, "name: unicycle_parallel_park", f"name: {name}")
    write(cwd, text)
    code, out, err = cli(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    line = assert_one_line(out, err)
    assert_located(line, "p.yaml", line_of(text, "name:"), "name")
    assert not any(p.exists() for p in candidates)
    assert sorted(p.name for p in cwd.iterdir()) == ["p.yaml"]


def test_output_onto_a_device_is_refused(capsys, cwd):
    write(cwd, UNICYCLE)
    code, out, err = cli(capsys, "solve", "p.yaml", "-o", "/dev/null", *FAST)
    assert code == 2
    assert_one_line(out, err, "/dev/null", "not a regular file")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.parametrize("how", ["same", "relative", "symlink"])
def test_output_onto_the_problem_file_is_refused(capsys, cwd, how):
    problem = write(cwd, UNICYCLE)
    before = problem.read_bytes()
    target = {"same": "p.yaml", "relative": "../cwd/p.yaml", "symlink": "link.h5"}[how]
    if how == "symlink":
        os.symlink("p.yaml", cwd / "link.h5")
    code, out, err = cli(capsys, "solve", "p.yaml", "-o", target, *FAST)
    assert code == 2
    assert_one_line(out, err, "is the problem file", "never overwritten")
    assert problem.read_bytes() == before
    if how == "symlink":
        assert (cwd / "link.h5").is_symlink()
    assert leftovers(cwd) == []


def test_output_onto_a_folder_is_refused(capsys, cwd):
    write(cwd, UNICYCLE)
    (cwd / "out.h5").mkdir()
    code, out, err = cli(capsys, "solve", "p.yaml", "-o", "out.h5", *FAST)
    assert code == 2
    assert_one_line(out, err, "out.h5", "is a folder")
    assert (cwd / "out.h5").is_dir() and list((cwd / "out.h5").iterdir()) == []


def test_output_onto_a_named_pipe_is_refused(capsys, cwd):
    write(cwd, UNICYCLE)
    os.mkfifo(cwd / "pipe.h5")
    code, out, err = cli(capsys, "solve", "p.yaml", "-o", "pipe.h5", *FAST)
    assert code == 2
    assert_one_line(out, err, "pipe.h5", "not a regular file")
    assert stat.S_ISFIFO(os.stat(cwd / "pipe.h5").st_mode)


@pytest.mark.slow
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600)])
def test_the_result_mode_follows_the_umask(tmp_path, umask, mode):
    write(tmp_path, UNICYCLE)
    done = msketch(tmp_path, "solve", "p.yaml", "-o", "out.h5", *FAST,
                   preexec_fn=lambda: os.umask(umask))
    assert done.returncode == 0, done.stderr
    assert stat.S_IMODE(os.stat(tmp_path / "out.h5").st_mode) == mode
    assert leftovers(tmp_path) == []


# ------------------------------------------------------------ 5. resource limits


def timed(capsys, *argv: object) -> tuple[int, str, str, float]:
    start = time.perf_counter()
    code, out, err = cli(capsys, *argv)
    return code, out, err, time.perf_counter() - start


def test_a_billion_laughs_alias_bomb_is_refused_quickly(capsys, cwd):
    bomb = "a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10))
    write(cwd, UNICYCLE + bomb)
    code, out, err, wall = timed(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    assert_one_line(out, err, "p.yaml:", "alias")
    assert wall < 2


def test_deeply_nested_yaml_is_refused_quickly(capsys, cwd):
    text = edit(UNICYCLE, "start: {x: 0, y: 0, theta: 0}",
                "start: " + "[" * 10_000 + "]" * 10_000)
    write(cwd, text)
    code, out, err, wall = timed(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    assert_one_line(out, err, "p.yaml:", "nested")
    assert "RecursionError" not in err and "recursion" not in err.lower()
    assert wall < 2


def test_a_recursive_alias_is_refused(capsys, cwd):
    write(cwd, UNICYCLE + "a: &a [*a]\n")
    code, out, err, wall = timed(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    assert_one_line(out, err, "p.yaml:", "alias")
    assert wall < 2


def test_the_alias_walks_run_where_an_anchor_is_set_and_only_there(monkeypatch):
    # without an anchor no alias can be: the document's expanded size is its size, unwalked;
    # one anchor anywhere (here an alias in the sketch of a bomb's first level) walks it
    from motionsketch_cli.spec import yaml as reader

    walked = []
    real = reader._expanded_size
    monkeypatch.setattr(reader, "_expanded_size",
                        lambda node, source: walked.append(source) or real(node, source))
    reader.read_yaml(UNICYCLE, "plain.yaml")
    assert walked == []
    bomb = "a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 6))
    with pytest.raises(ProblemFileError, match="alias"):
        reader.read_yaml(UNICYCLE + bomb, "bomb.yaml")
    assert walked == ["bomb.yaml"]
    reader.read_yaml(UNICYCLE + "a: &a [1, 2]\nb: *a\n", "small.yaml")  # within the limit
    assert walked == ["bomb.yaml", "small.yaml"]


HUGE = ["9**9**9**9", "2**2**2**2**2", "exp(exp(exp(10)))", "10**-400", "x**1000"]


@pytest.mark.parametrize("where", ["field", "start"])
@pytest.mark.parametrize("expression", HUGE)
def test_huge_constants_and_powers_are_refused_quickly(capsys, cwd, expression, where):
    if where == "field":
        text = edit(UNICYCLE, "w: [0, 0, 1]", f"w: [0, 0, '{expression}']")
        line, field = line_of(text, "w: [0, 0,"), "vector_fields.w[2]"
    else:
        text = edit(UNICYCLE, "start: {x: 0,", f"start: {{x: '{expression}',")
        line, field = line_of(text, "start:"), "start.x"
    write(cwd, text)
    code, out, err, wall = timed(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    assert_located(assert_one_line(out, err), "p.yaml", line, field)
    assert wall < 2


@pytest.mark.parametrize("key, value", [("points", 1_000_000_000), ("snapshots", 1_000_000_000),
                                        ("points", 3_000_000)])
def test_huge_solver_sizes_are_refused_before_any_solve(capsys, cwd, monkeypatch, key, value):
    import motionsketch_cli.pipeline as pipeline

    def no_solve(*args, **kwargs):
        raise AssertionError("a solve was started")

    monkeypatch.setattr(pipeline, "solve", no_solve)
    old = {"points": "points: 250", "snapshots": "snapshots: 41"}[key]
    text = edit(UNICYCLE, old, f"{key}: {value}")
    write(cwd, text)
    code, out, err, wall = timed(capsys, "solve", "p.yaml", "-q")
    assert code == 2
    assert_located(assert_one_line(out, err), "p.yaml", line_of(text, f"{key}: {value}"),
                   f"solver.{key}")
    assert wall < 2
    assert_no_result(cwd)


def test_a_solve_over_the_memory_limit_is_refused(capsys, cwd):
    write(cwd, UNICYCLE)
    code, out, err, wall = timed(capsys, "solve", "p.yaml", "-q", "--method", "steady",
                                 "--points", 500_000, "--max-memory", 0.5)
    assert code == 2
    line = assert_one_line(out, err, "`--points`", "GiB")
    assert re.search(r"about [0-9.]+ GiB", line), line
    assert wall < 5
    assert_no_result(cwd)


def test_a_problem_file_over_128_kib_is_refused(capsys, cwd):
    write(cwd, UNICYCLE + "# " + "x" * (130 * 1024) + "\n")
    code, out, err, wall = timed(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    assert_one_line(out, err, "p.yaml", "128 KiB")
    assert wall < 2


def test_deeply_nested_parentheses_are_refused(capsys, cwd):
    deep = "(" * 2000 + "1" + ")" * 2000
    text = edit(UNICYCLE, "w: [0, 0, 1]", f"w: [0, 0, '{deep}']")
    write(cwd, text)
    code, out, err, wall = timed(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    assert_located(assert_one_line(out, err, "nested"), "p.yaml", line_of(text, "w: [0, 0,"),
                   "vector_fields.w[2]")
    assert "RecursionError" not in err
    assert wall < 2


@pytest.mark.slow
def test_a_compile_over_its_time_budget_is_refused(tmp_path):
    # a 33-character field whose symbolic compile takes minutes
    slow = "(1+x)**32*(1+theta)**32*(1+y)**32"
    write(tmp_path, edit(UNICYCLE, "w: [0, 0, 1]", f"w: [0, 0, '{slow}']"))
    start = time.perf_counter()
    done = msketch(tmp_path, "solve", "p.yaml", *FAST, "--compile-timeout", "1")
    wall = time.perf_counter() - start
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stdout, done.stderr, "p.yaml", "compiling took longer than 1 s",
                    "--compile-timeout")
    assert wall < 15
    assert_no_result(tmp_path)


#: How long a reader may take before the helper opens the FIFO's write end for it: far longer
#: than any start-up, so that a command that does not wait in open() is done before, and one
#: that waits is released (and caught) rather than hanging the suite.
UNBLOCK_S = 20.0


def _unblock_after(path: Path, seconds: float, done: threading.Event,
                   unblocked: threading.Event) -> None:
    """After ``seconds``, open the write end of the FIFO ``path`` (only possible while a reader
    waits in open()), so that a reader blocked there goes on and sees an empty file; set
    ``unblocked`` when it did."""
    deadline = time.monotonic() + seconds
    while not done.wait(0.02):
        if time.monotonic() < deadline:
            continue
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
            unblocked.set()
            return
        except OSError as exc:
            if exc.errno != errno.ENXIO:  # ENXIO: nobody is reading
                raise


@pytest.mark.parametrize("command", ["solve", "check"])
def test_a_named_pipe_as_problem_file_is_refused_at_once(capsys, cwd, command):
    os.mkfifo(cwd / "p.yaml")
    done, unblocked = threading.Event(), threading.Event()
    helper = threading.Thread(target=_unblock_after,
                              args=(cwd / "p.yaml", UNBLOCK_S, done, unblocked), daemon=True)
    helper.start()
    try:
        code, out, err, wall = timed(capsys, command, "p.yaml")
    finally:
        done.set()
        helper.join()
    assert code == 2
    assert_one_line(out, err, "p.yaml", "not a regular file")
    assert not unblocked.is_set(), f"waited {wall:.1f} s in open() for a writer"


def test_a_named_pipe_as_result_file_is_refused_at_once(tmp_path):
    # h5py keeps the GIL while it opens, so this runs in a subprocess
    fifo = tmp_path / "r.h5"
    os.mkfifo(fifo)
    process = subprocess.Popen([PY, "-m", "motionsketch_cli", "report", "r.h5"], cwd=tmp_path,
                               env=subprocess_env(tmp_path), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    done, unblocked = threading.Event(), threading.Event()
    helper = threading.Thread(target=_unblock_after, args=(fifo, UNBLOCK_S, done, unblocked),
                              daemon=True)
    helper.start()
    start = time.perf_counter()
    try:
        out, err = process.communicate(timeout=60)
    finally:
        done.set()
        helper.join()
        if process.poll() is None:
            process.kill()
            process.wait()
    wall = time.perf_counter() - start
    assert process.returncode == 2
    assert_one_line(out, err, "r.h5")
    assert not unblocked.is_set(), f"waited {wall:.1f} s in open() for a writer"


# ------------------------------------------------------------- 6. clean failures

UNDEFINED = {
    "1/(x-x) in a field": ("w: [0, 0, 1]", "w: [0, 0, 1/(x-x)]", "vector_fields.w[2]"),
    "1/0 in start": ("start: {x: 0,", "start: {x: 1/0,", "start.x"),
    "log(0) in start": ("start: {x: 0,", "start: {x: log(0),", "start.x"),
    "sqrt(-1) in a field": ("w: [0, 0, 1]", "w: [0, 0, sqrt(-1)]", "vector_fields.w[2]"),
    "hidden zero in a field": ("w: [0, 0, 1]", "w: [0, 0, 1/(sin(x)**2+cos(x)**2-1)]",
                               "vector_fields.w[2]"),
}


@pytest.mark.parametrize("case", UNDEFINED)
def test_undefined_expressions_fail_cleanly(capsys, cwd, case):
    old, new, field = UNDEFINED[case]
    text = edit(UNICYCLE, old, new)
    write(cwd, text)
    code, out, err = cli(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    assert_located(assert_one_line(out, err), "p.yaml", line_of(text, new), field)
    assert_no_result(cwd)


def test_k_out_of_range_is_refused(capsys, cwd):
    text = edit(UNICYCLE, "k: 1000", "k: 1.0e+300")
    write(cwd, text)
    code, out, err = cli(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    line = assert_one_line(out, err, "1e+300")
    assert_located(line, "p.yaml", line_of(text, "k: 1.0e+300"), "metric.k")


@pytest.mark.parametrize("spelling", ["1e3", "1.0e+3"])
def test_k_in_exponent_notation_is_accepted(capsys, cwd, spelling):
    write(cwd, edit(UNICYCLE, "k: 1000", f"k: {spelling}"))
    code, _, err = cli(capsys, "solve", "p.yaml", "-o", "k.h5", *FAST)
    assert code == 0, err
    with h5py.File(cwd / "k.h5") as f:
        assert f["solver/k"][()] == 1000.0


@pytest.mark.parametrize("options, needle", [
    (("--k", "inf"), "`--k`"), (("--k", "nan"), "`--k`"), (("--s-max", "inf"), "`--s-max`"),
    (("--points", "3"), "`--points`"), (("--points", "abc"), "--points"),
    (("--no-such-option",), "--no-such-option"),
])
def test_bad_options_are_one_line_without_a_usage_box(capsys, cwd, options, needle):
    write(cwd, UNICYCLE)
    code, out, err = cli(capsys, "solve", "p.yaml", "-q", "--method", "steady", *options)
    assert code == 2
    assert_one_line(out, err, needle)
    assert "╭" not in out + err and "Usage:" not in out + err
    assert out == ""
    assert_no_result(cwd)


def _replace(key, value):
    def damage(f: h5py.File) -> None:
        del f[key]
        f[key] = value
    return damage


def _attr(key, value):
    def damage(f: h5py.File) -> None:
        f.attrs[key] = value
    return damage


DAMAGE = {
    "final_state_error is text": _replace("errors/final_state_error", "abc"),
    "final_state_error is an array": _replace("errors/final_state_error", np.zeros(3)),
    "path is 1-D": _replace("path", np.zeros(60)),
    "controls of another length": _replace("controls/u", np.zeros((3, 2))),
    "flow/v is 2-D": _replace("flow/v", np.zeros((2, 3))),
    "t missing": lambda f: f.__delitem__("t"),
    "attr state is an int": _attr("state", 5),
    "attr status is an array": _attr("status", np.arange(3)),
}

#: The `solver` group is read without checking the kind of its scalars (see the bug list).
SOLVER_DAMAGE = {
    "solver/k is text": _replace("solver/k", "abc"),
    "solver/s_max is text": _replace("solver/s_max", "abc"),
    "solver/wall_time_s is text": _replace("solver/wall_time_s", "abc"),
    "solver/points is text": _replace("solver/points", "many"),
}


def _damaged_copy(good: Path, folder: Path, damage) -> Path:
    bad = folder / "bad.h5"
    shutil.copy(good, bad)
    with h5py.File(bad, "a") as f:
        damage(f)
    return bad


def _assert_not_a_result(capsys, bad: Path, *flags: str) -> None:
    code, out, err = cli(capsys, "report", bad, *flags)
    assert code == 2, (code, err)
    assert_one_line(out, err, str(bad), "not a motionsketch result")
    assert out == ""


@pytest.mark.parametrize("flags", [(), ("--json",)])
@pytest.mark.parametrize("case", DAMAGE)
def test_report_refuses_a_damaged_result(capsys, tmp_path, good_result, case, flags):
    _assert_not_a_result(capsys, _damaged_copy(good_result, tmp_path, DAMAGE[case]), *flags)


@pytest.mark.parametrize("case", SOLVER_DAMAGE)
def test_report_refuses_a_result_with_damaged_solver_scalars(capsys, tmp_path, good_result,
                                                             case):
    _assert_not_a_result(capsys, _damaged_copy(good_result, tmp_path, SOLVER_DAMAGE[case]))


def test_report_refuses_a_folder_and_a_non_hdf5_file(capsys, tmp_path):
    code, out, err = cli(capsys, "report", tmp_path)
    assert code == 2
    assert_one_line(out, err, str(tmp_path), "folder")
    yaml_file = write(tmp_path, UNICYCLE)
    code, out, err = cli(capsys, "report", yaml_file)
    assert code == 2
    assert_one_line(out, err, str(yaml_file), "HDF5")


@pytest.mark.slow
def test_a_problem_path_that_is_not_utf8_solves(tmp_path):
    name = b"bad\xff.yaml"
    with open(os.path.join(os.fsencode(tmp_path), name), "wb") as f:
        f.write(re.sub(r"(?m)^name:.*\n", "", UNICYCLE).encode())
    done = subprocess.run(
        [os.fsencode(PY), b"-m", b"motionsketch_cli", b"solve", name,
         *(a.encode() for a in FAST)],
        cwd=tmp_path, env=subprocess_env(tmp_path), capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert b"Traceback" not in done.stderr + done.stdout
    written = os.listdir(os.fsencode(tmp_path / "results"))
    assert len(written) == 1
    stem = written[0].decode("utf-8")  # a valid UTF-8 name ...
    assert stem.isprintable() and stem.endswith(".h5") and stem.startswith("bad")
    with h5py.File(tmp_path / "results" / stem) as f:
        assert str(f.attrs["name"]).isprintable()
        assert f.attrs["name"] == stem[:-3]


def test_a_problem_file_that_is_not_utf8_inside_is_refused(capsys, cwd):
    write(cwd, edit(UNICYCLE, "Unicycle parallel", "Unicycle \xff parallel").encode("latin-1"))
    code, out, err = cli(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    assert_one_line(out, err, "p.yaml:", "UTF-8")


@pytest.mark.parametrize("char", ["\x00", "\x07", "\x1b"], ids=["NUL", "BEL", "ESC"])
@pytest.mark.parametrize("command", ["solve", "check"])
def test_control_characters_in_the_problem_file_are_refused(capsys, cwd, char, command):
    write(cwd, edit(UNICYCLE, "Unicycle parallel", f"Unicycle {char} parallel"))
    code, out, err = cli(capsys, command, "p.yaml")
    assert_one_line(out, err, "p.yaml")
    assert "internal error" not in err
    assert code == 2


HUGE_BUT_FINITE = {
    "goal x = 1e300": ("goal: {x: 0,", "goal: {x: 1e300,"),
    "sketch 1e200*sin(pi*t)": ("theta: 0.5*sin(pi*t)", "theta: 1e200*sin(pi*t)"),
    "perturb 1e300": ("theta: 0.5*sin(pi*t)", "theta: 0.5*sin(pi*t)\n  perturb: 1e300"),
}


@pytest.mark.parametrize("case", HUGE_BUT_FINITE)
def test_huge_but_finite_coordinates_fail_cleanly(capsys, cwd, case):
    old, new = HUGE_BUT_FINITE[case]
    write(cwd, edit(UNICYCLE, old, new))
    code, out, err = cli(capsys, "solve", "p.yaml", *FAST)
    assert_one_line(out, err, "p.yaml")
    assert "internal error" not in err
    assert code in (1, 2)  # refused as input (2), or a solve that did not deliver (1)
    if code == 2:
        assert_no_result(cwd)


YAML_TYPES = {
    "date": "start: [2001-12-14, 0, 0]",
    "binary": "start: [!!binary aGVsbG8=, 0, 0]",
    "set": "start: !!set {a, b, c}",
    "python/object/apply": "start: !!python/object/apply:os.system ['touch PWNED']",
    "python/object": "start: !!python/object:builtins.object {}",
    "python/name": "start: [!!python/name:os.system , 0, 0]",
}


@pytest.mark.parametrize("case", YAML_TYPES)
def test_yaml_types_beyond_plain_data_are_refused(capsys, cwd, case):
    text = edit(UNICYCLE, "start: {x: 0, y: 0, theta: 0}", YAML_TYPES[case])
    write(cwd, text)
    code, out, err = cli(capsys, "solve", "p.yaml", *FAST)
    assert code == 2
    line = assert_one_line(out, err)
    assert line.startswith(f"p.yaml:{line_of(text, 'start:')}: "), line
    assert not (cwd / "PWNED").exists()
    assert_no_result(cwd)


# ---------------------------------------------------------------- 7. interruptions


def _interrupt_car(tmp_path: Path, signum: int, s_max: str | None,
                   delay: float) -> tuple[int | None, str]:
    """Start the car's flow, signal it after ``delay`` s; (exit code, or None if it was done
    before, and stderr)."""
    shutil.copy(PROBLEMS / "car_parking.yaml", tmp_path / "car.yaml")
    argv = [PY, "-m", "motionsketch_cli", "solve", "car.yaml", "-o", "out/car.h5", "-q"]
    if s_max:
        argv += ["--s-max", s_max]
    process = subprocess.Popen(argv, cwd=tmp_path, env=subprocess_env(tmp_path),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(delay)
        if process.poll() is not None:
            process.communicate()
            return None, ""
        process.send_signal(signum)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    return process.returncode, err


@pytest.mark.slow
@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_an_interrupted_flow_keeps_a_complete_result(capsys, tmp_path, signum, code):
    s_max, delay = None, 4.0
    for _ in range(3):
        got, err = _interrupt_car(tmp_path, signum, s_max, delay)
        if got is None:  # the flow finished within the delay: make it longer
            s_max = "3000"
        elif "nothing was written" in err:  # still starting up (a loaded machine): wait longer
            delay *= 2
        else:
            break
    else:
        pytest.fail(f"could not interrupt the car's flow while it ran: {got}, {err!r}")
    assert got == code, err
    assert "Traceback" not in err
    assert err.count("\n") == 1 and f"interrupted ({signal.Signals(signum).name})" in err
    assert "curves up to then are kept" in err
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["car.h5"]
    with h5py.File(out / "car.h5") as f:
        assert f.attrs["status"] == "interrupted"
    assert cli(capsys, "report", out / "car.h5")[0] == 0  # complete and readable


MSKETCH_SCRIPT = Path(PY).parent / "msketch"  # the console script of the venv
ENTRIES = {"python -m": [PY, "-m", "motionsketch_cli"], "msketch": [str(MSKETCH_SCRIPT)]}


@functools.cache
def interpreter_start_s() -> float:
    """How long this machine's Python takes to start and import the package's entry point
    (the best of three): before that no handler of ours can be in place, and a Ctrl-C then is
    Python's own to report."""
    best = math.inf
    for _ in range(3):
        begin = time.perf_counter()
        subprocess.run([PY, "-c", "import motionsketch_cli.__main__"], check=True,
                       capture_output=True)
        best = min(best, time.perf_counter() - begin)
    return best


@pytest.mark.parametrize("entry", ENTRIES)
@pytest.mark.parametrize("delay", [0.0, 0.1, 0.3, 0.7])
def test_ctrl_c_during_start_up_is_one_line(tmp_path, delay, entry):
    """A Ctrl-C at any moment of the command's own start-up (its imports, its loading):
    ``delay`` seconds after the interpreter is up, whatever the machine's speed."""
    if entry == "msketch" and not MSKETCH_SCRIPT.is_file():
        pytest.skip("no msketch console script beside the interpreter")
    shutil.copy(PROBLEMS / "car_parking.yaml", tmp_path / "car.yaml")
    started = interpreter_start_s()
    process = subprocess.Popen(
        [*ENTRIES[entry], "solve", "car.yaml", "-o", "out/car.h5", "-q"],
        cwd=tmp_path, env=subprocess_env(tmp_path), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        # the start measured at its best; under the suite's load it takes up to twice that
        time.sleep(2.5 * started + delay)
        ended_before = process.poll() is not None
        if not ended_before:
            process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert "Traceback" not in err and "Traceback" not in out
    assert err.count("\n") <= 1 and len(err.splitlines()) <= 1, err
    if (tmp_path / "out").exists():
        assert leftovers(tmp_path / "out") == []
    if ended_before:
        return
    # two outcomes once seen only at unlucky moments (a Ctrl-C wrapped by an import, one
    # leaving exec under `python -m`) have deterministic tests below
    assert process.returncode == 130, (process.returncode, err)
    # typer turns a Ctrl-C during argument parsing into a silent exit 130; else one line
    assert err == "" or "interrupted (SIGINT)" in err, err


def _interrupt_in_set_name(*args, **kwargs):
    """A Ctrl-C arriving while a class is created at import (scipy.spatial.distance's
    dataclass `MetricInfo`): CPython 3.11 wraps it in a RuntimeError from __set_name__."""
    class Descriptor:
        def __set_name__(self, owner, name):
            raise KeyboardInterrupt  # what the SIGINT handler raises at this moment

    class MetricInfo:  # noqa: F841
        types = Descriptor()


def _interrupt_in_extension_init(*args, **kwargs):
    """A Ctrl-C arriving while a pybind11 extension initialises (scipy.spatial's
    _distance_pybind): pybind11 re-raises it as ImportError("initialization failed")."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as exc:
        raise ImportError("initialization failed") from exc


@pytest.mark.parametrize("where", [
    pytest.param(_interrupt_in_set_name, id="__set_name__"),
    pytest.param(_interrupt_in_extension_init, id="extension init"),
])
def test_ctrl_c_wrapped_by_an_import_is_an_interruption(capsys, cwd, monkeypatch, where):
    import motionsketch_cli.io.cache as cache

    write(cwd, UNICYCLE)
    monkeypatch.setattr(cache, "load_problem_cached", where)
    code, out, err = cli(capsys, "solve", "p.yaml", *FAST)
    assert_one_line(out, err, "interrupted (SIGINT)")
    assert code == 130
    assert_no_result(cwd)


SWALLOW_A_CTRL_C = """\
import os, signal, sys
import motionsketch_cli.io.cache as cache

def swallow_a_ctrl_c():
    # a library that catches a Ctrl-C arriving while it runs, and drops it
    try:
        os.kill(os.getpid(), signal.SIGINT)  # the handler runs at the next bytecode
        for _ in range(10**6):
            pass
    except KeyboardInterrupt:
        pass
"""

SWALLOWED_INTERRUPT = SWALLOW_A_CTRL_C + """
real = cache.load_problem_cached

def load_problem_cached(*args, **kwargs):
    swallow_a_ctrl_c()
    return real(*args, **kwargs)

cache.load_problem_cached = load_problem_cached
from motionsketch_cli.__main__ import main
sys.exit(main(["solve", "p.yaml", "-q"]))
"""


UNRAISABLE_INTERRUPT = """\
import os, signal, sys
import motionsketch_cli.io.cache as cache

real = cache.load_problem_cached

class Lock:
    def __del__(self):  # where Python cannot propagate it, as in importlib's lock callbacks
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10**6):
            pass

def load_problem_cached(*args, **kwargs):
    Lock()
    return real(*args, **kwargs)

cache.load_problem_cached = load_problem_cached
from motionsketch_cli.__main__ import main
sys.exit(main(["solve", "p.yaml", "-q"]))
"""


@pytest.mark.slow
def test_an_unraisable_ctrl_c_is_one_line_and_an_interruption(tmp_path):
    """Seen in CI: a SIGINT landing in importlib's module-lock callback, where Python prints
    "Exception ignored in ..." with a traceback and drops it."""
    write(tmp_path, UNICYCLE)
    done = subprocess.run([PY, "-c", UNRAISABLE_INTERRUPT], cwd=tmp_path,
                          env=subprocess_env(tmp_path), capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 130, (done.returncode, done.stderr)
    assert_one_line(done.stdout, done.stderr, "interrupted (SIGINT)")
    assert "Traceback" not in done.stderr and "ignored" not in done.stderr
    assert_no_result(tmp_path)


@pytest.mark.slow
def test_a_ctrl_c_that_a_library_swallowed_still_interrupts(tmp_path):
    """Seen on a loaded machine: a SIGINT during start-up was caught inside a library and
    the solve then ran to its end with exit 0.  The solve command checks for it before
    it starts its work (interrupts.check)."""
    write(tmp_path, UNICYCLE)
    done = subprocess.run([PY, "-c", SWALLOWED_INTERRUPT], cwd=tmp_path,
                          env=subprocess_env(tmp_path), capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 130, (done.returncode, done.stderr)
    assert_one_line(done.stdout, done.stderr, "interrupted (SIGINT)")
    assert_no_result(tmp_path)


SWALLOWED_INTERRUPT_WRONG_WORK = SWALLOW_A_CTRL_C + """
from motionsketch_cli.errors import ProblemValueError

def load_problem_cached(*args, **kwargs):
    # ... and hands back a wrong result, which the loading then refuses (seen in CI: sympy,
    # interrupted in a sketch, gave `0.3*sin(2*pi*t)` a zoo)
    swallow_a_ctrl_c()
    raise ProblemValueError("`0.3*sin(2*pi*t)` is undefined", source="p.yaml",
                            field="sketch.phi", line=3)

import motionsketch_cli.load as load
cache.load_problem_cached = load.load_problem = load_problem_cached  # solve's and check's
from motionsketch_cli.__main__ import main
sys.exit(main(["%s", "p.yaml"]))
"""


@pytest.mark.slow
@pytest.mark.parametrize("command", ["solve", "check"])
def test_a_problem_error_after_a_swallowed_ctrl_c_is_the_interruption(tmp_path, command):
    """The file is fine; the error came from the work the interruption broke: exit 130
    and one line, not exit 2 and a wrong message about the file."""
    write(tmp_path, UNICYCLE)
    done = subprocess.run([PY, "-c", SWALLOWED_INTERRUPT_WRONG_WORK % command], cwd=tmp_path,
                          env=subprocess_env(tmp_path), capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 130, (done.returncode, done.stderr)
    assert_one_line(done.stdout, done.stderr, "interrupted (SIGINT)")
    assert "undefined" not in done.stderr
    assert_no_result(tmp_path)


INTERRUPT_IN_EXEC = """\
import runpy, sys
import motionsketch_cli.io.cache as cache

def load_problem_cached(*args, **kwargs):
    # what a SIGINT does when it arrives while start-up code runs in exec'd text (dataclasses,
    # namedtuple): the KeyboardInterrupt leaves exec(str)
    exec("raise KeyboardInterrupt")

cache.load_problem_cached = load_problem_cached
sys.argv = ["msketch", "solve", "p.yaml", "-q"]
runpy.run_module("motionsketch_cli", run_name="__main__", alter_sys=True)
"""


@pytest.mark.slow
def test_ctrl_c_escaping_exec_under_python_m_exits_130(tmp_path):
    write(tmp_path, UNICYCLE)
    write(tmp_path, INTERRUPT_IN_EXEC, "interrupt_in_exec.py")
    done = subprocess.run([PY, "-m", "interrupt_in_exec"], cwd=tmp_path,
                          env=subprocess_env(tmp_path), capture_output=True, text=True,
                          timeout=120)
    assert_one_line(done.stdout, done.stderr, "interrupted (SIGINT); nothing was written")
    assert done.returncode == 130


# ------------------------------------------------------------------- 8. disk full


def _small_files() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


@pytest.mark.slow
def test_a_full_disk_leaves_the_previous_result_untouched(capsys, tmp_path):
    write(tmp_path, UNICYCLE)
    target = tmp_path / "out.h5"
    code, _, err = cli(capsys, "solve", tmp_path / "p.yaml", "-o", target, *FAST)
    assert code == 0, err
    before = target.read_bytes()
    assert len(before) > 20_000  # the limit really bites
    done = msketch(tmp_path, "solve", "p.yaml", "-o", "out.h5", *FAST, "--k", "500",
                   preexec_fn=_small_files)
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stdout, done.stderr, "out.h5", "cannot write")
    assert target.read_bytes() == before
    assert leftovers(tmp_path) == []
