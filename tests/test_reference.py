"""Every shipped problem keeps its numbers through refactors (tests/data/reference_numbers.json,
written by scripts/reference_numbers.py; first before the seams of issue 9 were cut).

One rule on every platform.  What decides a solve's last bits -- the BLAS kernel OpenBLAS picks
at run time, numpy's SIMD kernels, the C compiler (and whether it contracts into FMAs) or the
numpy path, Pinocchio's version -- is mostly invisible to a platform fingerprint: on the
recording machine itself ``OPENBLAS_CORETYPE=Sandybridge`` moves panda_obstacle/steady's pure
final-state error by 2.2e-5 relative.  So each case and number is compared to its own
tolerance, ``tests/data/reference_tolerances.json``, derived by
``scripts/reference_numbers.py --spread`` from a measurement (``reference_spread.json``): every
case solved again under each OpenBLAS kernel this processor runs, numpy's baseline SIMD, the
numpy path instead of the native terms, the native terms compiled with FMA contraction, all
of these at once, and metric.k changed by 1e-12 relative (the case's own amplification of a
perturbation of all its terms).  The tolerance is

    max(SAFETY x largest deviation from the recorded number over those views, floor)

with SAFETY = 100: leaving each view out in turn, the others' tolerance misses it at 10x (the
worst by 29x: the Panda's plan touching its inflated sphere, where the barrier's condition is
1e8) and at 30x no longer, so 100x leaves 3.4x over the worst seen.  The floor is what the
method guarantees at best: Newton stops at a relative step of 1e-11, so 1e-10 relative on a
steady solve's energies and length and 1e-8 on its residuals (the miss, the admissibility
residual, the mean distance: small differences of O(1) values of the curve); a flow is an
adaptive BDF integration at rtol 1e-6 whose step sequence shifts with rounding, so 1e-6; the
corrected final-state error sits at rounding level (1e-14 .. 1e-7) and is compared absolutely,
floored at 1e-10 (the followed path's DOP853 rtol).  The statuses compare exactly.  The data
files carry each tolerance's spread, the view that gave it and the reasons.

A real change must still fail: the tolerances are checked here against the issue's examples
(a steady solve's energy moving by 1e-6, a flow's numbers by 1e-3).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
from reference_numbers import numbers, numbers_digest  # noqa: E402

DATA = Path(__file__).parent / "data"
REFERENCE = json.loads((DATA / "reference_numbers.json").read_text())
TOLERANCES = json.loads((DATA / "reference_tolerances.json").read_text())
CASES = TOLERANCES["cases"]
#: The one flow still moving at its s_max: the car's (s_max 30), whose step sequence, which
#: rounding changes, shows in its numbers (4.2e-4 relative on its energy, 5.8e-3 on its
#: max_admissibility between OpenBLAS's kernels on an AVX2 machine; 1.2e-3 on its energy on an
#: AVX-512 EPYC, where its tolerance is 0.117; 1.1e-2 on an AVX-512 Xeon's max_admissibility).
STILL_MOVING = {"car_parking/flow"}


def test_the_tolerances_were_derived_for_these_numbers():
    # re-recording the numbers without measuring their spread again is refused
    assert TOLERANCES["numbers_sha256"] == numbers_digest(REFERENCE), \
        "run `python scripts/reference_numbers.py --spread` after recording the numbers"
    assert set(CASES) == set(REFERENCE)
    for case, want in REFERENCE.items():
        assert set(CASES[case]) == set(want) | {"solved_by"}, case
        assert CASES[case]["status"]["compare"] == "exactly"
        for key in want:
            if key != "status":
                entry = CASES[case][key]
                assert entry["tolerance"] >= TOLERANCES["rule"]["safety"] * entry["spread"]


@pytest.mark.parametrize("case", sorted(c for c in CASES if CASES[c]["solved_by"] == "steady"))
def test_a_steady_energy_moving_by_1e_6_would_fail(case):
    assert CASES[case]["energy"]["tolerance_rel"] < 1e-6
    # the corrected energy too, to 1e-5: the double pendulum's (an unstable system with
    # drift, landed by Newton's method on its end-point map) moves by 7.4e-9 between
    # kernels and by 1.4e-8 for a 1e-12 change of k, so its tolerance is 1.4e-6
    assert CASES[case]["energy_corrected"]["tolerance_rel"] < 1e-5


@pytest.mark.parametrize("case", sorted(c for c in CASES if CASES[c]["solved_by"] == "flow"))
def test_a_flow_moving_by_1e_3_would_fail(case):
    keys = [k for k in REFERENCE[case] if k not in ("status", "final_state_error_corrected")]
    worst = max(CASES[case][k]["tolerance_rel"] for k in keys)
    if case in STILL_MOVING:
        # its energy, to 0.15, still catches a flow stopped far short of its limit (at s = 4
        # its energy is 17 % above the one recorded at s = 30, the steady limit's 0.3 % below),
        # though not the mirrored manoeuvre, whose energy is within 0.2 % (measured)
        assert CASES[case]["energy"]["tolerance_rel"] < 0.15
    else:
        assert worst < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(REFERENCE))
def test_a_shipped_problem_gives_its_recorded_numbers(case, shipped):
    name, method = case.split("/")
    # the recorded steady numbers are those of second-order differences on the points
    solution = (shipped(name) if method == "flow"
                else shipped(name, method=method, discretisation="differences"))
    want = REFERENCE[case]
    got = numbers(solution)  # as the script recorded them
    assert got["status"] == want["status"]
    off = []
    for key, value in want.items():
        if key == "status":
            continue
        entry = CASES[case][key]
        deviation = abs(got[key] - value)
        if not deviation <= entry["tolerance"]:  # (a NaN fails too)
            off.append(f"{key}: {got[key]!r} vs {value!r}, off by {deviation:.3g} "
                       f"(tolerance {entry['tolerance']:.3g}; largest deviation measured "
                       f"{entry['spread']:.3g}, by {entry['spread_by']})")
    assert not off, "\n".join(off)
