"""Files destroyed or read outside their place, hangs on special files, internal errors on
bad paths (issue 30): regression tests, in the manner of ``test_hostile.py``.

What this file guards:

* no output follows a symbolic link or replaces an input: ``plot -o`` onto its result or
  through a link, a sweep over a problem named ``DIR/summary.csv`` or ``-o`` naming the
  problem file, ``--resume`` through a link planted in the sweep's folder; every command
  refuses an output that is a link;
* a problem file reads nothing outside its folder (``robot.urdf``) unless the command line
  allows it (``--allow-outside``);
* a user-named or cached file is read only if regular, capped, opened without waiting (a
  FIFO, ``/dev/stdin``, ``/dev/zero`` as a URDF, a native library or a cache entry);
* a problem file that is a link loop or unreadable, a dangling link in ``report --dir``: one
  line naming the file, exit 2 (or a row saying why), no traceback.

Anything that could block for ever runs with a bounded wait: in a subprocess with a timeout,
or with a helper thread that releases a blocked open() (and the test then fails).
"""

from __future__ import annotations

import errno
import os
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import pytest

from motionsketch_cli.io.store import read_result

from .helpers import assert_one_line, cli
from .test_hostile import (
    FAST,
    UNBLOCK_S,
    UNICYCLE,
    _unblock_after,
    assert_located,
    leftovers,
    line_of,
    write,
)

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
#: The unicycle's name, and the file of its one run in ``sweep --set solver.points=60``.
NAME = "unicycle_parallel_park"
RUN = "points=60,method=steady.h5"
SWEEP = ("--serial", "-q", "--method", "steady", "--set", "solver.points=60")


@pytest.fixture
def r_h5(cwd, good_result) -> Path:
    copy = cwd / "r.h5"
    copy.write_bytes(good_result.read_bytes())
    return copy


def env() -> dict[str, str]:
    """A subprocess's environment: this checkout's package first (the venv's editable
    install may be another checkout's)."""
    environ = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    environ.pop("MSKETCH_DEBUG", None)
    return environ


def msketch(folder: Path, *argv: object, timeout: float = 60, **kwargs
            ) -> subprocess.CompletedProcess:
    """``python -m motionsketch_cli ARGV`` in ``folder``; a hang fails (TimeoutExpired)."""
    return subprocess.run([PY, "-m", "motionsketch_cli", *map(str, argv)], cwd=folder,
                          env={**env(), "MSKETCH_CACHE_DIR": str(folder / ".cache")},
                          capture_output=True, text=True, timeout=timeout, **kwargs)


def _drain_after(path: Path, seconds: float, done: threading.Event,
                 unblocked: threading.Event) -> None:
    """After ``seconds``, open the read end of the FIFO ``path`` and drain it, so that a
    writer blocked in open() goes on; set ``unblocked`` when it had to."""
    if done.wait(seconds):
        return
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    unblocked.set()
    try:
        while not done.wait(0.02):
            try:
                os.read(fd, 1 << 16)
            except BlockingIOError:
                pass
    finally:
        os.close(fd)


def with_fifo(helper, fifo: Path, capsys, *argv: object) -> tuple[int, str, str, bool]:
    """Run ``msketch ARGV`` in-process while ``helper`` stands by to release an open() of
    ``fifo`` that blocks; (exit code, stdout, stderr, whether it had to)."""
    done, unblocked = threading.Event(), threading.Event()
    thread = threading.Thread(target=helper, args=(fifo, UNBLOCK_S, done, unblocked),
                              daemon=True)
    thread.start()
    try:
        code, out, err = cli(capsys, *argv)
    finally:
        done.set()
        thread.join()
    return code, out, err, unblocked.is_set()


def assert_is_result(path: Path) -> None:
    assert not path.is_symlink() and read_result(path).name == NAME


# ------------------------------------------------------------------- 1. plot -o


def test_plot_never_follows_a_symlink_onto_its_result(capsys, cwd, r_h5):
    os.symlink("r.h5", cwd / "link.png")
    code, out, err = cli(capsys, "plot", "r.h5", "-o", "link.png")
    assert code == 2
    assert_one_line(out, err, "link.png", "is the result file")
    assert_is_result(r_h5)
    assert (cwd / "link.png").is_symlink()


def test_plot_onto_its_own_result_is_refused(capsys, cwd, r_h5):
    code, out, err = cli(capsys, "plot", "r.h5", "-o", "r.h5")
    assert code == 2
    assert_one_line(out, err, "r.h5", "is the result file", "never overwritten")
    assert_is_result(r_h5)


