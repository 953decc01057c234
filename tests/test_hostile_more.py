"""Hostile and careless input, round three (issue 30's held-out kinds): regression tests.

Each case here broke a rule of docs/guarantees.md before its fix -- an internal error (exit 3,
a traceback) where bad input must be one line and exit 2, a refusal that came only after
minutes of work, a file read as something it is not -- and is now one line naming the file
(and the field) with exit 2:

* result files: HDF5 whose tables are damaged (``bad symbol table node signature``), numbers
  near the largest float that matplotlib cannot lay out (also in a sweep's summary.csv),
  more obstacles than a problem may have (each drawn: 3,000 took 22 s);
* output folders that cannot hold a file (``plot -o /proc/self/f.png``, ``sweep -o
  /proc/self/sw``), an unknown ``$MPLBACKEND``;
* robots: a URDF with no movable joint, a ``<mimic>`` joint (Pinocchio reads it as a joint of
  its own: the plan would move it freely), an inertia tensor no body has, a controllability
  failure that named ``vector_fields`` in a file without it;
* mechanics: a domain error in the potential refused before the symbolic geometry (27-37 s of
  sympy before), a mass matrix singular to rounding described as such;
* limits: more than 100 obstacles (300 discs compiled for 48 s), ``--workers`` beyond four a
  core (100,000 processes were started), ``$MSKETCH_MAX_MEMORY`` and ``$MSKETCH_NATIVE`` that
  say nothing the tool reads (silently ignored before).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from motionsketch_cli.cli.app import run

from .conftest import PROBLEMS

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


@pytest.fixture
def cwd(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path


def cli(capsys, *argv: object) -> tuple[int, str, str]:
    capsys.readouterr()
    code = run([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(out: str, err: str, *needles: str) -> str:
    """stderr is exactly one line holding every needle, and no traceback anywhere."""
    assert "Traceback" not in out + err and "internal error" not in err, err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"
    return err


def msketch(folder: Path, *argv: object, env: dict[str, str] | None = None
            ) -> subprocess.CompletedProcess:
    environ = {**os.environ, "MSKETCH_CACHE_DIR": str(folder / "cache"),
               "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
               **(env or {})}
    environ.pop("MSKETCH_DEBUG", None)
    return subprocess.run([PY, "-m", "motionsketch_cli", *map(str, argv)], cwd=folder,
                          env=environ, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """A small real result (the unicycle, steady on 20 points), written once a module."""
    out = tmp_path_factory.mktemp("more-good") / "good.h5"
    assert run(["solve", str(PROBLEMS / "unicycle_parallel_park.yaml"), "-o", str(out), "-q",
                "--method", "steady", "--points", "20"]) == 0
    return out


def _copy(good: Path, folder: Path, change=None) -> Path:
    bad = folder / "r.h5"
    shutil.copy(good, bad)
    if change is not None:
        with h5py.File(bad, "a") as f:
            change(f)
    return bad


# --------------------------------------------------------------------------- result files


@pytest.mark.parametrize("argv", [("report",), ("report", "--json"), ("plot", "-o", "f.png")])
def test_an_hdf5_file_with_damaged_tables_is_one_line(capsys, cwd, good, argv):
    data = _copy(good, cwd).read_bytes()
    assert b"SNOD" in data  # the symbol table nodes of the groups
    (cwd / "r.h5").write_bytes(data.replace(b"SNOD", b"XXXX"))
    code, out, err = cli(capsys, argv[0], "r.h5", *argv[1:])
    assert code == 2
    one_line(out, err, "r.h5", "cannot read as HDF5")


def test_report_dir_lists_a_damaged_file_as_a_row(capsys, cwd, good):
    (cwd / "r.h5").write_bytes(_copy(good, cwd).read_bytes().replace(b"SNOD", b"XXXX"))
    code, out, err = cli(capsys, "report", "--dir", ".")
    assert code == 0, err
    assert "r.h5" in out and err == ""


@pytest.mark.parametrize("values", [(1.7e308,), (1e308, -1e308)], ids=["max", "both signs"])
def test_plot_of_numbers_near_the_largest_float_is_one_line(capsys, cwd, good, values):
    def huge(f):
        path = f["path"][()]
        path[: len(values), 0] = values
        f["path"][...] = path

    _copy(good, cwd, huge)
    code, out, err = cli(capsys, "plot", "r.h5", "-o", "f.png")
    assert code == 2
    one_line(out, err, "r.h5", "cannot draw")
    assert not (cwd / "f.png").exists()


def test_plot_sweep_of_numbers_near_the_largest_float_is_one_line(capsys, cwd):
    (cwd / "sw").mkdir()
    (cwd / "sw" / "summary.csv").write_text(
        "metric.k,file,problem,final_state_error\n1e308,a,p,1e308\n-1e308,b,p,1e-320\n")
    code, out, err = cli(capsys, "plot", "--sweep", "sw", "-o", "f.png")
    assert code == 2
    one_line(out, err, "summary.csv", "cannot draw")


def test_a_result_with_more_obstacles_than_a_problem_may_have_is_refused(capsys, cwd, good):
    def crowd(f):
        group = f.require_group("obstacles")
        for i in range(101):
            group.create_group(str(i)).attrs.update(
                {"type": "circle", "coords": ["x", "y"], "center": [10.0 + i, 10.0],
                 "radius": 0.1, "margin": 0.0})

    _copy(good, cwd, crowd)
    for argv in (("report", "r.h5"), ("plot", "r.h5", "-o", "f.png")):
        code, out, err = cli(capsys, *argv)
        assert code == 2
        one_line(out, err, "r.h5", "101 obstacles", "100")


# ------------------------------------------------------------------------ output folders


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_plot_into_a_folder_that_holds_no_file_is_one_line(capsys, cwd, good):
    code, out, err = cli(capsys, "plot", good, "-o", "/proc/self/f.png")
    assert code == 2
    one_line(out, err, "/proc/self/f.png", "cannot write")


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_sweep_into_a_folder_that_cannot_be_made_is_refused_before_any_run(capsys, cwd,
                                                                          monkeypatch):
    from motionsketch_cli.sweep import engine

    def ran(*args, **kwargs):
        raise AssertionError("a run started")

    monkeypatch.setattr(engine, "run_sweep", ran)
    shutil.copy(PROBLEMS / "double_integrator.yaml", cwd / "p.yaml")
    code, out, err = cli(capsys, "sweep", "p.yaml", "--set", "metric.k=100", "--serial",
                         "-q", "-o", "/proc/self/sw")
    assert code == 2
    one_line(out, err, "/proc/self/sw", "cannot make")


@pytest.mark.slow  # a fresh interpreter: matplotlib reads $MPLBACKEND as it is imported
def test_an_unknown_mplbackend_does_not_stop_a_figure(tmp_path, good):
    done = msketch(tmp_path, "plot", good, "-o", "f.png", env={"MPLBACKEND": "nonexistent"})
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"


# ---------------------------------------------------------------------------------- robots

INERTIAL = ('<inertial><mass value="1"/><inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="{ixy}" '
            'ixz="0" iyz="0"/></inertial>')


def arm(extra: str = "", ixy: str = "0", mass_scale: str = "0.01") -> str:
    """Two revolute joints j0, j1 about x, links l0 (the base), l1, l2; ``extra`` inside j1."""
    inertial = INERTIAL.format(i=mass_scale, ixy=ixy)
    joint = ('<joint name="{j}" type="revolute"><parent link="{a}"/><child link="{b}"/>'
             '<origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="1 0 0"/>'
             '<limit lower="-1" upper="1" effort="1" velocity="1"/>{extra}</joint>')
    return ('<?xml version="1.0"?>\n<robot name="r">\n<link name="l0"/>\n'
            f'<link name="l1">{inertial}</link>\n<link name="l2">{inertial}</link>\n'
            + joint.format(j="j0", a="l0", b="l1", extra="") + "\n"
            + joint.format(j="j1", a="l1", b="l2", extra=extra) + "\n</robot>\n")


DYNAMICS = ("robot: {urdf: arm.urdf, dynamics: true}\nhorizon: 1\n"
            "start: {j0: 0, j1: 0, j0_dot: 0, j1_dot: 0}\n"
            "goal: {j0: 0.5, j1: 0, j0_dot: 0, j1_dot: 0}\n"
            "solver: {method: steady, points: 40}\n")


@pytest.fixture
def robot(cwd):
    pytest.importorskip("pinocchio")

    def write(urdf: str, problem: str = DYNAMICS) -> None:
        (cwd / "arm.urdf").write_text(urdf)
        (cwd / "p.yaml").write_text(problem)

    return write


def test_a_robot_without_a_movable_joint_is_one_line(capsys, robot):
    robot('<robot name="r"><link name="b"/></robot>',
          "robot: {urdf: arm.urdf}\ntasks: [{frame: b, point: fixed}]\nstart: []\ngoal: []\n")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    one_line(out, err, "p.yaml:1: `robot`", "no movable joint")


def test_a_robot_with_every_joint_locked_is_one_line(capsys, robot):
    robot(arm(), "robot: {urdf: arm.urdf, locked: {j0: 0, j1: 0}}\n"
          "tasks: [{frame: l2, point: fixed}]\nstart: []\ngoal: []\n")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    one_line(out, err, "`robot`", "no movable joint")


def test_a_mimic_joint_is_refused_naming_it(capsys, robot):
    robot(arm(extra='<mimic joint="j0" multiplier="2" offset="0"/>'))
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    one_line(out, err, "`robot.urdf`", "arm.urdf", "joint `j1`", "mimic", "robot.locked")


def test_a_locked_mimic_joint_is_accepted(capsys, robot):
    robot(arm(extra='<mimic joint="j0"/>'), DYNAMICS.replace(
        "dynamics: true}", "dynamics: true, locked: {j1: 0}}").replace(
        ", j1: 0, j0_dot: 0, j1_dot: 0", ", j0_dot: 0"))
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 0, err


def test_an_inertia_tensor_no_body_has_is_refused(capsys, robot):
    # positive diagonal, so M about the joints' x axes stays positive definite: only the
    # tensor itself tells (its eigenvalues 0.01 +- 5)
    robot(arm(ixy="5"))
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    one_line(out, err, "`robot.urdf`", "link `l1`", "inertia tensor", "positive semidefinite")


def test_an_uncontrollable_robot_names_a_field_its_file_has(capsys, robot):
    robot(arm(mass_scale="1e-300").replace('<mass value="1"/>', '<mass value="1e-300"/>'))
    code, out, err = cli(capsys, "solve", "p.yaml", "-q", "-o", "o.h5")
    assert code == 2
    line = one_line(out, err, "p.yaml")
    assert "vector_fields" not in line and "constraints" not in line, line


# ------------------------------------------------------------------------------- mechanics

MECHANICS = """\
state: [q1, q2, q1_dot, q2_dot]
mechanics:
  mass_matrix: MASS
  potential: POTENTIAL
  actuated: [q1, q2]
