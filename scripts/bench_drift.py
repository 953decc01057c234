"""Benchmark of the systems with drift (issue 12): motionsketch's affine GHF beside CasADi.

    python scripts/bench_drift.py [names...] [--N 100 200] [--runs 5] [--descent]

For every shipped problem with drift, at each N (the file's points; the Chebyshev
problems keep their nodes) it times motionsketch's solver (the warm-up flow, Newton,
the landing: ``Solution.wall_time_s``, median of ``--runs``), the whole ``solve()`` call
beside it (the controls' replay and the error tables included) and CasADi + IPOPT on the
same N, T and int |u|^2 objective (:mod:`peers_drift`, RK4 multiple shooting, median of
three), side by side in one run, and prints the energies of the pure and the corrected
controls, CasADi's, their ratio and the final-state errors (CasADi's: its piecewise-
constant controls replayed by DOP853).  Ratios, not absolute times, are what carries
over between machines.  With ``--descent`` each problem is solved by the descent on its
action's squares instead (``solver: {descent: true, discretisation: differences}``).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from motionsketch_cli import compile_problem, load_problem, solve  # noqa: E402

PROBLEMS = ("double_integrator", "dynamic_unicycle", "cart_pole", "planar_quadrotor",
            "double_pendulum", "double_pendulum_urdf")


def table(names: list[str], Ns: list[int] | None, runs: int, descent: bool = False) -> None:
    """Print the markdown table of the module docstring for the problems ``names``."""
    try:
        import peers_drift

        have_peer = peers_drift.casadi_available()
    except ImportError:
        have_peer = False
    header = ["problem", "N", "status", "motionsketch s", "solve() s", "energy pure",
              "energy corrected", "final err pure", "final err corrected"]
    if have_peer:
        header += ["CasADi s", "motionsketch/CasADi", "CasADi energy",
                   "corrected/CasADi energy", "CasADi replay err"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for name in names:
        problem = load_problem(ROOT / "problems" / f"{name}.yaml")
        if descent:
            problem = dataclasses.replace(problem, solver=problem.solver.replace(
                descent=True, discretisation="differences"))
        model = compile_problem(problem)
        for N in Ns or [problem.solver.points]:
            solutions, calls = [], []
            for _ in range(runs):
                begin = time.perf_counter()
                solutions.append(solve(problem, model=model, points=N))
                calls.append(time.perf_counter() - begin)
            ours = statistics.median(s.wall_time_s for s in solutions)
            s = solutions[0]
            pure, corrected = s.controls.errors, s.corrected.errors if s.corrected else None
            row = [name, str(N), str(s.status), f"{ours:.3f}", f"{statistics.median(calls):.3f}",
                   f"{pure.energy:.6g}",
                   f"{corrected.energy:.6g}" if corrected else "-",
                   f"{pure.final_state_error:.2e}",
                   f"{corrected.final_state_error:.2e}" if corrected else "-"]
            if have_peer and name in peers_drift.PROBLEMS:
                peer = peers_drift.solve_drift(name, N, repeats=3)
                ratio = corrected.energy / peer["energy"] if corrected else float("nan")
                row += [f"{peer['time_s']:.3f}", f"{ours / peer['time_s']:.2f}x",
                        f"{peer['energy']:.6g}", f"{ratio:.4f}",
                        f"{peer['replay_error']:.1e}"]
            print("| " + " | ".join(row) + " |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(PROBLEMS))
    parser.add_argument("--N", type=int, nargs="+", default=None,
                        help="grid points (default: each file's)")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--descent", action="store_true",
                        help="solve by the descent on the action's squares")
    args = parser.parse_args()
    table(args.names, args.N, args.runs, args.descent)


if __name__ == "__main__":
    main()
