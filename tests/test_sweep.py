"""``msketch sweep``: planning, serial and Dask runs, a dying worker, --resume, Ctrl-C / SIGTERM,
``report --dir`` and ``plot --sweep`` of a sweep's folder, ``--grid``, failing runs.

The runs are the unicycle parallel park with ``s_max: 2`` and ``k: 100`` (about 0.1 s each);
the interruption tests use the shipped file (points 200-300, about 0.7 s a run) so that the
signal lands with runs in flight.  Few Dask clusters are started (each costs 2-3 s).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from motionsketch_cli.cli.app import app
from motionsketch_cli.errors import ProblemValueError
from motionsketch_cli.sweep.plan import grid_sets, parse_values, plan
from motionsketch_cli.sweep.run import CRASH_ENV

from .conftest import PROBLEMS

runner = CliRunner()
SHIPPED = PROBLEMS / "unicycle_parallel_park.yaml"
NAME = "unicycle_parallel_park"
KS, POINTS = (100, 200), (40, 50)
GRID = ["--set", "metric.k=100,200", "--set", "solver.points=40,50"]
#: summary.csv's columns after the overrides (as documented, not imported from the module)
COLUMNS = ["file", "problem", "status", "method", "final_state_error",
           "final_state_error_corrected", "max_mean_abs", "energy", "energy_corrected",
           "wall_time_s", "compile_time_s", "worker", "message"]
#: the columns that deterministic code must reproduce exactly, whatever process ran it
NUMBERS = ("metric.k", "solver.points", "final_state_error", "final_state_error_corrected",
           "max_mean_abs", "energy", "energy_corrected")
TEXTS = ("file", "problem", "status", "method", "message")
SAFE_NAME = re.compile(r"[A-Za-z0-9._+=,-]+\.h5")
DASK = Path(sys.executable).with_name("dask")


def sweep(*args, **kwargs):
    return runner.invoke(app, ["sweep", *(str(a) for a in args)], catch_exceptions=False,
                         **kwargs)


def cli(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def csv_rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """summary.csv as raw text (independent of sweep.read_summary)."""
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def number(text: str) -> float:
    return float(text) if text != "" else math.nan


def assert_same_rows(rows: list[dict[str, str]], reference: list[dict[str, str]]) -> None:
    """Same runs, statuses and files; every deterministic number to 1e-12 relative."""
    assert len(rows) == len(reference)
    for row, ref in zip(rows, reference, strict=True):
        for key in TEXTS:
            assert row[key] == ref[key], (key, row, ref)
        for key in NUMBERS:
            a, b = number(row[key]), number(ref[key])
            assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12, abs=0), \
                (key, row[key], ref[key])


def expected_labels() -> list[str]:
    return [f"k={k},points={p}" for k in KS for p in POINTS]  # --set k first: k is outer


def one_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.output
    return lines[0]


def line_of(text: str, start: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith(start))


def worker_pid(cell: str) -> int:
    host, pid = cell.rsplit(":", 1)
    assert host == socket.gethostname()
    return int(pid)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module", autouse=True)
def sweep_env(tmp_path_factory):
    """A compile cache of this module's own (the worker processes inherit it), no crash hook."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MSKETCH_CACHE_DIR", str(tmp_path_factory.mktemp("sweep-cache")))
        mp.delenv(CRASH_ENV, raising=False)
        mp.delenv("MSKETCH_DEBUG", raising=False)
        yield


def small_text() -> str:
    """The shipped parallel park made fast: k 100, s_max 2, 5 snapshots."""
    text = SHIPPED.read_text()
    for old, new in (("  k: 1000\n", "  k: 100\n"), ("  s_max: 20\n", "  s_max: 2\n"),
                     ("  snapshots: 41\n", "  snapshots: 5\n")):
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


@pytest.fixture(scope="module")
def problem(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("problem") / "park.yaml"
    path.write_text(small_text())
    return path


@pytest.fixture(scope="module")
def reference(problem, tmp_path_factory):
    """The serial sweep (in this process): the reference the distributed ones must equal."""
    out = tmp_path_factory.mktemp("serial") / "out"
    result = sweep(problem, *GRID, "-o", out, "--serial")
    assert result.exit_code == 0, result.output
    header, rows = csv_rows(out / "summary.csv")
    return out, header, rows, result


@pytest.fixture(scope="module")
def external_scheduler(tmp_path_factory, sweep_env):
    """A scheduler and two single-threaded workers started as separate `dask` processes
    (in a folder of their own); yields (address, the workers' Popen objects, their folder)."""
    from distributed import Client

    if not DASK.exists():
        pytest.skip("no `dask` command next to the interpreter")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    folder = tmp_path_factory.mktemp("dask-workers")
    env = {k: v for k, v in os.environ.items() if k != CRASH_ENV}
    log = open(folder / "dask.log", "wb")  # noqa: SIM115 -- closed in the finally
    procs: list[subprocess.Popen] = []

    def start(*args: str) -> subprocess.Popen:
        proc = subprocess.Popen([str(DASK), *args], cwd=folder, env=env, stdout=log, stderr=log,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        procs.append(proc)
        return proc

    try:
        # its HTTP server (health, metrics: there even with --no-dashboard) on a free port,
        # not on 8787, which the local clusters of the other tests would then find taken
        start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard",
              "--dashboard-address", "127.0.0.1:0")
        workers = [start("worker", address, "--nthreads", "1", "--nworkers", "1",
                         "--no-dashboard") for _ in range(2)]
        deadline = time.monotonic() + 90
        while True:
            assert all(p.poll() is None for p in procs), (folder / "dask.log").read_text()
            try:
                with Client(address, timeout="3s") as client:
                    if len(client.scheduler_info()["workers"]) == 2:
                        break
            except OSError:
                pass
            assert time.monotonic() < deadline, (folder / "dask.log").read_text()
            time.sleep(0.3)
        yield address, workers, folder
    finally:
        for proc in reversed(procs):  # only the processes (and sessions) started here
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)
        log.close()


