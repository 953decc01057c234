"""Robots, mechanics and sweeps as untrusted input (issue 30): regression tests.

What this file guards, as tests/test_hostile.py does for problem files:

* a URDF is checked before Pinocchio builds it (backends/pinocchio/urdf.py): too many links
  or joints (a 30,000-link chain segfaulted in urdfdom, 2,000 joints were built before the
  states' limit), inverted joint limits, a joint that moves no mass under ``dynamics:
  true``, each one line naming the problem file, ``robot.urdf``, the URDF's line and the
  element; urdfdom's own diagnostics never reach the terminal;
* a mechanical system's errors name the fields the file has (``mechanics.mass_matrix``,
  ``mechanics.kinetic``, ``mechanics.potential``), never ``constraints`` or
  ``vector_fields``;
* a sweep's scheduler address is checked at once, a silent or garbage "scheduler" is refused
  within a bounded time and memory, ``tls://`` without its configuration is one line;
* a ``--grid`` file goes through the one YAML reader (its alias and depth limits).

URDFs are generated in tmp_path; network tests serve 127.0.0.1 from threads with bounded
timeouts, so that a regression fails instead of hanging.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from motionsketch_cli.cli.app import run  # noqa: E402

from .conftest import SMALL_ARM  # noqa: E402
from .helpers import assert_one_line, cli  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable

INERTIAL = ('<inertial><mass value="{mass}"/><inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" '
            'ixz="0" iyz="0"/></inertial>')


def chain(n: int, *, kind: str = "revolute", mass: str = "1", inertia: str = "0.01",
          limits: str = 'lower="-1" upper="1"', compact: bool = False) -> str:
    """A URDF of n joints in a chain, links l0 (the base) .. ln, joints j0 .. j(n-1)."""
    if compact:  # the smallest text a link and a joint can take (the size limits' tests)
        return ('<robot name="r"><link name="l0"/>' + "".join(
            f'<link name="l{i + 1}"/><joint name="j{i}" type="fixed"><parent link="l{i}"/>'
            f'<child link="l{i + 1}"/></joint>' for i in range(n)) + "</robot>")
    lines = ['<?xml version="1.0"?>', '<robot name="r">', '  <link name="l0"/>']
    for i in range(n):
        limit = f'<limit {limits} effort="1" velocity="1"/>' if kind != "fixed" else ""
        lines += [f'  <link name="l{i + 1}">{INERTIAL.format(mass=mass, i=inertia)}</link>',
                  f'  <joint name="j{i}" type="{kind}">',
                  f'    <parent link="l{i}"/><child link="l{i + 1}"/>',
                  '    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="1 0 0"/>',
                  f'    {limit}', "  </joint>"]
    return "\n".join(lines + ["</robot>", ""])


def dynamics_problem(urdf: str = "arm.urdf", n: int = 2, extra: str = "") -> str:
    """A rest-to-rest problem on the URDF's joints j0 .. j(n-1) with their dynamics."""
    joints = [f"j{i}" for i in range(n)]
    zero = ", ".join(f"{j}: 0" for j in joints + [f"{j}_dot" for j in joints])
    goal = zero.replace("j0: 0", "j0: 0.5", 1)
    return (f"robot: {{urdf: {urdf}, dynamics: true{extra}}}\nhorizon: 1\n"
            f"start: {{{zero}}}\ngoal: {{{goal}}}\n"
            "solver: {method: steady, points: 40}\n")


