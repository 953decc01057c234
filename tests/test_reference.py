"""Every shipped problem keeps its numbers through refactors (tests/data/reference_numbers.json,
written by scripts/reference_numbers.py before the seams of issue 9 were cut)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_numbers.json").read_text())


@pytest.mark.parametrize("case", sorted(REFERENCE))
def test_a_shipped_problem_gives_its_recorded_numbers(case, shipped):
    name, method = case.split("/")
    # the recorded steady numbers are those of second-order differences on the points
    solution = (shipped(name) if method == "flow"
                else shipped(name, method=method, discretisation="differences"))
    want = REFERENCE[case]
    pure, corrected = solution.controls.errors, solution.corrected.errors
    got = {
        "status": str(solution.status),
        "final_state_error": pure.final_state_error,
        "final_state_error_corrected": corrected.final_state_error,
        "energy": pure.energy,
        "energy_corrected": corrected.energy,
        "max_admissibility": pure.max_admissibility,
        "length": pure.length,
        "max_mean_abs": float(pure.mean_abs.max()),
    }
    assert got["status"] == want["status"]
    for key, value in want.items():
        if key != "status":
            # corrected errors sit at rounding level (1e-10 .. 1e-7): compare them absolutely
            tol = 1e-12 * max(abs(value), 1.0) if "corrected" in key else 1e-12 * abs(value)
            assert got[key] == pytest.approx(value, rel=0, abs=max(tol, 1e-300)), key