# --------------------------------------------------------------------------- parse_values


def test_parse_values_lists_and_ranges():
    assert parse_values("metric.k=100,300") == ("metric.k", [100, 300])
    assert parse_values(" solver.method = flow ") == ("solver.method", ["flow"])
    assert parse_values("metric.k=2.5") == ("metric.k", [2.5])
    key, values = parse_values("metric.k=100:400:7")
    assert key == "metric.k" and values == np.linspace(100, 400, 7).tolist()
    key, values = parse_values("a.b=-1:0.5:4")
    assert key == "a.b" and values == np.linspace(-1, 0.5, 4).tolist()
    assert parse_values("metric.k=5:5:1") == ("metric.k", [5.0])


@pytest.mark.parametrize("spec, field", [
    ("metric.k", "--set"),  # no =
    ("=100", "--set"),  # no key
    ("metric..k=1", "--set"),  # not a dotted key
    ("metric.k=", "--set metric.k"),  # empty value
    ("metric.k=1,,2", "--set metric.k"),  # an empty item
    ("metric.k=[1, 2]", "--set metric.k"),  # not a plain value
    ("metric.k=1:2:x", "--set metric.k"),  # bad range: N not a whole number
    ("metric.k=a:2:3", "--set metric.k"),  # bad range: not a number
    ("metric.k=1:2:0", "--set metric.k"),  # bad range: N < 1
    ("metric.k=1:inf:3", "--set metric.k"),  # bad range: an infinite end
    ("metric.k=1:2:1000001", "--set metric.k"),  # bad range: too many values
    ("metric.k=1:2:5001", "--set metric.k"),  # more runs than a sweep plans in a minute
])
def test_parse_values_refuses_bad_specs_naming_set(spec, field):
    with pytest.raises(ProblemValueError) as info:
        parse_values(spec)
    assert info.value.field == field
    assert str(info.value).startswith(f"`{field}`: ")
    assert "\n" not in str(info.value)


def test_parse_values_does_not_read_an_incomplete_range_as_base_60():
    try:
        key, values = parse_values("metric.k=1:30")
    except ProblemValueError as exc:  # refused: fine
        assert exc.field.startswith("--set")
        return
    assert values == ["1:30"]  # kept as text (the problem's validation then refuses it)


# --------------------------------------------------------------------------- plan


def test_plan_is_the_cartesian_product_with_safe_deterministic_names(problem, tmp_path):
    other = tmp_path / "other.yaml"
    other.write_text(small_text().replace(f"name: {NAME}\n", "name: park_b\n"))
    sets = [parse_values("metric.k=100,200"), parse_values("solver.points=40,50")]
    out = tmp_path / "out"
    runs = plan([problem, other], sets, out)
    assert len(runs) == 2 * 2 * 2
    labels = expected_labels()
    assert [r.label for r in runs] == labels + labels
    assert [r.path for r in runs] == ([out / NAME / f"{lab}.h5" for lab in labels]
                                      + [out / "park_b" / f"{lab}.h5" for lab in labels])
    assert all(SAFE_NAME.fullmatch(r.path.name) for r in runs)
    again = plan([problem, other], sets, out)
    assert [(r.label, r.path, r.overrides, r.text, r.sha256) for r in again] == \
        [(r.label, r.path, r.overrides, r.text, r.sha256) for r in runs]
    for run, source in zip(runs, [problem] * 4 + [other] * 4, strict=True):
        original = yaml.safe_load(source.read_text())
        assert run.sha256 == hashlib.sha256(source.read_bytes()).hexdigest()
        k, p = dict(run.overrides)["metric.k"], dict(run.overrides)["solver.points"]
        assert run.label == f"k={k},points={p}"
        data = yaml.safe_load(run.text)
        assert data["metric"]["k"] == k and data["solver"]["points"] == p
        original["metric"]["k"], original["solver"]["points"] = k, p
        assert data == original  # nothing else changed
        assert json.loads(run.overrides_json) == {"metric.k": k, "solver.points": p}


def test_a_run_is_validated_as_the_worker_reads_it(tmp_path):
    # plan validates each run from the file's data with its overrides (no YAML written and
    # read back per run); the worker reads the run's text: the same problem either way
    from motionsketch_cli.load import problem_from_data, problem_from_text
    from motionsketch_cli.spec.yaml import read_yaml

    sets = [parse_values("solver.s_max=2,6"), parse_values("metric.k=100,300")]
    runs = plan([PROBLEMS / "two_link_benchmark.yaml"], sets, tmp_path)
    for run in runs:
        data, lines = read_yaml(run.text, run.source)
        a, b = problem_from_data(data, lines, run.text), problem_from_text(run.text)
        for field in ("k", "form", "start", "goal", "solver", "state_names"):
            assert repr(getattr(a, field)) == repr(getattr(b, field)), field
        assert a.sketch == b.sketch
        for field in ("parameters", "holonomic", "vector_fields"):
            assert repr(getattr(a.system, field)) == repr(getattr(b.system, field)), field
        assert b.k == dict(run.overrides)["metric.k"]
        assert b.solver.s_max == dict(run.overrides)["solver.s_max"]