def write(folder: Path, text: str, name: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def subprocess_env(tmp_path: Path) -> dict[str, str]:
    """The worktree's package first on the path (an editable install may point elsewhere)."""
    env = {**os.environ, "MSKETCH_CACHE_DIR": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("MSKETCH_DEBUG", None)
    return env


def msketch(tmp_path: Path, *argv: object, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "motionsketch_cli", *map(str, argv)], cwd=tmp_path,
                          env=subprocess_env(tmp_path), capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module", autouse=True)
def _warm():
    """Import sympy and the package's loaders once, so that time limits measure refusals."""
    import sympy  # noqa: F401

    import motionsketch_cli.io.cache  # noqa: F401
    import motionsketch_cli.pipeline  # noqa: F401
    import motionsketch_cli.sweep.engine  # noqa: F401
    import motionsketch_cli.sweep.plan  # noqa: F401


@pytest.fixture
def cwd(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MSKETCH_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path


@pytest.fixture
def no_build(monkeypatch):
    """Pinocchio's URDF builders replaced by a failure: a test of a refusal *before* the build
    then fails instead of segfaulting or allocating."""
    import pinocchio

    def built(*args, **kwargs):
        raise AssertionError("the URDF reached Pinocchio's builder")

    for name in ("buildModelFromXML", "buildModelFromUrdf"):
        monkeypatch.setattr(pinocchio, name, built)


# ------------------------------------------------------------------ 1. URDF sizes


def test_a_urdf_of_a_thousand_links_is_refused_before_pinocchio_builds_it(capsys, cwd,
                                                                          no_build):
    write(cwd, chain(5000, compact=True), "arm.urdf")  # 5,000 segfaulted in urdfdom
    write(cwd, dynamics_problem(), "p.yaml")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    line = assert_one_line(out, err, "p.yaml:1: `robot.urdf`", "arm.urdf", "links")
    assert "500" in line


@pytest.mark.slow
def test_a_30000_link_urdf_is_one_line_not_a_segfault(tmp_path):
    write(tmp_path, chain(30_000, compact=True), "arm.urdf")
    write(tmp_path, dynamics_problem(), "p.yaml")
    proc = msketch(tmp_path, "check", "p.yaml")
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-400:])
    assert_one_line(proc.stdout, proc.stderr, "p.yaml:1: `robot.urdf`", "arm.urdf")


def test_a_2000_joint_urdf_is_refused_before_it_is_built(capsys, cwd, no_build):
    write(cwd, chain(2000), "arm.urdf")
    write(cwd, dynamics_problem(), "p.yaml")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    assert_one_line(out, err, "p.yaml:1: `robot.urdf`", "arm.urdf")


def test_more_movable_joints_than_states_are_refused_before_the_build(capsys, cwd, no_build):
    write(cwd, chain(60), "arm.urdf")  # under the link limit, over the 40 states
    write(cwd, dynamics_problem(), "p.yaml")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    assert_one_line(out, err, "p.yaml:1: `robot`", "arm.urdf", "60 movable joints", "40")


def test_locked_joints_count_off_the_states_limit(capsys, cwd):
    write(cwd, chain(42), "arm.urdf")
    zeros = "[" + ", ".join(["0"] * 40) + "]"
    write(cwd, "robot: {urdf: arm.urdf, locked: {j40: 0, j41: 0}}\n"
          "tasks: [{frame: l42, point: fixed}]\n"
          f"start: {zeros}\ngoal: {zeros}\n", "p.yaml")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert "movable joints" not in err  # 40 states: past the count, refused for the goal
    assert_one_line(out, err, "p.yaml:")


# ------------------------------------------------------------ 2. inverted joint limits


@pytest.mark.parametrize("kind", ["revolute", "prismatic"])
def test_inverted_joint_limits_are_refused_naming_the_joint(capsys, cwd, kind):
    write(cwd, chain(2, kind=kind, limits='lower="1" upper="-1"'), "arm.urdf")
    write(cwd, dynamics_problem(), "p.yaml")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    assert_one_line(out, err, "p.yaml:1: `robot.urdf`", "arm.urdf", "line 5", "joint `j0`",
                    "inverted")


# ------------------------------------------------------------------- 3. zero mass


def test_a_joint_that_moves_no_mass_is_one_line_naming_the_link(capsys, cwd):
    text = chain(2).replace(INERTIAL.format(mass=1, i=0.01),
                            INERTIAL.format(mass=0, i=0), 2)  # l1 and l2: nothing moves
    write(cwd, text, "arm.urdf")
    write(cwd, dynamics_problem(), "p.yaml")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    assert "LinAlgError" not in err
    assert_one_line(out, err, "p.yaml:1: `robot.urdf`", "arm.urdf", "link `l1`", "mass")


def test_a_massless_link_that_carries_a_mass_is_accepted(capsys, cwd):
    text = chain(2).replace(INERTIAL.format(mass=1, i=0.01), INERTIAL.format(mass=0, i=0), 1)
    write(cwd, text, "arm.urdf")
    write(cwd, dynamics_problem(), "p.yaml")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 0, err


# ------------------------------------------------------- 4. urdfdom's own diagnostics


def test_urdfdom_prints_nothing_of_its_own(capfd, cwd):
    # the limit lacks `effort`, which urdfdom refuses (and explains on its stderr)
    write(cwd, chain(2).replace(' effort="1" velocity="1"', ""), "arm.urdf")
    write(cwd, dynamics_problem(), "p.yaml")
    capfd.readouterr()
    code = run(["check", "p.yaml"])
    out, err = capfd.readouterr()
    assert code == 2
    line = assert_one_line(out, err, "p.yaml:1: `robot.urdf`", "arm.urdf")
    assert "effort" in line  # urdfdom's reason, inside motionsketch's line
    assert "model.cpp" not in err


@pytest.mark.parametrize("damage, needle", [
    (('<parent link="l0"/>', '<parent link="nowhere"/>'), "`nowhere` is not a link"),
    (('<joint name="j1"', '<joint name="j0"'), "defined twice"),
    (('rpy="0 0 0"', 'rpy="0 nan 0"'), "finite"),
    (('type="revolute"', 'type="hinge"'), "type `hinge`"),
    (("<robot", '<!DOCTYPE r [<!ENTITY a "aa">]><robot'), "DOCTYPE"),
    (("</robot>", ""), "well-formed"),
])
def test_a_bad_urdf_is_refused_before_urdfdom_sees_it(capfd, cwd, no_build, damage, needle):
    write(cwd, chain(2).replace(*damage, 1), "arm.urdf")
    write(cwd, dynamics_problem(), "p.yaml")
    capfd.readouterr()
    code = run(["check", "p.yaml"])
    out, err = capfd.readouterr()
    assert code == 2
    assert_one_line(out, err, "p.yaml:1: `robot.urdf`", "arm.urdf", needle)


# ------------------------------------------- 5. mechanics errors name the file's fields


MECHANICS = """\
name: mech
state: [q1, q2, q1_dot, q2_dot]
mechanics:
  MASS
  potential: POTENTIAL
  actuated: [q1, q2]
horizon: 2
metric: {k: 1000}
start: {q1: 0, q2: 0, q1_dot: 0, q2_dot: 0}
goal: {q1: 1, q2: 0, q1_dot: 0, q2_dot: 0}
solver: {method: steady, points: 40}
"""


def mechanics(mass: str = "mass_matrix: [[1, 0], [0, 1]]", potential: str = "0") -> str:
    return MECHANICS.replace("MASS", mass).replace("POTENTIAL", potential)


@pytest.mark.parametrize("mass, field", [
    ("mass_matrix: [[1, 0], [0, 0]]", "mechanics.mass_matrix"),
    ("kinetic: 0.5*q1_dot**2", "mechanics.kinetic"),
])
def test_a_singular_mass_matrix_names_the_field_the_file_has(capsys, cwd, mass, field):
    write(cwd, mechanics(mass), "p.yaml")
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    assert_one_line(out, err, f"p.yaml:4: `{field}`", "singular")
    assert "constraints" not in err and "vector_fields" not in err


def test_a_mass_matrix_singular_on_the_sketch_names_the_mass_matrix(capsys, cwd):
    write(cwd, mechanics("mass_matrix: [[1, 0], [0, 1 - q1]]"), "p.yaml")  # 0 at the goal
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    assert_one_line(out, err, "p.yaml:4: `mechanics.mass_matrix`")
    assert "constraints" not in err and "vector_fields" not in err


def test_log_of_zero_in_the_potential_names_the_potential(capsys, cwd):
    write(cwd, mechanics(potential="log(q1)"), "p.yaml")  # q1 = 0 at the start
    code, out, err = cli(capsys, "check", "p.yaml")
    assert code == 2
    assert_one_line(out, err, "p.yaml:5: `mechanics.potential`", "log(q1)")
    assert "constraints" not in err and "vector_fields" not in err


# ------------------------------------------------------------------ 6. sweeps on Dask


class Server:
    """A TCP server on 127.0.0.1 in a thread: each connection accepted gets ``answer`` (bytes,
    or None to stay silent) and is held open until the server closes."""

    def __init__(self, answer: bytes | None) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.answer, self.conns, self.stop = answer, [], threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(conn)
            if self.answer is not None:
                try:
                    conn.sendall(self.answer)
                except OSError:
                    pass

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        for conn in self.conns:
            conn.close()
        self.sock.close()


def bounded(capsys, seconds: float, *argv: object) -> tuple[int, str, str, float]:
    """``cli`` in a thread, given ``seconds``: a hang fails the test instead of the suite."""
    outcome: dict = {}

    def target() -> None:
        outcome["result"] = cli(capsys, *argv)

    start = time.perf_counter()
    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), f"msketch {' '.join(map(str, argv))} still runs after {seconds} s"
    return (*outcome["result"], time.perf_counter() - start)


