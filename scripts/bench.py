"""Benchmark: compile and solve times of the shipped problems, side by side.

    python scripts/bench.py [--runs 5] [--problems problems/two_link_*.yaml]

For each problem, medians over ``--runs`` runs of

* compile: ``compile_problem`` (sympy geometry, code generation, checks) in a
  fresh interpreter each run, so sympy's caches are cold (imports excluded);
* flow: the GHF to the problem's s_max with the analytic block-tridiagonal
  Jacobian (the default path);
* flow (FD Jacobian): the same integrator with scipy estimating the Jacobian
  by finite differences over the same sparsity pattern -- the ratio shows what
  the analytic Jacobian buys;
* controls: extraction (eq. 13), the followed-path integration and the error table;

and the accuracy of the result (final-state error, largest mean |followed - planned|).
"""

from __future__ import annotations

import argparse
import glob
import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sps
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from motionsketch_cli import compile_problem, controls_for, load_problem, solve_flow  # noqa: E402
from motionsketch_cli.flow import Discretisation  # noqa: E402

COLD = """
import json, sys, time
from motionsketch_cli import compile_problem, load_problem
problem = load_problem(sys.argv[1])
begin = time.perf_counter()
compile_problem(problem)
print(json.dumps(time.perf_counter() - begin))
"""


def cold_compile(path: str) -> float:
    done = subprocess.run([sys.executable, "-c", COLD, path], capture_output=True, text=True,
                          check=True, cwd=ROOT)
    return json.loads(done.stdout)


def fd_jacobian_flow(compiled, settings) -> float:
    """The flow with scipy's finite-difference Jacobian on the same sparsity (for the ratio)."""
    disc = Discretisation(compiled, settings.points)
    t = np.linspace(0, 1, settings.points)
    y0 = compiled.sketch(t)[1:-1].ravel()
    pattern = disc.jacobian(0.0, y0) != 0
    pattern = sps.csc_matrix(pattern.astype(float))
    begin = time.perf_counter()
    solve_ivp(disc.rhs, (0, settings.s_max), y0, method=settings.integrator, rtol=settings.rtol,
              atol=settings.atol, jac_sparsity=pattern)
    return time.perf_counter() - begin


def median_time(fn, runs: int) -> tuple[float, object]:
    times, value = [], None
    for _ in range(runs):
        begin = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - begin)
    return statistics.median(times), value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--problems", nargs="*",
                        default=sorted(glob.glob(str(ROOT / "problems" / "two_link_*.yaml"))))
    args = parser.parse_args()

    print(f"# motionsketch benchmark: {platform.processor() or platform.machine()}, "
          f"{platform.python_implementation()} {platform.python_version()}, "
          f"numpy {np.__version__}; medians of {args.runs} runs")
    header = ("problem", "N", "compile s", "flow s", "flow(FD jac) s", "FD/analytic",
              "controls s", "steps", "final err", "max mean_abs")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for path in args.problems:
        problem = load_problem(path)
        compile_s = statistics.median(cold_compile(path) for _ in range(args.runs))
        compiled = compile_problem(problem)
        settings = problem.solver
        flow_s, flow = median_time(lambda: solve_flow(compiled, settings), args.runs)
        fd_s = statistics.median(fd_jacobian_flow(compiled, settings) for _ in range(args.runs))
        ctrl_s, controls = median_time(lambda: controls_for(compiled, flow.path, flow.t),
                                       args.runs)
        e = controls.errors
        row = (problem.name, settings.points, f"{compile_s:.3f}", f"{flow_s:.3f}",
               f"{fd_s:.3f}", f"{fd_s / flow_s:.1f}x", f"{ctrl_s:.3f}", flow.steps,
               f"{e.final_state_error:.2e}", f"{e.mean_abs.max():.2e}")
        print("| " + " | ".join(map(str, row)) + " |", flush=True)


if __name__ == "__main__":
    main()