def test_plan_file_names_replace_unsafe_characters(problem, tmp_path):
    runs = plan([problem], [parse_values("description=a/b c:d*e,plain")], tmp_path)
    assert [r.path.parent for r in runs] == [tmp_path / NAME] * 2
    assert all(SAFE_NAME.fullmatch(r.path.name) for r in runs), [r.path.name for r in runs]
    assert yaml.safe_load(runs[0].text)["description"] == "a/b c:d*e"


def test_plan_refuses_two_runs_writing_one_file(problem, tmp_path):
    with pytest.raises(ProblemValueError) as info:  # both print as k=0.1
        plan([problem], [parse_values("metric.k=0.1,0.100000001")], tmp_path)
    assert info.value.field == "--set"
    same = tmp_path / "same.yaml"
    same.write_text(small_text())  # another file with the same problem name
    with pytest.raises(ProblemValueError):
        plan([problem, same], [parse_values("metric.k=1")], tmp_path)
    with pytest.raises(ProblemValueError) as info:
        plan([problem], [parse_values("metric.k=1"), parse_values("metric.k=2")], tmp_path)
    assert info.value.field == "--set"


@pytest.mark.parametrize("sets, label, field, line", [
    (["metric.k=100,-1"], "run k=-1", "metric.k", "  k:"),
    (["metric.k=100", "solver.points=40,3"], "run k=100,points=3", "solver.points",
     "  points:"),
    (["metric.kk=1"], "run kk=1", "metric.kk", None),
])
def test_a_bad_run_is_refused_before_any_run_starts(problem, tmp_path, sets, label, field,
                                                     line):
    out = tmp_path / "out"
    result = sweep(problem, *[a for spec in sets for a in ("--set", spec)], "-o", out,
                   "--serial")
    assert result.exit_code == 2
    message = one_line(result)
    where = f"{problem}:{line_of(problem.read_text(), line)}: " if line else f"{problem}: "
    assert message.startswith(f"{where}`{field}`: {label}: "), message
    assert not out.exists()  # no result file, no summary.csv: nothing


def test_a_bad_run_on_dask_is_refused_before_a_cluster_starts(problem, tmp_path, monkeypatch):
    import dask.distributed

    def no_cluster(*args, **kwargs):
        raise AssertionError("a Dask cluster or client was started")

    monkeypatch.setattr(dask.distributed, "LocalCluster", no_cluster)
    monkeypatch.setattr(dask.distributed, "Client", no_cluster)
    out = tmp_path / "out"
    result = sweep(problem, "--set", "metric.k=100,200,-5", "-o", out, "--workers", "2")
    assert result.exit_code == 2
    assert "run k=-5" in one_line(result) and "`metric.k`" in one_line(result)
    assert not out.exists()


def test_bad_range_message_prints_as_written(problem, tmp_path):
    result = sweep(problem, "--set", "metric.k=1:2:x", "-o", tmp_path / "out", "--serial")
    assert result.exit_code == 2
    assert one_line(result) == "`--set metric.k`: `1:2:x` is not a range A:B:N of numbers"


# --------------------------------------------------------------------------- the runs


@pytest.mark.slow
def test_serial_sweep_writes_one_result_per_run_and_the_summary(reference, problem, tmp_path):
    out, header, rows, result = reference
    assert header == ["metric.k", "solver.points", *COLUMNS]
    labels = expected_labels()
    assert [row["file"] for row in rows] == [f"{NAME}/{lab}.h5" for lab in labels]
    assert sorted(p.name for p in (out / NAME).iterdir()) == sorted(f"{lab}.h5"
                                                                    for lab in labels)
    sha = hashlib.sha256(problem.read_bytes()).hexdigest()
    me = f"{socket.gethostname()}:{os.getpid()}"
    for row, (k, p) in zip(rows, [(k, p) for k in KS for p in POINTS], strict=True):
        assert (number(row["metric.k"]), number(row["solver.points"])) == (k, p)
        assert row["status"] == "finished" and row["method"] == "flow"
        assert row["problem"] == NAME and row["worker"] == me  # in this process
        with h5py.File(out / row["file"], "r") as f:  # the run solved with its overrides
            assert json.loads(f.attrs["sweep_overrides"]) == {"metric.k": k, "solver.points": p}
            assert f.attrs["sweep_problem_sha256"] == sha
            assert f.attrs["status"] == "finished"
            assert f["solver/points"][()] == p and f["solver/k"][()] == k
            assert f["t"].shape == (p,)
            stored = {"final_state_error": f["errors/final_state_error"][()],
                      "final_state_error_corrected":
                          f["errors_corrected/final_state_error"][()],
                      "max_mean_abs": np.max(f["errors/mean_abs"][()]),
                      "energy": f["errors/energy"][()],
                      "energy_corrected": f["errors_corrected/energy"][()],
                      "wall_time_s": f["solver/wall_time_s"][()]}
        for key, value in stored.items():
            assert number(row[key]) == value, key  # repr round-trips exactly
    # the penalty works: the final-state error falls with k (like 1/k) at each N
    by = {(number(r["metric.k"]), number(r["solver.points"])): number(r["final_state_error"])
          for r in rows}
    for p in POINTS:
        assert by[(200, p)] < 0.8 * by[(100, p)]
    # a run is the plain solve of the file with its overrides
    single = tmp_path / "single.h5"
    assert cli("solve", problem, "--k", 100, "--points", 40, "-o", single, "-q").exit_code == 0
    with h5py.File(single, "r") as f:
        assert by[(100, 40)] == pytest.approx(f["errors/final_state_error"][()], rel=1e-12)
    assert "4 runs done, 0 resumed" in result.stdout
    table = result.stdout.splitlines()
    assert table[0].split()[:3] == ["problem", "metric.k", "solver.points"]
    assert [line.split()[:4] for line in table[1:5]] == \
        [[NAME, str(k), str(p), "finished"] for k in KS for p in POINTS]


