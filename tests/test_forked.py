"""Calls in a forked child (:mod:`forked`): the value and the exception come back (a located
ProblemError whole, one that cannot be pickled as its text), the child's side effects stay
in the child, an interruption ends the child; the ``msketch`` command's own process calls in
place and a child forked from it does not; a planner's sketch is the same in a long-lived
process whatever it planned before, and the same as the ``msketch`` command's own."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from motionsketch_cli import forked
from motionsketch_cli.errors import ProblemError

pytestmark = pytest.mark.skipif(not forked.FORKS, reason="not Linux: calls in place")

COUNTER: list[int] = []


def _add(a, b):
    COUNTER.append(1)
    return {"sum": a + b, "pid": os.getpid(), "array": np.arange(3.0) * a}


def _located():
    raise ProblemError("`goal` lies inside", source="p.yaml", field="goal", line=4)


class _Odd(Exception):
    def __init__(self, a, b):  # pickles, but cannot be rebuilt from its args
        super().__init__(f"{a}-{b}")


def _odd():
    raise _Odd(1, 2)


def test_the_value_comes_back_and_the_side_effects_stay_in_the_child(monkeypatch):
    monkeypatch.setattr(forked, "_once", [])
    COUNTER.clear()
    out = forked.call(_add, 2, 3)
    assert out["sum"] == 5 and out["pid"] != os.getpid()
    np.testing.assert_array_equal(out["array"], [0.0, 2.0, 4.0])
    assert COUNTER == []  # appended in the child alone


def test_exceptions_come_back_located_or_as_their_text(monkeypatch):
    monkeypatch.setattr(forked, "_once", [])
    with pytest.raises(ProblemError) as info:
        forked.call(_located)
    assert (info.value.source, info.value.field, info.value.line) == ("p.yaml", "goal", 4)
    with pytest.raises((RuntimeError, _Odd), match="1-2"):
        forked.call(_odd)


def test_the_commands_own_process_calls_in_place_and_its_children_do_not(monkeypatch):
    monkeypatch.setattr(forked, "_once", [])
    assert not forked.in_place()
    forked.run_once()
    assert forked.in_place()
    COUNTER.clear()
    assert forked.call(_add, 1, 1)["pid"] == os.getpid() and COUNTER == [1]
    monkeypatch.setattr(forked, "_once", [os.getpid() + 1])  # as seen from a forked child
    assert not forked.in_place()


def _sleep():
    time.sleep(30)


def _killed():
    os.kill(os.getpid(), 9)


def test_a_child_killed_is_a_child_error(monkeypatch):
    monkeypatch.setattr(forked, "_once", [])
    with pytest.raises(forked.ChildError, match="signal 9 without an answer"):
        forked.call(_killed)


def test_an_interruption_ends_the_child(monkeypatch):
    import signal

    monkeypatch.setattr(forked, "_once", [])
    begin = time.perf_counter()
    previous = signal.signal(signal.SIGALRM, lambda *_: (_ for _ in ()).throw(
        KeyboardInterrupt()))
    signal.setitimer(signal.ITIMER_REAL, 0.5)
    try:
        with pytest.raises(KeyboardInterrupt):
            forked.call(_sleep)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert time.perf_counter() - begin < 10
    with pytest.raises(ChildProcessError):
        os.waitpid(-1, os.WNOHANG)  # no child left behind


PROBLEM = """name: panda_post
robot: {model: panda, locked: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}}
start: [-1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
goal: [1.2, -0.3, 0, -2.0, 0, 1.8, 0.785]
obstacles:
  - {type: box, center: [0.5, 0.0, CENTER], size: [0.06, 0.06, 0.8]}
metric: {barrier: {form: distance}}
"""


@pytest.mark.slow
def test_a_plan_is_the_same_whatever_the_process_planned_before(tmp_path, monkeypatch):
    pytest.importorskip("pinocchio")
    pytest.importorskip("example_robot_data")
    pytest.importorskip("ompl")
    import h5py

    from motionsketch_cli.cli.app import run

    monkeypatch.setattr(forked, "_once", [])
    files = {}
    for name, center in (("a", "0.4"), ("b", "0.35"), ("a2", "0.4")):
        path = tmp_path / f"{name}.yaml"
        path.write_text(PROBLEM.replace("CENTER", center))
        assert run(["solve", str(path), "-o", str(tmp_path / f"{name}.h5"), "-q"]) == 0
        with h5py.File(tmp_path / f"{name}.h5") as f:
            files[name] = f["sketch/waypoints"][()]
    np.testing.assert_array_equal(files["a"], files["a2"])  # b planned in between
    # the msketch command's own process plans in place: the same waypoints
    subprocess.run([sys.executable, "-m", "motionsketch_cli", "solve", str(tmp_path / "a.yaml"),
                    "-o", str(tmp_path / "own.h5"), "-q"], check=True, timeout=300)
    with h5py.File(tmp_path / "own.h5") as f:
        np.testing.assert_array_equal(f["sketch/waypoints"][()], files["a"])
