"""A fuzzer over URDF text (issue 30): a small arm's URDF mutated -- attributes dropped,
numbers swapped for nan, inf, negatives and huge ones, the text truncated, names duplicated,
elements injected -- and loaded as a robot problem with its dynamics.  Every load is a
problem or the project's one-line error (a ProblemError whose text is one line naming the
problem file); never another exception, never a crash.

A crash of urdfdom or Pinocchio would take the test process with it; the URDF checks
(backends/pinocchio/urdf.py) exist so that it cannot, and this test holds them to it
in-process (a segfault fails the run loudly).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from motionsketch_cli.errors import ProblemError  # noqa: E402
from motionsketch_cli.load import problem_from_text  # noqa: E402

from .test_hostile_robots import chain, dynamics_problem  # noqa: E402

BASE = chain(3)
NUMBER = re.compile(r'(?<=")-?[0-9.]+(?: -?[0-9.]+)*(?=")')
ATTRIBUTE = re.compile(r' [a-z]+="[^"]*"')
ELEMENT = re.compile(r"<(link|joint|inertial|limit|origin|axis|parent|child|mass)\b[^>]*/?>")
STRANGE = ["nan", "inf", "-inf", "-1", "-1e300", "1e300", "0", "1e-320", "", "x", "1 2",
           "0 0 nan", "1e999 0 0", "-0"]
INJECTED = ['<link name="l1"/>', '<joint name="j0" type="fixed"><parent link="l0"/>'
            '<child link="l3"/></joint>', '<joint name="jx" type="revolute"><parent '
            'link="l3"/><child link="l0"/></joint>', "<!DOCTYPE r>", "&amp;", "&x;",
            '<inertial><mass value="-3"/></inertial>', "<robot>", "</link>",
            '<limit lower="2" upper="1" effort="1" velocity="1"/>',
            '<joint name="jf" type="floating"><parent link="l3"/><child link="l9"/></joint>'
            '<link name="l9"/>', "\x00", "<![CDATA[x]]>", "<?pi x?>"]


@st.composite
def mutated(draw) -> str:
    text = BASE
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["number", "drop", "truncate", "duplicate", "inject",
                                     "delete"]))
        if kind == "number":
            spots = list(NUMBER.finditer(text))
            if spots:
                m = spots[draw(st.integers(0, len(spots) - 1))]
                text = text[:m.start()] + draw(st.sampled_from(STRANGE)) + text[m.end():]
        elif kind == "drop":
            spots = list(ATTRIBUTE.finditer(text))
            if spots:
                m = spots[draw(st.integers(0, len(spots) - 1))]
                text = text[:m.start()] + text[m.end():]
        elif kind == "truncate":
            text = text[:draw(st.integers(0, len(text)))]
        elif kind == "duplicate":
            names = re.findall(r'name="(l\d|j\d)"', text)
            if len(names) >= 2:
                a, b = draw(st.sampled_from(names)), draw(st.sampled_from(names))
                text = text.replace(f'name="{a}"', f'name="{b}"', 1)
        elif kind == "inject":
            spots = [m.end() for m in ELEMENT.finditer(text)] or [0]
            at = spots[draw(st.integers(0, len(spots) - 1))]
            text = text[:at] + draw(st.sampled_from(INJECTED)) + text[at:]
        else:
            spots = list(ELEMENT.finditer(text))
            if spots:
                m = spots[draw(st.integers(0, len(spots) - 1))]
                text = text[:m.start()] + text[m.end():]
    return text


@pytest.mark.slow  # 150 examples, 5-9 s
@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(urdf=mutated())
def test_a_mutated_urdf_loads_or_is_one_line(tmp_path, capfd, urdf):
    (tmp_path / "arm.urdf").write_text(urdf, encoding="utf-8")
    source = str(tmp_path / "p.yaml")
    capfd.readouterr()
    try:
        problem = problem_from_text(dynamics_problem(n=3), source)
    except ProblemError as exc:
        text = str(exc)
        assert "\n" not in text and text.startswith(source), text
        return
    finally:  # urdfdom's diagnostics never reach the terminal
        assert capfd.readouterr().err == ""
    kin = problem.system.kinematics
    assert problem.n == 6 and kin.model.nq == 3
    assert (kin.lower <= kin.upper).all()  # inverted limits are refused, not "continuous"
    assert all(np.isfinite(inertia.toDynamicParameters()).all()
               for inertia in kin.model.inertias)
    assert np.isfinite(np.array(kin.model.jointPlacements[1].homogeneous)).all()