@pytest.fixture
def arm(cwd) -> Path:
    return write(cwd, SMALL_ARM, "arm.yaml")


SWEEP = ("sweep", "arm.yaml", "--set", "metric.k=100,200", "-o", "out", "-q")


@pytest.mark.parametrize("answer, needle", [
    pytest.param(None, "said nothing", id="silent", marks=pytest.mark.slow),  # waits 1 s
    pytest.param(b"\xff" * 8 + os.urandom(56), "bytes", id="garbage")])
def test_a_scheduler_that_is_not_one_is_refused_in_bounded_time(capsys, arm, monkeypatch,
                                                                answer, needle):
    pytest.importorskip("distributed")
    from motionsketch_cli.sweep import engine

    monkeypatch.setattr(engine, "HANDSHAKE_S", 1.0)
    server = Server(answer)
    try:
        code, out, err, wall = bounded(capsys, 30, *SWEEP, "--scheduler",
                                       f"tcp://127.0.0.1:{server.port}")
    finally:
        server.close()
    assert code == 2
    assert_one_line(out, err, "`--scheduler`", f"127.0.0.1:{server.port}", needle)
    assert wall < 10


@pytest.mark.parametrize("address, needle", [("tcp://127.0.0.1:70000", "65535"),
                                             ("tcp://127.0.0.1:0", "65535"),
                                             ("tls://127.0.0.1:8786", "TLS configuration"),
                                             ("ftp://127.0.0.1:8786", "not a scheduler")])