def test_plot_onto_a_named_pipe_is_refused_at_once(capsys, cwd, r_h5):
    os.mkfifo(cwd / "fig.png")
    code, out, err, unblocked = with_fifo(_drain_after, cwd / "fig.png", capsys,
                                          "plot", "r.h5", "-o", "fig.png")
    assert code == 2
    assert_one_line(out, err, "fig.png", "not a regular file")
    assert not unblocked, "plot waited in open() for a reader of the pipe"


@pytest.mark.slow
def test_plot_into_a_folder_writes_inside_it_and_names_the_file(capsys, cwd, r_h5):
    (cwd / "figs").mkdir()
    code, out, err = cli(capsys, "plot", "r.h5", "-o", "figs")
    assert code == 0, err
    assert out.strip() == f"wrote {Path('figs') / 'r.png'}"
    assert (cwd / "figs" / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (cwd / "figs.png").exists()


@pytest.mark.slow
def test_plot_without_a_suffix_names_the_file_it_wrote(capsys, cwd, r_h5):
    code, out, err = cli(capsys, "plot", "r.h5", "-o", "figure")
    assert code == 0, err
    assert out.strip() == "wrote figure.png"
    assert (cwd / "figure.png").is_file() and not (cwd / "figure").exists()


@pytest.mark.parametrize("name", ["out.xyz", "out.h5x"])
def test_plot_in_an_unknown_format_is_one_line(capsys, cwd, r_h5, name):
    code, out, err = cli(capsys, "plot", "r.h5", "-o", name)
    assert code == 2
    assert_one_line(out, err, name, "not a figure format", ".png", ".pdf", ".svg")
    assert not (cwd / name).exists() and leftovers(cwd) == []


# ------------------------------------------------------------------- 2. sweeps


def test_sweep_never_replaces_an_input_named_summary_csv(capsys, cwd):
    (cwd / "out").mkdir()
    problem = write(cwd / "out", UNICYCLE, "summary.csv")
    code, out, err = cli(capsys, "sweep", "out/summary.csv", "-o", "out", *SWEEP)
    assert code == 2
    assert_one_line(out, err, "summary.csv", "is the problem file", "never overwritten")
    assert problem.read_text() == UNICYCLE
    assert sorted(p.name for p in (cwd / "out").iterdir()) == ["summary.csv"]


def test_sweep_output_naming_the_problem_file_is_refused(capsys, cwd):
    problem = write(cwd, UNICYCLE)
    code, out, err = cli(capsys, "sweep", "p.yaml", "-o", "p.yaml", *SWEEP)
    assert code == 2
    assert_one_line(out, err, "p.yaml", "is the problem file")
    assert problem.read_text() == UNICYCLE
    assert sorted(p.name for p in cwd.iterdir()) == ["p.yaml"]


@pytest.mark.parametrize("planted", ["result", "folder"])
def test_resume_never_writes_through_a_link_planted_in_the_sweep(capsys, cwd, planted):
    write(cwd, UNICYCLE)
    outside = cwd.parent / "outside"
    outside.mkdir()
    (outside / RUN).write_text("not theirs to replace")
    (cwd / "sw").mkdir()
    if planted == "result":
        (cwd / "sw" / NAME).mkdir()
        os.symlink(outside / RUN, cwd / "sw" / NAME / RUN)
    else:
        os.symlink(outside, cwd / "sw" / NAME)
    code, out, err = cli(capsys, "sweep", "p.yaml", "-o", "sw", "--resume", *SWEEP)
    assert code == 2
    assert_one_line(out, err, "symbolic link")
    assert sorted(p.name for p in outside.iterdir()) == [RUN]
    assert (outside / RUN).read_text() == "not theirs to replace"
    assert not (cwd / "sw" / "summary.csv").exists()


# ---------------------------------------------------------- 3. files beside the problem


def _robot(folder: Path, urdf: str, name: str = "arm.yaml") -> Path:
    pytest.importorskip("pinocchio")
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from arm_chain import arm_chain_robot_yaml, arm_chain_urdf
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    folder.mkdir(parents=True, exist_ok=True)
    (folder.parent / "theirs").mkdir(exist_ok=True)
    (folder.parent / "theirs" / "private.urdf").write_text(arm_chain_urdf(2))
    return write(folder, arm_chain_robot_yaml(2, urdf, points=40), name)


@pytest.mark.parametrize("command", ["check", "solve", "sweep"])
@pytest.mark.parametrize("urdf", ["../theirs/private.urdf", "/etc/passwd", "link.urdf"])
def test_a_urdf_outside_the_problem_folder_is_refused(capsys, tmp_path, monkeypatch,
                                                      command, urdf):
    mine = tmp_path / "mine"
    problem = _robot(mine, urdf)
    os.symlink("../theirs/private.urdf", mine / "link.urdf")
    monkeypatch.chdir(mine)
    extra = {"check": (), "solve": ("-q",), "sweep": ("--serial", "-q", "-o", "sw")}[command]
    code, out, err = cli(capsys, command, problem.name, *extra)
    assert code == 2
    line = assert_one_line(out, err, "outside the problem file's folder", "--allow-outside")
    assert_located(line, "arm.yaml", line_of(problem.read_text(), "urdf:"), "robot.urdf")
    assert sorted(p.name for p in mine.iterdir()) == ["arm.yaml", "link.urdf"]


@pytest.mark.parametrize("allowed", ["../theirs", "../theirs/private.urdf"])
def test_allow_outside_lets_a_problem_read_a_urdf_elsewhere(capsys, tmp_path, monkeypatch,
                                                            allowed):
    mine = tmp_path / "mine"
    problem = _robot(mine, "../theirs/private.urdf")
    monkeypatch.chdir(mine)
    code, out, err = cli(capsys, "check", problem.name, "--allow-outside", allowed)
    assert code == 0, err
    # allowing one folder is not allowing another
    (tmp_path / "other").mkdir()
    code, out, err = cli(capsys, "check", problem.name, "--allow-outside", "../other")
    assert code == 2
    assert_one_line(out, err, "outside the problem file's folder")


# ------------------------------------------------------------------- 4. special files


def test_a_urdf_that_is_a_named_pipe_is_refused_at_once(capsys, tmp_path, monkeypatch):
    mine = tmp_path / "mine"
    problem = _robot(mine, "pipe.urdf")
    os.mkfifo(mine / "pipe.urdf")
    monkeypatch.chdir(mine)
    code, out, err, unblocked = with_fifo(_unblock_after, mine / "pipe.urdf", capsys,
                                          "check", problem.name)
    assert code == 2
    line = assert_one_line(out, err, "pipe.urdf", "not a regular file")
    assert_located(line, "arm.yaml", line_of(problem.read_text(), "urdf:"), "robot.urdf")
    assert not unblocked, "waited in open() for a writer of the pipe"


def test_a_urdf_on_dev_zero_is_refused_even_when_allowed(capsys, tmp_path, monkeypatch):
    mine = tmp_path / "mine"
    problem = _robot(mine, "/dev/zero")
    monkeypatch.chdir(mine)
    start = time.perf_counter()
    code, out, err = cli(capsys, "check", problem.name, "--allow-outside", "/dev/zero")
    assert code == 2
    assert_one_line(out, err, "/dev/zero", "not a regular file")
    assert time.perf_counter() - start < 10


@pytest.mark.slow
@pytest.mark.parametrize("allow", [(), ("--allow-outside", "/dev/stdin")])
def test_a_urdf_on_dev_stdin_never_waits_for_input(tmp_path, allow):
    mine = tmp_path / "mine"
    _robot(mine, "/dev/stdin")
    # stdin a pipe kept open and never written: a reader of /dev/stdin would wait for ever
    done = msketch(mine, "check", "arm.yaml", *allow, stdin=subprocess.PIPE, timeout=60)
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stdout, done.stderr, "/dev/stdin",
                    "not a regular file" if allow else "outside the problem file's folder")