@pytest.mark.slow
def test_local_cluster_of_two_workers_equals_the_serial_sweep(reference, problem, tmp_path):
    out = tmp_path / "out"
    result = sweep(problem, *GRID, "-o", out, "--workers", 2, "-q")
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    header, rows = csv_rows(out / "summary.csv")
    assert header == reference[1]
    assert_same_rows(rows, reference[2])
    assert all(worker_pid(row["worker"]) != os.getpid() for row in rows)  # in workers
    assert len({row["worker"] for row in rows}) <= 2
    assert sorted(p.name for p in (out / NAME).iterdir()) == \
        sorted(f"{lab}.h5" for lab in expected_labels())


def test_the_summary_is_written_without_importing_the_solver(tmp_path):
    # the summary's writer needs neither h5py nor the solver: writing summary.csv while the
    # workers solve costs their cores nothing (the sweep's command imports the solver at its
    # start, before the runs, while the worker server imports on the other core)
    script = ("import sys; from pathlib import Path; "
              "from motionsketch_cli.sweep import summary as sweep; "
              "sweep.write_summary(Path(sys.argv[1]), [{'file': 'a', 'status': 'finished'}], "
              "[]); print(sorted(m for m in ('h5py', 'scipy', 'motionsketch_cli.io.store', "
              "'motionsketch_cli.pipeline') if m in sys.modules))")
    out = tmp_path / "summary.csv"
    done = subprocess.run([sys.executable, "-c", script, str(out)], capture_output=True,
                          text=True, check=True, timeout=120)
    assert done.stdout.strip() == "[]"
    assert out.read_text().splitlines()[1].startswith("a,,finished")


def test_a_run_solves_without_numpy_warnings_in_any_thread(problem, tmp_path, monkeypatch):
    # a Dask worker solves in a thread of its own, which starts with numpy's default error
    # state: a RuntimeWarning of scipy's BDF steps once reached the sweep's stderr
    import threading

    from motionsketch_cli.sweep import run as sw

    seen = {}

    def solve(problem, model=None):
        seen.update(np.geterr())
        raise ProblemValueError("stopped here", field="x")

    monkeypatch.setattr(sw, "solve", solve)
    run = plan([problem], [("metric.k", [300])], tmp_path)[0]
    rows = []
    thread = threading.Thread(target=lambda: rows.append(sw.execute(run)))
    thread.start()
    thread.join()
    assert seen == dict.fromkeys(("divide", "over", "under", "invalid"), "ignore")
    assert rows[0]["status"] == "error" and "stopped here" in rows[0]["message"]


def test_the_local_workers_start_without_the_statistical_profiler(problem, tmp_path,
                                                                  monkeypatch):
    # measured: Dask's 10 ms stack sampling made the runs a median 1.4x slower in a worker
    import dask
    import dask.distributed

    from motionsketch_cli.sweep import engine as sw

    seen = {}

    class Started(Exception):
        pass

    def cluster(**kwargs):
        seen.update({key: dask.config.get(key) for key in sw.WORKER_CONFIG}, kwargs=kwargs)
        raise Started

    monkeypatch.setattr(dask.distributed, "LocalCluster", cluster)
    runs = plan([problem], [("metric.k", [300])], tmp_path)
    with pytest.raises(Started):
        sw._distributed(runs, [0], lambda i, row: None, workers=2, scheduler=None)
    assert seen.pop("kwargs")["n_workers"] == 2
    assert seen == sw.WORKER_CONFIG
    assert seen["distributed.worker.profile.enabled"] is False
    assert dask.config.get("distributed.worker.profile.enabled") is True  # only for them


WORKER_SERVER_PROBE = """
import json, multiprocessing, os, sys
from motionsketch_cli.sweep import worker as sw

before = dict(os.environ)
started = sw.start_server()
probe = ("import json, os, sys; json.dump({'modules': sorted(sys.modules), 'environ': "
         "dict(os.environ), 'cwd': os.getcwd()}, open(sys.argv[1], 'w'))")
sys.argv[1:] = [sys.argv[1]]
child = multiprocessing.get_context("forkserver").Process(target=exec, args=(probe,))
child.start()
child.join()
os.environ["MSKETCH_PROBE_CHANGED"] = "1"
changed = sw.start_server()
del os.environ["MSKETCH_PROBE_CHANGED"]
json.dump({"started": started, "unchanged": dict(os.environ) == before, "changed": changed,
           "restored": sw.start_server(), "in_parent": sorted(sys.modules)},
          open(sys.argv[1] + ".parent", "w"))
"""


