"""Write tests/data/reference_numbers.json: the numbers every shipped problem gives.

A refactor must keep them (issue 9: "every shipped problem gives the same final-state
errors, energies and statuses as before to 1e-12"); ``tests/test_reference.py`` compares
the current code with this file.  Run it only to record a deliberate change of numbers,
and say why in the commit.

To 1e-12 they hold on the numeric platform they were recorded on, which
``tests/data/reference_platform.json`` names (:func:`platform_fingerprint`): numpy picks
its SIMD kernels and OpenBLAS its BLAS kernels by the CPU, so another processor rounds
differently (measured: this AVX-512 machine against the one of the first recording, the same
wheels), and the solvers carry that rounding to 1e-12 .. 1e-9 of the steady solves'
numbers and up to 1e-6 of the flows' -- further where a flow is still moving at its s_max.

    python scripts/reference_numbers.py
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np
import scipy

from motionsketch_cli import load_problem, solve
from motionsketch_cli.native import lib as native

ROOT = Path(__file__).resolve().parent.parent
#: The solves the test suite runs anyway (tests/conftest.py's `shipped` fixture).
METHODS = ("flow", "steady")


def numbers(solution) -> dict:
    pure, corrected = solution.controls.errors, solution.corrected.errors
    return {
        "status": str(solution.status),
        "final_state_error": pure.final_state_error,
        "final_state_error_corrected": corrected.final_state_error,
        "energy": pure.energy,
        "energy_corrected": corrected.energy,
        "max_admissibility": pure.max_admissibility,
        "length": pure.length,
        "max_mean_abs": float(pure.mean_abs.max()),
    }


def platform_fingerprint() -> dict:
    """What decides the last bits of the numbers: the versions of Python, numpy and scipy,
    the processor and the SIMD features numpy dispatches on, and the C compiler of the
    native geodesic terms (None where they are not used: the numpy path rounds otherwise)."""
    features = getattr(np._core._multiarray_umath, "__cpu_features__", {})
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f
                        if line.startswith("model name")), cpu)
    except OSError:
        pass
    return {"python": ".".join(map(str, sys.version_info[:2])), "numpy": np.__version__,
            "scipy": scipy.__version__, "machine": platform.machine(), "cpu": cpu,
            "simd": sorted(name for name, present in features.items() if present),
            "native": native.compiler_version()}


def main() -> None:
    out = {}
    for path in sorted((ROOT / "problems").glob("*.yaml")):
        for method in METHODS:
            options = ({} if method == "flow"
                       else {"method": method, "discretisation": "differences"})
            out[f"{path.stem}/{method}"] = numbers(solve(load_problem(path), **options))
            print(path.stem, method, out[f"{path.stem}/{method}"]["status"])
    target = ROOT / "tests" / "data" / "reference_numbers.json"
    target.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    where = target.with_name("reference_platform.json")
    where.write_text(json.dumps(platform_fingerprint(), indent=1) + "\n")
    print(f"wrote {target} and {where.name}")


if __name__ == "__main__":
    main()