CACHE_PROBE = """
import os, sys, warnings
from pathlib import Path
from motionsketch_cli.io import cache
from motionsketch_cli.native import lib

warnings.simplefilter("ignore")
code = "int msketch_probe(void) { return 7; }\\n"
folder = Path(sys.argv[1])
if lib._build_in(code, folder) is None:
    print("no compiler")
    sys.exit(0)
so = next(folder.glob("*.so"))
digest = next(folder.glob("*.sha256"))
for target, replace in [(so, "fifo"), (so, "zero"), (digest, "fifo"), (digest, "zero")]:
    target.unlink()
    if replace == "fifo":
        os.mkfifo(target)
    else:
        target.symlink_to("/dev/zero")
    assert lib._build_in(code, folder).msketch_probe() == 7, (target, replace)
    assert target.is_file() and not target.is_symlink(), (target, replace)  # rebuilt
entry = folder / "entry.json"
os.mkfifo(entry)
assert cache._read(entry) is None and not entry.exists()  # discarded, not waited on
entry.symlink_to("/dev/zero")
assert cache._read(entry) is None and not entry.exists()
print("ok")
"""


@pytest.mark.slow
def test_a_cache_file_replaced_by_a_pipe_or_linked_to_dev_zero_is_rebuilt(tmp_path):
    def limit_memory() -> None:  # a regression reads /dev/zero into a MemoryError, not the box
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    done = subprocess.run([PY, "-c", CACHE_PROBE, str(tmp_path / "native")], env=env(),
                          capture_output=True, text=True, timeout=60, preexec_fn=limit_memory)
    assert done.returncode == 0, done.stderr
    if done.stdout.strip() == "no compiler":
        pytest.skip("no C compiler")
    assert done.stdout.strip() == "ok"


