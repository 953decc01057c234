"""How far k goes on a fixed grid: the steady solve against k at N = 250 (default).

    python scripts/k_reach.py [--N 250] [--k 100 300 1000 3000 10000 30000] [problems...]

The discretisation is second-order central differences (``flow.py``, ``geodesic.py``).
The first-derivative terms of the steady equation grow like k, so once the cell Peclet
number k h passes a few units the discrete equation loses its smooth solutions and
continuation in k stalls (the flow diverges or crawls there as well).  For each problem
and k this prints, in one run: k h, whether ``method: steady`` reached k (and the
largest k it reached), Newton iterations, the final-state error of the pure GHF
controls and of the corrected ones, and the solve time.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from motionsketch_cli import compile_problem, load_problem, solve  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problems", nargs="*", default=[
        str(ROOT / "problems" / f"{name}.yaml")
        for name in ("two_link_vertical", "unicycle_parallel_park", "brockett")])
    parser.add_argument("--N", type=int, default=250)
    parser.add_argument("--k", type=float, nargs="+",
                        default=[100, 300, 1000, 3000, 10000, 30000])
    args = parser.parse_args()
    h = 1.0 / (args.N - 1)
    print(f"# steady solve against k at N = {args.N} (h = {h:.4g})")
    print("| problem | k | k h | status | k reached | Newton its | final err pure | "
          "final err corrected | solve s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in args.problems:
        problem = load_problem(path)
        compiled = compile_problem(problem)
        for k in args.k:
            s = solve(problem, compiled=compiled, method="steady", points=args.N, k=k)
            corrected = s.corrected.errors.final_state_error if s.corrected else float("nan")
            print(f"| {problem.name} | {k:g} | {k * h:.3g} | {s.status} | "
                  f"{s.steady.k_reached:g} | {s.steady.iterations} | "
                  f"{s.controls.errors.final_state_error:.2e} | {corrected:.2e} | "
                  f"{s.wall_time_s:.3f} |", flush=True)


if __name__ == "__main__":
    main()