@pytest.mark.slow
def test_the_local_workers_fork_from_a_server_that_imported_the_solver(tmp_path):
    # a fresh interpreter: the forkserver is a process-wide singleton
    from motionsketch_cli.sweep import worker as sw

    probe = tmp_path / "child.json"
    env = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    subprocess.run([sys.executable, "-c", WORKER_SERVER_PROBE, str(probe)], check=True,
                   cwd=tmp_path, timeout=120, env=env)
    parent = json.loads(Path(f"{probe}.parent").read_text())
    child = json.loads(probe.read_text())
    assert parent["started"] and parent["unchanged"]  # this process's environment untouched
    assert set(sw.WORKER_PRELOAD) <= set(child["modules"])  # imported before the fork
    assert {"sympy", "scipy.integrate", "h5py"} <= set(child["modules"])
    assert "sympy" not in parent["in_parent"]  # imported there, not here
    for key, value in sw.WORKER_ENVIRON.items():  # numpy loaded with one BLAS thread
        assert child["environ"][key] == value
    # its allocator keeps freed memory (Dask's 64 kB trim threshold slows a solve 4-10 %)
    assert "MALLOC_TRIM_THRESHOLD_" not in child["environ"]
    assert child["cwd"] == str(tmp_path)
    # a changed environment: the workers are spawned (and see it); as before: forked again
    assert parent["changed"] is False and parent["restored"] is True


@pytest.mark.parametrize("forked", [True, False])
def test_the_local_workers_are_forked_where_the_server_is_theirs(problem, tmp_path,
                                                                   monkeypatch, forked):
    import dask
    import dask.distributed

    from motionsketch_cli.sweep import engine as sweep
    from motionsketch_cli.sweep import worker as sweep_worker

    seen = {}

    class Started(Exception):
        pass

    def cluster(**kwargs):
        seen["method"] = dask.config.get("distributed.worker.multiprocessing-method")
        seen["environ"] = dask.config.get("distributed.nanny.pre-spawn-environ")
        raise Started

    monkeypatch.setattr(sweep_worker, "start_server", lambda: forked)
    monkeypatch.setattr(dask.distributed, "LocalCluster", cluster)
    runs = plan([problem], [("metric.k", [300])], tmp_path)
    with pytest.raises(Started):
        sweep._distributed(runs, [0], lambda i, row: None, workers=2, scheduler=None)
    assert seen["method"] == ("forkserver" if forked else "spawn")
    # a spawned worker is not given Dask's malloc trim threshold either, only the rest
    assert "MALLOC_TRIM_THRESHOLD_" not in seen["environ"]
    assert seen["environ"]["OMP_NUM_THREADS"] == 1
    assert "MALLOC_TRIM_THRESHOLD_" in dask.config.get("distributed.nanny.pre-spawn-environ")
    assert dask.config.get("distributed.worker.multiprocessing-method") == "spawn"


@pytest.mark.slow
def test_a_worker_dying_mid_run_is_retried_and_the_sweep_completes(reference, problem,
                                                                    tmp_path, monkeypatch):
    marker = tmp_path / "crashed-once"
    monkeypatch.setenv(CRASH_ENV, str(marker))
    out = tmp_path / "out"
    result = sweep(problem, *GRID, "-o", out, "--workers", 2, "-q")
    assert result.exit_code == 0, result.output
    assert marker.read_text() == "crashed once"  # a worker really died
    header, rows = csv_rows(out / "summary.csv")
    assert [row["status"] for row in rows] == ["finished"] * 4
    assert_same_rows(rows, reference[2])
    assert "Traceback" not in result.output


@pytest.mark.slow
def test_resume_redoes_exactly_the_missing_damaged_and_foreign_results(reference, problem,
                                                                       tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference[0], out)
    source = tmp_path / "park.yaml"
    shutil.copy(problem, source)  # the same text: the same sha
    files = [out / NAME / f"{lab}.h5" for lab in expected_labels()]
    files[0].unlink()
    files[2].write_bytes(files[2].read_bytes()[:5000])  # truncated
    old = {f: f.stat().st_mtime_ns for f in (files[1], files[3])}
    time.sleep(0.01)
    result = sweep(source, *GRID, "-o", out, "--resume", "--serial")
    assert result.exit_code == 0, result.output
    assert "2 runs done, 2 resumed" in result.stdout
    assert {f: f.stat().st_mtime_ns for f in old} == old  # untouched
    header, rows = csv_rows(out / "summary.csv")
    assert_same_rows(rows, reference[2])
    assert [row["worker"] == "(resumed)" for row in rows] == [False, True, False, True]
    for f in (files[0], files[2]):
        with h5py.File(f, "r") as h:
            assert h.attrs["status"] == "finished"

    # another run's result in a run's place: its overrides differ, it is redone
    shutil.copy(files[3], files[1])  # k=200,points=50 where k=100,points=50 belongs
    old = {f: f.stat().st_mtime_ns for f in (files[0], files[2], files[3])}
    result = sweep(source, *GRID, "-o", out, "--resume", "--serial")
    assert result.exit_code == 0, result.output
    assert "1 runs done, 3 resumed" in result.stdout
    assert {f: f.stat().st_mtime_ns for f in old} == old
    with h5py.File(files[1], "r") as h:
        assert json.loads(h.attrs["sweep_overrides"]) == {"metric.k": 100, "solver.points": 50}
        assert h["solver/k"][()] == 100
    assert_same_rows(csv_rows(out / "summary.csv")[1], reference[2])

    # the problem file edited: another sha, every run is redone
    source.write_text(source.read_text() + "# edited\n")
    result = sweep(source, *GRID, "-o", out, "--resume", "--serial")
    assert result.exit_code == 0, result.output
    assert "4 runs done, 0 resumed" in result.stdout
    sha = hashlib.sha256(source.read_bytes()).hexdigest()
    for f in files:
        with h5py.File(f, "r") as h:
            assert h.attrs["sweep_problem_sha256"] == sha
    rows = csv_rows(out / "summary.csv")[1]
    assert_same_rows(rows, reference[2])  # a comment changes no number
    assert all(row["worker"] != "(resumed)" for row in rows)