# -------------------------------------------------------------- 5. bad problem paths


@pytest.mark.parametrize("argv", [("solve", "-o", "x.h5"), ("solve",), ("check",),
                                  ("sweep", "--serial")])
def test_a_problem_file_that_is_a_symlink_loop_is_one_line(capsys, cwd, argv):
    os.symlink("loop.yaml", cwd / "loop.yaml")
    code, out, err = cli(capsys, argv[0], "loop.yaml", *argv[1:])
    assert code == 2
    line = assert_one_line(out, err)
    assert line.startswith("loop.yaml: cannot read: "), line
    assert sorted(p.name for p in cwd.iterdir()) == ["loop.yaml"]


@pytest.mark.parametrize("command", ["solve", "check", "sweep"])
def test_an_unreadable_problem_file_is_the_projects_one_line(capsys, cwd, monkeypatch,
                                                            command):
    problem = write(cwd, UNICYCLE)
    problem.chmod(0)
    if os.geteuid() == 0:  # root reads anything: make this one unreadable for it as well
        real_open, real_access = os.open, os.access

        def denied(path, *args, **kwargs):
            if os.fspath(path).endswith("p.yaml"):
                raise PermissionError(errno.EACCES, "Permission denied", os.fspath(path))
            return real_open(path, *args, **kwargs)

        monkeypatch.setattr(os, "open", denied)
        monkeypatch.setattr(os, "access", lambda path, mode, *a, **k: (
            False if os.fspath(path).endswith("p.yaml") else real_access(path, mode, *a, **k)))
    code, out, err = cli(capsys, command, "p.yaml")
    assert code == 2
    line = assert_one_line(out, err)
    assert line == "p.yaml: cannot read: Permission denied", line


def test_report_dir_with_a_dangling_link_is_a_row_not_an_internal_error(capsys, cwd, r_h5):
    (cwd / "results").mkdir()
    os.replace(r_h5, cwd / "results" / "r.h5")
    os.symlink("gone.h5", cwd / "results" / "dangling.h5")
    code, out, err = cli(capsys, "report", "--dir", "results")
    assert code == 0, err
    assert "internal error" not in err and "Traceback" not in out + err
    assert "dangling.h5" in out and "no such file" in out and "r.h5" in out


# ------------------------------------------------- every command: no output through a link


OUTPUTS = {
    "solve": (("solve", "p.yaml", *FAST, "-o", "link.h5"), "link.h5", "file"),
    "plot": (("plot", "r.h5", "-o", "link.png"), "link.png", "file"),
    "plot --sweep": (("plot", "--sweep", "sw", "-o", "link.png"), "link.png", "file"),
    "sweep": (("sweep", "p.yaml", "-o", "link", *SWEEP), "link", "folder"),
    "sweep summary": (("sweep", "p.yaml", "-o", "sw", *SWEEP), "sw/summary.csv", "file"),
}


@pytest.mark.parametrize("case", OUTPUTS)
def test_every_command_refuses_an_output_that_is_a_symlink(capsys, cwd, r_h5, case):
    argv, link, kind = OUTPUTS[case]
    write(cwd, UNICYCLE)
    (cwd / "sw").mkdir()
    (cwd / "sw" / "summary.csv").write_text("metric.k,file,problem,status\n1,a,b,finished\n")
    outside = cwd.parent / "outside"
    outside.mkdir()
    target = outside / "target"
    if kind == "folder":
        target.mkdir()
    else:
        target.write_text("theirs")
    if link == "sw/summary.csv":
        (cwd / link).unlink()
    os.symlink(target, cwd / link)
    code, out, err = cli(capsys, *argv)
    assert code == 2, (code, out, err)
    assert_one_line(out, err, "symbolic link")
    assert (cwd / link).is_symlink()
    if kind == "folder":
        assert list(target.iterdir()) == []
    else:
        assert target.read_text() == "theirs"
    assert sorted(p.name for p in outside.iterdir()) == ["target"]
    with h5py.File(r_h5) as f:  # the inputs are untouched
        assert f.attrs["name"] == NAME
