"""How far k goes: the steady solve against k, on Chebyshev nodes and with differences.

    python scripts/k_reach.py [--N 250] [--k 100 300 ... 100000]
                              [--discretisation chebyshev differences] [problems...]

Second-order central differences (``discretise.differences.Grid``) on N points: the
first-derivative terms of the steady equation grow like k, so once the cell Peclet number
k h passes a few units the discrete equation loses its smooth solutions and continuation in k
stalls (the flow diverges or crawls there as well).  Chebyshev collocation
(``discretise.chebyshev.ChebyshevGrid``, adaptive nodes) has no such limit: the plan's
coefficients decay at the same rate at every k (issue 10), and the pure controls'
final-state error keeps falling like 1/k -- ``k * err`` stays put.

For each problem, discretisation and k this prints, in one run: k h or the nodes,
whether ``method: steady`` reached k (and the largest k it reached), Newton iterations,
the final-state error of the pure GHF controls, k times it, the error of the corrected
controls, and the solve time (``wall_time_s``).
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
                        default=[100, 300, 1000, 3000, 10000, 30000, 100000])
    parser.add_argument("--discretisation", nargs="+", default=["chebyshev", "differences"],
                        choices=["chebyshev", "differences"])
    args = parser.parse_args()
    h = 1.0 / (args.N - 1)
    print(f"# steady solve against k; differences on N = {args.N} points (h = {h:.4g}), "
          "Chebyshev on adaptive nodes, both reported on the N points")
    print("| problem | discretisation | k | k h / nodes | status | k reached | Newton its | "
          "final err pure | k * err pure | final err corrected | solve s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for path in args.problems:
        problem = load_problem(path)
        model = compile_problem(problem)
        for discretisation in args.discretisation:
            for k in args.k:
                s = solve(problem, model=model, method="steady", points=args.N, k=k,
                          discretisation=discretisation)
                corrected = (s.corrected.errors.final_state_error if s.corrected
                             else float("nan"))
                where = (f"{s.spectral.M} nodes" if s.spectral is not None
                         else f"k h = {k * h:.3g}")
                pure = s.controls.errors.final_state_error
                print(f"| {problem.name} | {discretisation} | {k:g} | {where} | {s.status} | "
                      f"{s.steady.k_reached:g} | {s.steady.iterations} | {pure:.2e} | "
                      f"{k * pure:.3g} | {corrected:.2e} | {s.wall_time_s:.3f} |", flush=True)


if __name__ == "__main__":
    main()