def test_a_run_that_does_not_converge_is_a_row_not_a_failed_sweep(problem, tmp_path):
    out = tmp_path / "out"
    result = sweep(problem, "--set", "solver.max_steps=1,20000", "--set", "solver.points=40",
                   "-o", out, "--serial", "--method", "flow")
    assert result.exit_code == 0, result.output
    header, rows = csv_rows(out / "summary.csv")
    assert header[:3] == ["solver.max_steps", "solver.points", "solver.method"]
    assert [row["status"] for row in rows] == ["stalled", "finished"]
    assert [row["method"] for row in rows] == ["flow", "flow"]
    assert "max_steps" in rows[0]["message"]
    for row in rows:
        with h5py.File(out / row["file"], "r") as f:
            assert f.attrs["status"] == row["status"]
    assert "stalled" in result.stdout.splitlines()[1]


@pytest.mark.slow
def test_an_unwritable_result_folder_is_not_an_internal_error(problem, tmp_path, capsys,
                                                              monkeypatch):
    from motionsketch_cli.cli import app as cli_module

    monkeypatch.setattr(np, "seterr", lambda **_: None)  # cli.run's process-wide settings
    monkeypatch.setattr("warnings.showwarning", __import__("warnings").showwarning)
    out = tmp_path / "out"
    out.mkdir()
    (out / NAME).write_text("a file where the results' folder goes")
    code = cli_module.run(["sweep", str(problem), "--set", "metric.k=100,200", "-o", str(out),
                           "--serial", "-q"])
    err = capsys.readouterr().err
    assert "internal error" not in err
    assert code in (0, 2), err
    if code == 0:  # every run a row with its error
        assert [row["status"] for row in csv_rows(out / "summary.csv")[1]] == ["error"] * 2


