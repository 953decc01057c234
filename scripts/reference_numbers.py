"""Write tests/data/reference_numbers.json: the numbers every shipped problem gives.

A refactor must keep them (issue 9: "every shipped problem gives the same final-state
errors, energies and statuses as before to 1e-12"); ``tests/test_reference.py`` compares
the current code with this file.  Run it only to record a deliberate change of numbers,
and say why in the commit.

    python scripts/reference_numbers.py
"""

from __future__ import annotations

import json
from pathlib import Path

from motionsketch_cli import load_problem, solve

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
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
