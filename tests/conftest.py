"""Shared fixtures: the shipped problems and a small, fast problem to solve end to end."""

from __future__ import annotations

from pathlib import Path

import pytest

from motionsketch_cli.spec.scene import SCENE_SUFFIX

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"


def _drifting(path: Path) -> bool:
    import yaml

    data = yaml.safe_load(path.read_text())
    robot = data.get("robot") or {}
    return "drift" in data or "mechanics" in data or bool(robot.get("dynamics"))


#: The shipped problems without drift (the GHF's own), and those with drift (the affine GHF,
#: issue 12: tests/test_drift.py).
#: The shipped problem files (not the scene files beside them, ``*.scene.yaml``).
SHIPPED_FILES = sorted(p for p in PROBLEMS.glob("*.yaml") if not p.name.endswith(SCENE_SUFFIX))
DRIFTLESS = [p for p in SHIPPED_FILES if not _drifting(p)]
DRIFTING = [p for p in SHIPPED_FILES if _drifting(p)]

#: The shipped problems whose symbolic compile takes seconds (the size of their metrics, not
#: another code path: the cheaper problems use the same sections, forms and mechanics):
#: a test that runs over every shipped problem leaves them to the slow runs.
COSTLY_TO_COMPILE = ("cart_pole", "double_pendulum", "planar_quadrotor", "two_link_circular")


def slow_if_costly(names) -> list:
    """``names`` (problem names, or their files) as pytest params, those of
    :data:`COSTLY_TO_COMPILE` marked slow."""
    return [pytest.param(name, marks=pytest.mark.slow)
            if getattr(name, "stem", name) in COSTLY_TO_COMPILE else name for name in names]


#: A two-link benchmark small enough to solve in well under a second.
SMALL_ARM = """\
name: small_arm
state: [x, y, th1, th2]
constraints:
  holonomic:
    - cos(th1) + cos(th2) - x
    - sin(th1) + sin(th2) - y
metric: {k: 300}
start: {x: sqrt(2)/2, y: 1 - sqrt(2)/2, th1: pi/2, th2: -pi/4}
goal:  {x: sqrt(2)/2, y: 1 + sqrt(2)/2, th1: pi/2, th2: pi/4}
sketch:
  y: 1 - sqrt(2)/2 + sqrt(2)*t
  th2: -pi/4 + pi/2*t
solver: {points: 60, s_max: 1, snapshots: 6}
"""


@pytest.fixture(autouse=True)
def _restore_globals():
    """``run`` sets numpy's error state and ``warnings.showwarning`` for the process: put them
    back, so that a test of the command line leaves the rest of the suite as it found it."""
    import warnings

    import numpy as np

    errors, show = np.geterr(), warnings.showwarning
    yield
    np.seterr(**errors)
    warnings.showwarning = show


@pytest.fixture
def cwd(tmp_path, monkeypatch) -> Path:
    """A working folder inside tmp_path (so that cwd and tmp_path can both be searched)."""
    folder = tmp_path / "cwd"
    folder.mkdir()
    monkeypatch.chdir(folder)
    return folder


@pytest.fixture(scope="module")
def good_result(tmp_path_factory) -> Path:
    """A real result file of the unicycle (steady, 60 points), written once a module."""
    from motionsketch_cli.cli.app import run

    folder = tmp_path_factory.mktemp("good")
    problem = folder / "unicycle.yaml"
    problem.write_text((PROBLEMS / "unicycle_parallel_park.yaml").read_text())
    out = folder / "good.h5"
    assert run(["solve", str(problem), "-o", str(out), "-q", "--method", "steady",
                "--points", "60"]) == 0
    return out


@pytest.fixture
def small_arm(tmp_path: Path) -> Path:
    path = tmp_path / "small_arm.yaml"
    path.write_text(SMALL_ARM)
    return path


@pytest.fixture
def problems_dir() -> Path:
    return PROBLEMS


@pytest.fixture(autouse=True, scope="session")
def _private_compile_cache(tmp_path_factory):
    """Keep the tests' compile cache out of the user's ~/.cache: one folder for the whole run,
    shared by pytest-xdist's workers (the cache writes each entry whole, by a rename, so two
    workers compiling the same model at once both leave a good entry), so that each shipped
    model is compiled once a run, not once a worker."""
    import os

    from motionsketch_cli.spec.settings import CACHE_ENV

    base = tmp_path_factory.getbasetemp()
    folder = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "cache"
    folder.mkdir(exist_ok=True)
    old = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(folder)
    yield
    if old is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = old


@pytest.fixture(scope="session")
def model():
    """``model(name)``: the shipped problem ``name`` and its model, compiled once a run through
    the compile cache (:func:`io.cache.model_cached`, checked on the sketch as a solve checks
    it), so that a test about a stage does not pay a fresh symbolic compile."""
    from motionsketch_cli import load_problem
    from motionsketch_cli.io.cache import model_cached

    def get(name: str):
        problem = load_problem(PROBLEMS / f"{name}.yaml")
        return problem, model_cached(problem)

    return get


@pytest.fixture(scope="session")
def shipped(model):
    """``shipped(name, **options)``: a shipped problem solved once per session and options."""
    from motionsketch_cli import solve

    solved = {}

    def get(name: str, **options):
        key = (name, tuple(sorted(options.items())))
        if key not in solved:
            problem, built = model(name)
            solved[key] = solve(problem, model=built, **options)
        return solved[key]

    return get
