"""What a command imports (issue 34: the latency a user feels is mostly imports): the help
imports nothing numeric, the commands that read a result no solver, a robot problem read
again no sympy, the timing no matplotlib.pyplot; and the values a file writes as text are
the same whether computed (sympy) or remembered (:mod:`spec.remembered`).

Each check runs a fresh interpreter (what ``sys.modules`` holds is the process's); they
measure no time -- the times are ``scripts/bench_latency.py``'s.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from motionsketch_cli.spec import remembered

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"


def imported(code: str, *watch: str, cache: Path | None = None) -> dict[str, bool]:
    """Which of the modules ``watch`` a fresh interpreter holds after running ``code`` (in
    the project's folder, the compile cache at ``cache``)."""
    env = {**os.environ, "CI": "1"}
    if cache is not None:
        env["MSKETCH_CACHE_DIR"] = str(cache)
    probe = (f"{code}\nimport sys, json\n"
             f"print(json.dumps({{m: m in sys.modules for m in {list(watch)!r}}}))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


RUN = "from motionsketch_cli.cli.app import run\ncode = run({argv!r})\nassert code in (0, 1), code"


def test_the_help_imports_nothing_numeric():
    found = imported(RUN.format(argv=["--help"]), "numpy", "scipy", "sympy", "h5py",
                     "motionsketch_cli.pipeline", "rich.console")
    assert not any(found.values()), found


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    folder = tmp_path_factory.mktemp("imports")
    target = folder / "vertical.h5"
    from motionsketch_cli.cli.app import run

    assert run(["solve", str(PROBLEMS / "two_link_vertical.yaml"), "-o", str(target),
                "-q"]) == 0
    return target


@pytest.mark.parametrize("command", ["report", "view"])
def test_a_command_that_reads_a_result_imports_no_solver(result, tmp_path, command):
    # (an export of a plan without a trajectory differentiates it by scipy's spline)
    argv = {"report": ["report", str(result)],
            "view": ["view", str(result), "-o", str(tmp_path / "p.html")]}[command]
    found = imported(RUN.format(argv=argv), "sympy", "scipy.linalg", "scipy.integrate",
                     "scipy.optimize", "motionsketch_cli.pipeline", "motionsketch_cli.load")
    assert not any(found.values()), found


def test_a_robot_problem_read_again_imports_no_sympy(tmp_path):
    pytest.importorskip("pinocchio")
    pytest.importorskip("example_robot_data")
    # the Panda's plane problem writes its start as text (-pi/4, -3*pi/4, pi/2, pi/4)
    load = ("from motionsketch_cli.io.cache import load_problem_cached\n"
            f"problem, _ = load_problem_cached({str(PROBLEMS / 'panda_plane.yaml')!r})\n"
            "print(repr(problem.start.tolist()))")
    first = imported(load, "sympy", cache=tmp_path)
    again = imported(load, "sympy", cache=tmp_path)
    assert first["sympy"] and not again["sympy"]


def test_remembered_values_are_the_computed_ones(tmp_path, monkeypatch):
    # a robot problem's joints from a file's text: computed by sympy the first time, read
    # back after (the same floats to the bit); --no-cache (no folder) keeps nothing
    pytest.importorskip("pinocchio")
    pytest.importorskip("example_robot_data")
    from motionsketch_cli.load import load_problem
    from motionsketch_cli.spec.settings import NativeOptions, reading_with

    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(tmp_path))
    path = PROBLEMS / "panda_plane.yaml"
    with reading_with(NativeOptions(folder=None)):
        computed = load_problem(path)
    assert not (tmp_path / "values").exists()
    kept = [load_problem(path) for _ in range(2)]
    (stored,) = (tmp_path / "values").glob("*.json")
    assert set(json.loads(stored.read_text())["values"]) == {"-pi/4", "-3*pi/4", "pi/2",
                                                             "pi/4"}
    for problem in kept:
        assert problem.start.tobytes() == computed.start.tobytes()
        assert problem.goal.tobytes() == computed.goal.tobytes()


def test_the_remembered_values_live_in_a_folder_only_the_user_reads(tmp_path):
    folder = tmp_path / "values"
    with remembered.remembering(folder):
        remembered.remember("pi/7", float(np.pi / 7))
    assert folder.stat().st_mode & 0o077 == 0


def test_the_remembering_store_keeps_only_finite_values_of_short_texts(tmp_path):
    with remembered.remembering(tmp_path):
        remembered.remember("pi/3", float(np.pi / 3))
        remembered.remember("1/0", float("inf"))
        remembered.remember("x" * (remembered.MAX_TEXT + 1), 1.0)
        assert remembered.lookup("pi/3") == float(np.pi / 3)
    assert remembered.lookup("pi/3") is None  # outside the block: nothing
    (stored,) = tmp_path.glob("*.json")
    assert json.loads(stored.read_text())["values"] == {"pi/3": float(np.pi / 3)}
    with remembered.remembering(tmp_path):
        assert remembered.lookup("pi/3") == float(np.pi / 3)
        assert remembered.lookup("1/0") is None
    values = {"pi/3": "not a number", "e": 2.5, "n": float("nan")}
    stored.write_text(json.dumps({"values": values, "sha256": remembered._digest(values)}))
    with remembered.remembering(tmp_path):  # entries that are not finite floats: ignored
        assert remembered.lookup("pi/3") is None and remembered.lookup("e") == 2.5
        assert remembered.lookup("n") is None
    values = {"e": 2.5}
    stored.write_text(json.dumps({"values": {"e": 2.6}, "sha256": remembered._digest(values)}))
    with remembered.remembering(tmp_path):  # a value changed after it was kept: all ignored
        assert remembered.lookup("e") is None
    stored.write_text("not JSON")
    with remembered.remembering(tmp_path):
        assert remembered.lookup("e") is None
    with remembered.remembering(None):  # --no-cache
        remembered.remember("pi/5", float(np.pi / 5))
        assert remembered.lookup("pi/5") is None


def test_the_timing_imports_no_pyplot_and_pyplot_works_after():
    pytest.importorskip("toppra")
    code = ("import sys\nimport numpy as np\n"
            "from motionsketch_cli.controls.timing import time_path\n"
            "from motionsketch_cli.spec.timing import Timing\n"
            "x = np.linspace(0, 1, 50)[:, None] * np.array([[1.0, -0.5]])\n"
            "trajectory = time_path(x, Timing(velocity=np.array([1.0, 1.0]), "
            "acceleration=np.array([2.0, 2.0])))\n"
            "assert trajectory.duration > 0\n"
            "assert 'matplotlib.pyplot' not in sys.modules and 'matplotlib' not in sys.modules\n"
            "import matplotlib\nmatplotlib.use('Agg')\n"
            "import matplotlib.pyplot as plt\nimport toppra.algorithm.algorithm as a\n"
            "assert type(plt).__name__ == 'module' and a.plt.figure is plt.figure")
    assert imported(code, "matplotlib.pyplot") == {"matplotlib.pyplot": True}


def test_a_deferred_module_that_its_library_uses_at_import_is_the_real_one():
    # json's package imports names from json.decoder at its top: the stand-in gives way to
    # the real module (no recursion, nothing left behind)
    code = ("import sys\nfrom motionsketch_cli.lazy import importing\n"
            "json = importing('json', deferring=('json.decoder',))\n"
            "assert json.loads('[1, 2.5]') == [1, 2.5]\n"
            "assert type(sys.modules['json.decoder']).__name__ == 'module'")
    assert imported(code, "json.decoder") == {"json.decoder": True}


def test_scipy_imported_without_numpys_extras_which_work_after():
    # scipy's array-API layer asks numpy for every public name, and numpy 2 imports each
    # submodule asked for: import_scipy defers the ones no solve uses, which are the real
    # modules at their first use afterwards (numpy's attribute and sys.modules as before)
    code = ("import sys, numpy\nfrom motionsketch_cli.lazy import NUMPY_EXTRAS, import_scipy\n"
            "linalg = import_scipy()\n"
            "left = [m for m in NUMPY_EXTRAS if m in sys.modules]\n"
            "assert not left and not any(m.rsplit('.')[-1] in vars(numpy) for m in NUMPY_EXTRAS)\n"
            "assert (linalg.solve(numpy.eye(2) * 2, numpy.ones(2)) == 0.5).all()\n"
            "import numpy.ma as ma\n"
            "assert ma.masked_array([1.0, 2.0], mask=[0, 1]).sum() == 1.0\n"
            "assert type(sys.modules['numpy.ma']).__name__ == 'module' and numpy.ma is ma\n"
            "assert numpy.random.default_rng(0).integers(10) >= 0\n"
            "import scipy.optimize\n"
            "assert abs(scipy.optimize.brentq(lambda x: x - 0.25, 0, 1) - 0.25) < 1e-12")
    found = imported(code, "numpy.f2py", "numpy.ma")
    assert found == {"numpy.f2py": False, "numpy.ma": True}, found


def test_a_solve_imports_no_scipy_integrate(tmp_path):
    # the followed path and the flow's BDF are the project's own (integrators/): scipy's
    # integrate package (scipy.optimize and scipy.special with it) is 0.2 s of a command
    argv = ["solve", str(PROBLEMS / "two_link_vertical.yaml"), "-o", str(tmp_path / "v.h5"),
            "-q"]
    found = imported(RUN.format(argv=argv), "scipy.integrate", "scipy.optimize",
                     "scipy.special", "motionsketch_cli.integrators.bdf", cache=tmp_path)
    assert found == {"scipy.integrate": False, "scipy.optimize": False, "scipy.special": False,
                     "motionsketch_cli.integrators.bdf": True}, found
