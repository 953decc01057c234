"""Shared fixtures: the shipped problems and a small, fast problem to solve end to end."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"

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


@pytest.fixture
def small_arm(tmp_path: Path) -> Path:
    path = tmp_path / "small_arm.yaml"
    path.write_text(SMALL_ARM)
    return path


@pytest.fixture
def problems_dir() -> Path:
    return PROBLEMS