horizon: 1
start: {q1: -1, q2: 0, q1_dot: 0, q2_dot: 0}
goal: {q1: 1, q2: 0, q1_dot: 0, q2_dot: 0}
solver: {method: steady, points: 40}
"""


def mechanics(mass: str = "[[1, 0], [0, 1]]", potential: str = "0") -> str:
    return MECHANICS.replace("MASS", mass).replace("POTENTIAL", potential)


@pytest.mark.parametrize("potential, needle", [("sqrt(q1)", "not smooth"),
                                               ("asin(2*q1)", "not smooth"),
                                               ("log(q1 + 1)", "undefined")])
def test_a_domain_error_in_the_potential_is_refused_before_the_geometry(capsys, cwd,
                                                                        monkeypatch,
                                                                        potential, needle):
    from motionsketch_cli.backends.symbolic import compile as symbolic

    def built(*args, **kwargs):
        raise AssertionError("the geometry was built (tens of seconds of sympy)")

    monkeypatch.setattr(symbolic, "build_geometry", built)
    (cwd / "p.yaml").write_text(mechanics(potential=potential))
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    one_line(out, err, "p.yaml:4: `mechanics.potential`", needle, "on the sketch")


def test_a_mass_matrix_singular_to_rounding_is_said_to_be(capsys, cwd):
    (cwd / "p.yaml").write_text(mechanics(mass="[[1e300, 0], [0, 1]]"))
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    one_line(out, err, "`mechanics.mass_matrix`", "singular to rounding")


# ---------------------------------------------------------------------------------- limits

UNICYCLE = (PROBLEMS / "unicycle_obstacle.yaml").read_text()
DISC = "  - {type: circle, coords: [x, y], center: [1, 0], radius: 0.3, margin: 0.05}\n"


def test_more_than_a_hundred_obstacles_are_refused_before_the_compile(capsys, cwd,
                                                                     monkeypatch):
    from motionsketch_cli.backends.symbolic import compile as symbolic

    def built(*args, **kwargs):
        raise AssertionError("the barrier's geometry was built (minutes of sympy)")

    monkeypatch.setattr(symbolic, "build_geometry", built)
    discs = "".join(f"  - {{type: circle, coords: [x, y], center: [{10 + i}, 10], "
                    "radius: 0.3}\n" for i in range(101))
    (cwd / "p.yaml").write_text(UNICYCLE.replace(DISC, discs))
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    one_line(out, err, "p.yaml:16: `obstacles`", "101 obstacles", "100")


def test_sweep_workers_beyond_four_a_core_are_refused(capsys, cwd, monkeypatch):
    from motionsketch_cli.sweep import engine

    def ran(*args, **kwargs):
        raise AssertionError("the sweep started its workers")

    monkeypatch.setattr(engine, "run_sweep", ran)
    shutil.copy(PROBLEMS / "double_integrator.yaml", cwd / "p.yaml")
    code, out, err = cli(capsys, "sweep", "p.yaml", "--set", "metric.k=100", "-q",
                         "--workers", "100000", "-o", "sw")
    assert code == 2
    one_line(out, err, "`--workers`", "100000")
    assert not (cwd / "sw").exists()


@pytest.mark.parametrize("value", ["garbage", "-1", "nan", "inf", "2GB"])
def test_a_memory_limit_in_the_environment_that_is_no_number_is_one_line(capsys, cwd,
                                                                         monkeypatch, value):
    monkeypatch.setenv("MSKETCH_MAX_MEMORY", value)
    shutil.copy(PROBLEMS / "double_integrator.yaml", cwd / "p.yaml")
    code, out, err = cli(capsys, "solve", "p.yaml", "-q", "-o", "o.h5")
    assert code == 2
    one_line(out, err, "$MSKETCH_MAX_MEMORY", value)
    assert not (cwd / "o.h5").exists()


def test_msketch_native_says_on_or_off_or_is_refused(capsys, cwd, monkeypatch):
    from motionsketch_cli.spec.settings import native_options

    for off in ("0", "off", "false", "No"):
        monkeypatch.setenv("MSKETCH_NATIVE", off)
        assert not native_options().enabled
    for on in ("1", "", "on", "yes"):
        monkeypatch.setenv("MSKETCH_NATIVE", on)
        assert native_options().enabled
    monkeypatch.setenv("MSKETCH_NATIVE", "garbage")
    shutil.copy(PROBLEMS / "double_integrator.yaml", cwd / "p.yaml")
    code, out, err = cli(capsys, "solve", "p.yaml", "-q", "-o", "o.h5")
    assert code == 2
    one_line(out, err, "$MSKETCH_NATIVE", "garbage")
