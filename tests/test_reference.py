"""Every shipped problem keeps its numbers through refactors (tests/data/reference_numbers.json,
written by scripts/reference_numbers.py before the seams of issue 9 were cut)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
from reference_numbers import numbers  # noqa: E402

REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_numbers.json").read_text())


@pytest.mark.parametrize("case", sorted(REFERENCE))
def test_a_shipped_problem_gives_its_recorded_numbers(case, shipped):
    name, method = case.split("/")
    # the recorded steady numbers are those of second-order differences on the points
    solution = (shipped(name) if method == "flow"
                else shipped(name, method=method, discretisation="differences"))
    want = REFERENCE[case]
    got = numbers(solution)  # as the script recorded them
    assert got["status"] == want["status"]
    for key, value in want.items():
        if key != "status":
            # corrected errors sit at rounding level (1e-10 .. 1e-7): compare them absolutely
            tol = 1e-12 * max(abs(value), 1.0) if "corrected" in key else 1e-12 * abs(value)
            assert got[key] == pytest.approx(value, rel=0, abs=max(tol, 1e-300)), key