def test_a_bad_scheduler_address_is_bad_input(problem, tmp_path, capsys, monkeypatch):
    from motionsketch_cli.cli import app as cli_module

    monkeypatch.setattr(np, "seterr", lambda **_: None)
    monkeypatch.setattr("warnings.showwarning", __import__("warnings").showwarning)
    code = cli_module.run(["sweep", str(problem), "--set", "metric.k=100", "-o",
                           str(tmp_path / "out"), "--scheduler", "no-port-here", "-q"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "--scheduler" in err


# --------------------------------------------------------------------------- --grid


def planned_by_grid(problem, tmp_path, text):
    """The runs a --grid file of ``text`` plans (and the file), beside those of the --set
    metric.k=100,200 solver.points=40,50."""
    grid = tmp_path / "sweep.yaml"
    grid.write_text(text)
    by_grid = plan([problem], [parse_values(s) for s in grid_sets(grid)], tmp_path / "o")
    by_set = plan([problem], [parse_values("metric.k=100,200"),
                              parse_values("solver.points=40,50")], tmp_path / "o")
    return grid, [(r.label, r.path, r.overrides, r.text) for r in by_grid], \
        [(r.label, r.path, r.overrides, r.text) for r in by_set]


@pytest.mark.slow
def test_grid_file_plans_the_same_runs_as_set(problem, tmp_path):
    grid, by_grid, by_set = planned_by_grid(problem, tmp_path,
                                            "metric.k: [100, 200]\nsolver.points: [40, 50]\n")
    assert by_grid == by_set
    ranged = tmp_path / "ranged.yaml"
    ranged.write_text("metric.k: '100:300:3'\n")
    runs = plan([problem], [parse_values(s) for s in grid_sets(ranged)], tmp_path / "o")
    assert [dict(r.overrides)["metric.k"] for r in runs] == np.linspace(100, 300, 3).tolist()
    assert [r.label for r in runs] == ["k=100", "k=200", "k=300"]
    # through the command: the same summary as --set
    out_grid, out_set = tmp_path / "g", tmp_path / "s"
    assert sweep(problem, "--grid", grid, "-o", out_grid, "--serial", "-q").exit_code == 0
    assert sweep(problem, *GRID, "-o", out_set, "--serial", "-q").exit_code == 0
    g, s = csv_rows(out_grid / "summary.csv"), csv_rows(out_set / "summary.csv")
    assert g[0] == s[0]
    assert_same_rows(g[1], s[1])


def test_grid_with_a_range_of_points_plans_the_same_runs_as_set(problem, tmp_path):
    _, by_grid, by_set = planned_by_grid(problem, tmp_path,
                                         "metric.k: [100, 200]\nsolver.points: '40:50:2'\n")
    assert by_grid == by_set


def test_bad_grid_files_exit_2(problem, tmp_path):
    for text, expected in (("- 1\n- 2\n", "expected a mapping"),
                           ("metric.k: {a: 1}\n", "`metric.k`"),
                           ("metric.k: [1\n", "not valid YAML")):
        grid = tmp_path / "grid.yaml"
        grid.write_text(text)
        result = sweep(problem, "--grid", grid, "-o", tmp_path / "out", "--serial")
        assert result.exit_code == 2
        line = one_line(result)
        assert line.startswith(str(grid)) and expected in line, line
        assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- report, plot


def test_report_dir_prints_the_sweep_and_its_json_rows(reference):
    out, header, rows, _ = reference
    result = cli("report", "--dir", out)
    assert result.exit_code == 0, result.output
    lines = result.stdout.strip().splitlines()
    assert lines[0] == f"sweep in {out}: 4 runs"
    assert lines[1].split() == ["problem", "metric.k", "solver.points", "status", "final",
                                "err", "landed", "mean_abs", "energy", "solve", "s", "worker"]
    assert len(lines) == 2 + 4
    for line, row in zip(lines[2:], rows, strict=True):
        cells = line.split()
        assert cells[:4] == [NAME, row["metric.k"], row["solver.points"], "finished"]
        assert cells[4] == f"{float(row['final_state_error']):.2e}"
    data = json.loads(cli("report", "--dir", out, "--json").stdout)
    assert len(data) == 4
    for got, row in zip(data, rows, strict=True):
        assert set(got) == set(header)
        for key in TEXTS + ("worker",):
            assert got[key] == row[key]
        for key in NUMBERS + ("wall_time_s", "compile_time_s"):
            assert got[key] == float(row[key]), key


def test_plot_sweep_draws_final_error_against_k_for_each_n(reference, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    out, _, rows, _ = reference
    drawn = []
    save = Figure.savefig
    monkeypatch.setattr(Figure, "savefig",
                        lambda self, *a, **k: (drawn.append(self), save(self, *a, **k))[1])
    fig = tmp_path / "fig.png"
    result = cli("plot", "--sweep", out, "-o", fig)
    assert result.exit_code == 0, result.output
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    def series(figure, x, other):
        """The figure's lines are, for each value of ``other``, the final error against x."""
        ax = figure.axes[0]
        want = sorted(tuple(sorted((number(r[x]), number(r["final_state_error"])) for r in rows
                                   if number(r[other]) == value))
                      for value in {number(r[other]) for r in rows})
        got = sorted(tuple(zip(line.get_xdata(), line.get_ydata(), strict=True))
                     for line in ax.get_lines())
        assert got == want
        assert ax.get_xlabel() == x

    series(drawn[-1], "metric.k", "solver.points")  # one line per N
    legend = drawn[-1].axes[0].get_legend()
    assert sorted(t.get_text() for t in legend.get_texts()) == ["points = 40", "points = 50"]

    fig2 = tmp_path / "fig2.png"
    result = cli("plot", "--sweep", out, "-o", fig2, "--x", "solver.points")
    assert result.exit_code == 0, result.output
    assert fig2.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    series(drawn[-1], "solver.points", "metric.k")  # one line per k

    fig3 = tmp_path / "fig3.png"
    bad = cli("plot", "--sweep", out, "-o", fig3, "--x", "nokey")
    assert bad.exit_code == 2
    line = one_line(bad)
    assert line.startswith("`--x`: `nokey`") and "metric.k" in line, line
    assert not fig3.exists()
    empty = cli("plot", "--sweep", tmp_path / "nothing-here", "-o", fig3)
    assert empty.exit_code == 2 and "summary.csv" in one_line(empty)


# --------------------------------------------------------------------------- a running scheduler


@pytest.mark.slow
def test_a_separately_started_scheduler_equals_the_serial_sweep(reference, problem, tmp_path,
                                                                external_scheduler):
    import psutil

    address, workers, _ = external_scheduler
    out = tmp_path / "out"
    result = sweep(problem, *GRID, "-o", out, "--scheduler", address, "-q")
    assert result.exit_code == 0, result.output
    header, rows = csv_rows(out / "summary.csv")
    assert header == reference[1]
    assert_same_rows(rows, reference[2])
    theirs = {c.pid for w in workers for c in psutil.Process(w.pid).children(recursive=True)}
    assert {worker_pid(row["worker"]) for row in rows} <= theirs  # solved by those workers
    assert sorted(p.name for p in (out / NAME).iterdir()) == \
        sorted(f"{lab}.h5" for lab in expected_labels())
    # the scheduler is left running, its workers too (the sweep closes only its client)
    assert all(w.poll() is None for w in workers)


@pytest.mark.slow
def test_a_relative_output_folder_means_the_sweep_s_folder_on_a_scheduler(
        reference, problem, tmp_path, external_scheduler, monkeypatch):
    address, _, worker_folder = external_scheduler
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    try:
        result = sweep(problem, *GRID, "-o", "rel", "--scheduler", address, "-q")
        assert result.exit_code == 0, result.output
        assert sorted(p.name for p in (here / "rel" / NAME).glob("*.h5")) == \
            sorted(f"{lab}.h5" for lab in expected_labels())
    finally:
        shutil.rmtree(worker_folder / "rel", ignore_errors=True)


# --------------------------------------------------------------------------- interruptions

INTERRUPTED = re.compile(r"sweep interrupted \((SIGINT|SIGTERM)\) after (\d+) of (\d+) runs; "
                         r"the finished ones are kept \(--resume goes on\)")
BIG = ["--set", "solver.points=200,220,240,260,280,300", "--set", "metric.k=1000,1500"]
BIG_RUNS = 12
#: Dask's three-line warning when port 8787 is taken (test_a_quiet_sweep_prints_nothing...)
PORT_NOTE = re.compile(r"msketch: note: Port \d+ is already in use\.\nPerhaps you already have "
                       r"a cluster running\?\nHosting the HTTP server on port \d+ instead\n")


def _interrupt(out: Path, sig: int, *, group: bool, wait_for_row: bool):
    """Start the sweep of the shipped problem on 2 local workers in a subprocess, send ``sig``
    once a result file (or a summary row) is there; returns (process, stdout, stderr, the
    sweep's descendants when the signal was sent)."""
    import psutil

    cmd = [sys.executable, "-m", "motionsketch_cli", "sweep", str(SHIPPED), *BIG, "-o", str(out),
           "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while True:
            assert proc.poll() is None, proc.communicate()
            if wait_for_row:
                summary = out / "summary.csv"
                ready = summary.is_file() and len(csv_rows(summary)[1]) >= 1
            else:
                ready = any((out / NAME).glob("*.h5")) if (out / NAME).is_dir() else False
            if ready:
                break
            assert time.monotonic() < deadline, "no result within 90 s"
            time.sleep(0.02)
        children = psutil.Process(proc.pid).children(recursive=True)
        if group:  # like Ctrl-C in a terminal: the sweep and its workers
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        begin = time.monotonic()
        stdout, stderr = proc.communicate(timeout=30)
        assert time.monotonic() - begin < 20
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc, stdout, stderr, children


def _check_interrupted(out: Path, proc, stderr: str, children, name: str, code: int) -> int:
    import psutil

    from motionsketch_cli.io.store import read_result

    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr
    lines = PORT_NOTE.sub("", stderr).strip().splitlines()  # that bug has its own test
    assert len(lines) == 1, stderr
    match = INTERRUPTED.fullmatch(lines[0])
    assert match and match[1] == name and int(match[3]) == BIG_RUNS, lines[0]
    header, rows = csv_rows(out / "summary.csv")
    assert int(match[2]) == len(rows) < BIG_RUNS
    for row in rows:  # every listed result is there and whole
        assert row["status"] == "finished"
        assert read_result(out / row["file"]).status == "finished"
    for path in (out / NAME).glob("*.h5"):  # and so is every other one (renamed when whole)
        read_result(path)
    leftovers = [p for p in out.rglob("*") if p.name.startswith(".") or p.suffix == ".tmp"]
    assert leftovers == []
    deadline = time.monotonic() + 10
    alive = children
    while alive and time.monotonic() < deadline:
        alive = [c for c in alive if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]
        time.sleep(0.1)
    assert alive == [], [(c.pid, c.cmdline()) for c in alive]
    return len(rows)


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_runs_and_resume_completes(tmp_path):
    out = tmp_path / "out"
    proc, _, stderr, children = _interrupt(out, signal.SIGINT, group=True, wait_for_row=False)
    assert children  # there were worker processes to end
    _check_interrupted(out, proc, stderr, children, "SIGINT", 130)
    whole = len(list((out / NAME).glob("*.h5")))
    result = sweep(SHIPPED, *BIG, "-o", out, "--workers", 2, "--resume")
    assert result.exit_code == 0, result.output
    assert f"{BIG_RUNS - whole} runs done, {whole} resumed" in result.stdout
    header, rows = csv_rows(out / "summary.csv")
    assert len(rows) == BIG_RUNS and all(row["status"] == "finished" for row in rows)
    assert [row["file"] for row in rows] == [
        f"{NAME}/points={p},k={k}.h5" for p in (200, 220, 240, 260, 280, 300)
        for k in (1000, 1500)]
    assert sorted(p.name for p in (out / NAME).iterdir()) == \
        sorted(Path(row["file"]).name for row in rows)


@pytest.mark.slow
def test_sigterm_exits_143_keeping_the_finished_runs(tmp_path):
    out = tmp_path / "out"
    proc, _, stderr, children = _interrupt(out, signal.SIGTERM, group=False, wait_for_row=True)
    assert _check_interrupted(out, proc, stderr, children, "SIGTERM", 143) >= 1


@pytest.mark.slow
def test_a_quiet_sweep_prints_nothing_when_port_8787_is_taken(problem, tmp_path):
    holder = socket.socket()
    try:
        holder.bind(("", 8787))
        holder.listen()
    except OSError:  # taken already: the condition of the test holds
        pass
    try:
        done = subprocess.run([sys.executable, "-m", "motionsketch_cli", "sweep", str(problem),
                               "--set", "metric.k=100", "-o", str(tmp_path / "out"),
                               "--workers", "1", "-q"], capture_output=True, text=True,
                              timeout=120, stdin=subprocess.DEVNULL)
    finally:
        holder.close()
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""


def test_a_local_worker_ends_quietly_and_logs_only_what_is_critical():
    # the preload of the local workers: SIGINT exits at once, and Dask's comm errors when the
    # sweep closes its scheduler under a busy worker (a heartbeat traceback) stay unprinted
    import logging

    from motionsketch_cli.sweep import worker as sweep_worker

    names = sweep_worker.QUIET_LOGGERS
    assert {"distributed.worker", "distributed.comm"} <= set(names)
    levels = {name: logging.getLogger(name).level for name in names}
    handler = signal.getsignal(signal.SIGINT)
    try:
        sweep_worker.dask_setup(None)
        assert signal.getsignal(signal.SIGINT) is sweep_worker._quiet_exit
        assert all(logging.getLogger(name).level == logging.CRITICAL for name in names)
    finally:
        signal.signal(signal.SIGINT, handler)
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)


@pytest.mark.parametrize("argv, starts", [
    (["sweep", "p.yaml", "--set", "metric.k=1,2"], True),
    (["sweep", "p.yaml", "--workers", "2", "-q"], True),
    (["sweep", "p.yaml", "--serial"], False),
    (["sweep", "p.yaml", "--scheduler", "tcp://h:8786"], False),
    (["sweep", "p.yaml", "--scheduler=tcp://h:8786"], False),
    (["sweep", "--help"], False),
    (["solve", "p.yaml"], False),
    ([], False),
])
def test_the_worker_server_starts_before_the_command_line_is_parsed_for_a_local_sweep(
        monkeypatch, argv, starts):
    from motionsketch_cli.sweep import worker as sweep_worker

    calls = []
    monkeypatch.setattr(sweep_worker, "start_server", lambda: calls.append(1))
    sweep_worker.start_early(argv)
    assert bool(calls) is starts
