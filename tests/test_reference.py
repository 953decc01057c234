"""Every shipped problem keeps its numbers through refactors (tests/data/reference_numbers.json,
written by scripts/reference_numbers.py; first before the seams of issue 9 were cut).

To 1e-12 on the numeric platform they were recorded on (tests/data/reference_platform.json);
on another one (another processor's SIMD and BLAS kernels round differently) to what that
rounding becomes in the solvers (:data:`ACROSS`), measured between this AVX-512 machine and
the one of the first recording, and with numpy's AVX-512 kernels and OpenBLAS's own switched
off here (NPY_DISABLE_CPU_FEATURES, OPENBLAS_CORETYPE=Haswell): the steady solves to 6e-10,
the flows to 8e-7, the corrected errors (rounding level) to 2.3e-8 absolutely; two cases
further, :data:`ACROSS_CASE`.  The statuses exactly.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
from reference_numbers import numbers, platform_fingerprint  # noqa: E402

DATA = Path(__file__).parent / "data"
REFERENCE = json.loads((DATA / "reference_numbers.json").read_text())
SAME_PLATFORM = json.loads((DATA / "reference_platform.json").read_text()) == \
    platform_fingerprint()
#: Relative tolerance on another platform, by method (the corrected errors, at rounding
#: level, absolutely: 1e-7).
ACROSS = {"steady": 1e-8, "flow": 1e-5}
#: ... and where a case needs more: the car's flow is still moving at its s_max, so the
#: integrator's step sequence, which rounding changes, shows in its numbers (measured 1.1e-2,
#: max_admissibility); the Panda's plan touches its inflated sphere, where the barrier's
#: condition (1e8) carries rounding into the pure controls' final-state error (3.1e-4).
ACROSS_CASE = {"car_parking/flow": 5e-2, "panda_obstacle/steady": 3e-3}


@pytest.mark.parametrize("case", sorted(REFERENCE))
def test_a_shipped_problem_gives_its_recorded_numbers(case, shipped):
    name, method = case.split("/")
    # the recorded steady numbers are those of second-order differences on the points
    solution = (shipped(name) if method == "flow"
                else shipped(name, method=method, discretisation="differences"))
    want = REFERENCE[case]
    got = numbers(solution)  # as the script recorded them
    assert got["status"] == want["status"]
    rel = 1e-12 if SAME_PLATFORM else ACROSS_CASE.get(case, ACROSS[method])
    for key, value in want.items():
        if key != "status":
            # corrected errors sit at rounding level (1e-10 .. 1e-7): compare them absolutely
            if key == "final_state_error_corrected":
                tol = 1e-12 * max(abs(value), 1.0) if SAME_PLATFORM else 1e-7
            else:
                tol = rel * abs(value)
            assert got[key] == pytest.approx(value, rel=0, abs=max(tol, 1e-300)), key