def test_a_bad_scheduler_address_is_refused_at_once(capsys, arm, address, needle):
    code, out, err, wall = bounded(capsys, 30, *SWEEP, "--scheduler", address)
    assert code == 2
    assert_one_line(out, err, "`--scheduler`", needle)
    assert wall < 5  # a port over 65535 took 12-19 s
    assert not (arm.parent / "out").exists()


# -------------------------------------------------------------- 7. --grid files


def test_a_grid_alias_bomb_is_refused_quickly(capsys, arm):
    bomb = "a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10))
    write(arm.parent, bomb + "metric.k: *a9\n", "grid.yaml")
    code, out, err, wall = bounded(capsys, 30, "sweep", "arm.yaml", "--grid", "grid.yaml",
                                   "-o", "out", "--serial", "-q")
    assert code == 2
    assert_one_line(out, err, "grid.yaml", "alias")
    assert wall < 5


def test_a_deeply_nested_grid_is_refused_quickly(capsys, arm):
    write(arm.parent, "metric.k: " + "[" * 5000 + "]" * 5000 + "\n", "grid.yaml")
    code, out, err, wall = bounded(capsys, 30, "sweep", "arm.yaml", "--grid", "grid.yaml",
                                   "-o", "out", "--serial", "-q")
    assert code == 2
    assert_one_line(out, err, "grid.yaml", "nested")
    assert "RecursionError" not in err
    assert wall < 5
