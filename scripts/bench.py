"""Benchmark: compile and solve times of the shipped problems, side by side with CasADi.

    python scripts/bench.py [--runs 5] [--N 100 250 1000] [problems/*.yaml]

For each problem and grid size N, in one run on one machine:

* compile, cold: ``compile_problem`` in a fresh interpreter (sympy's caches
  cold, imports excluded) and the native code a first solve builds (:mod:`native`: the C
  compiler's run, in an empty cache); cached: ``load_problem_cached`` from a warm compile
  cache in a fresh interpreter (what ``msketch solve`` pays on a second run);
* solve time of ``method: flow`` and ``method: steady`` -- the latter on Chebyshev nodes
  (the default) and with second-order differences on the N points -- each with the
  exact landing of ``solver.correct`` (``Solution.wall_time_s``: flow, Newton and
  correction, no compile, no I/O), medians of ``--runs`` (one run where a solve takes
  over 5 s; four times as many where ``steady`` takes under 50 ms, for CasADi too: at
  a few milliseconds a median of 5 moves by 20% with the machine's load);
* ``solve() s``: the whole ``solve()`` call of the Chebyshev steady solve, which adds
  the two DOP853 integrations of the pure and the landed controls (the independent
  check of the plan) and the error tables on the N points;
* the final-state error of the pure GHF controls and of the corrected ones, the largest
  mean |followed - planned| and the control energy int |u|^2 dt of the corrected
  controls (Chebyshev, and the differences' energy beside it);
* with the ``peers`` extra installed (CasADi): CasADi + IPOPT on the same grid
  (:mod:`peers`: RK4 multiple shooting, control-energy objective; for a robot
  :mod:`peers_robots`: its forward kinematics in SX, the tasks at the nodes), its time, the ratios
  msketch-steady / CasADi for both discretisations, its final-state error and energy, and
  its build (the NLP graph and ``nlpsol``) with the ratio of a new problem's first solve on
  both sides: msketch's cold compile plus the Chebyshev solve against build plus IPOPT.
  There the Chebyshev columns and the ratios are medians of as many solves of ours as of
  CasADi's, alternating in blocks of BLOCK: both sides timed in the same stretch of the
  machine's time (a shared VM, whose speed drifts by tens of percent within minutes).  Blocks,
  not one for one: the first solve after a switch is the slower (cold caches, the other
  side's idle BLAS threads still spinning: alternating one for one made CasADi's median
  8-11% slower than its back-to-back solves, on Brockett and the unicycle at N = 100; in
  blocks of 5, 0-3%).

Systems with drift (issue 12) have their own table, printed after this one on each file's
own grid (:mod:`bench_drift`: the affine GHF beside CasADi on the same N, T and objective).
"""

from __future__ import annotations

import argparse
import glob
import itertools
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from motionsketch_cli import compile_problem, load_problem, solve  # noqa: E402

COLD = """
import json, os, sys, tempfile, time
os.environ["MSKETCH_CACHE_DIR"] = tempfile.mkdtemp()  # nothing built before this run
from motionsketch_cli import compile_problem, load_problem
from motionsketch_cli.discretise.chebyshev import ChebyshevGrid
from motionsketch_cli.lagrangian import lagrangian_for
from motionsketch_cli.spec.settings import native_options
from motionsketch_cli.systems import control_system
problem = load_problem(sys.argv[1])
begin = time.perf_counter()
model = compile_problem(problem)
# the native code a first solve builds (native/): the geodesic terms, the projected
# system, the Chebyshev grid's Jacobian (built only where the grid is handed the switches)
lagrangian_for(model, problem.horizon).native
getattr(control_system(model, problem.horizon), "native", None)
ChebyshevGrid(16, problem.start, problem.goal, native_options())
print(json.dumps(time.perf_counter() - begin))
"""

CACHED = """
import json, sys, time
begin = time.perf_counter()
from motionsketch_cli.io.cache import load_problem_cached
imported = time.perf_counter()
problem, model = load_problem_cached(sys.argv[1])
print(json.dumps([time.perf_counter() - imported, model.cached]))
"""


def in_fresh_interpreter(code: str, path: str, env: dict | None = None):
    done = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True,
                          check=True, cwd=ROOT, env=env)
    return json.loads(done.stdout)


#: Solves faster than this are timed FAST_FACTOR times as often (CasADi's alike).
FAST_S, FAST_FACTOR = 0.05, 4


def timed_solve(problem, model, **options):
    """One solve: (the Solution, the whole solve() call's time)."""
    begin = time.perf_counter()
    solution = solve(problem, model=model, **options)
    return solution, time.perf_counter() - begin


def timed_solves(problem, model, runs: int, **options):
    """(median wall_time_s, median time of the whole solve() call, the first solution)."""
    first, whole = timed_solve(problem, model, **options)
    inner, outer = [first.wall_time_s], [whole]
    if first.wall_time_s < 5.0:
        runs = runs * FAST_FACTOR if first.wall_time_s < FAST_S else runs
        for _ in range(runs - 1):
            solution, whole = timed_solve(problem, model, **options)
            inner.append(solution.wall_time_s)
            outer.append(whole)
    return statistics.median(inner), statistics.median(outer), first


#: Ours and CasADi's solves alternate in blocks of this many (the module docstring).
BLOCK = 5


def solve_into(times: list, problem, model, block: int = BLOCK, **options):
    """The call :func:`peers.timed_solves` makes before each of CasADi's solves: before
    every ``block``-th, ``block`` solves of ours, each appending (``wall_time_s``, the whole
    ``solve()``'s time) to ``times``."""
    calls = itertools.count()

    def between():
        if next(calls) % block:
            return
        for _ in range(block):
            solution, whole = timed_solve(problem, model, **options)
            times.append((solution.wall_time_s, whole))
    return between


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problems", nargs="*",
                        default=sorted(p for p in glob.glob(str(ROOT / "problems" / "*.yaml"))
                                if not p.endswith(".scene.yaml")))
    parser.add_argument("--drift", action=argparse.BooleanOptionalAction, default=True,
                        help="also the table of the systems with drift (bench_drift)")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--N", type=int, nargs="+", default=[100, 250, 1000])
    args = parser.parse_args()
    try:
        import peers

        have_peers = peers.casadi_available()
    except ImportError:
        have_peers = False

    print(f"# motionsketch benchmark: {platform.machine()}, {os.cpu_count()} cores, "
          f"CPython {platform.python_version()}, numpy {np.__version__}; medians of "
          f"{args.runs} runs; CasADi {'yes' if have_peers else 'not installed'}")
    header = ["problem", "N", "compile cold s", "compile cached s", "flow s",
              "steady differences s", "steady chebyshev s", "nodes", "solve() s",
              "final err pure", "final err corrected", "max mean_abs", "energy",
              "energy differences", "status"]
    if have_peers:
        header += ["CasADi s", "chebyshev/CasADi", "differences/CasADi", "CasADi final err",
                   "CasADi energy", "CasADi build s", "chebyshev/CasADi with builds"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "MSKETCH_CACHE_DIR": cache}
        drifting = [p for p in args.problems if load_problem(p).drifting]
        for path in [p for p in args.problems if p not in drifting]:
            problem = load_problem(path)
            cold = statistics.median(in_fresh_interpreter(COLD, path) for _ in range(3))
            in_fresh_interpreter(CACHED, path, env)  # fills the cache
            cached = statistics.median(in_fresh_interpreter(CACHED, path, env)[0]
                                       for _ in range(3))
            model = compile_problem(problem)
            for N in args.N:
                flow_s, _, flow = timed_solves(problem, model, args.runs, points=N,
                                               method="flow")
                diff_s, _, diff = timed_solves(problem, model, args.runs, points=N,
                                               method="steady", discretisation="differences")
                chebyshev = dict(points=N, method="steady", discretisation="chebyshev")
                peer = None
                if not have_peers:
                    cheb_s, whole_s, cheb = timed_solves(problem, model, args.runs,
                                                         **chebyshev)
                else:
                    # CasADi's solves alternate with as many of ours, in blocks: both medians
                    # come from the same stretch of this shared machine's time (the first
                    # solve, the plan reported, pays the one-time costs; the second says
                    # whether the solve is fast, as in timed_solves)
                    cheb, _ = timed_solve(problem, model, **chebyshev)
                    fast = timed_solve(problem, model, **chebyshev)[0].wall_time_s < FAST_S
                    repeats = args.runs * (FAST_FACTOR if fast else 1)
                    ours = []
                    between = solve_into(ours, problem, model, **chebyshev)
                    if problem.backend == "pinocchio":  # forward kinematics in SX, tasks at nodes
                        import peers_robots

                        peer = peers_robots.solve_robot(path, N, repeats=repeats,
                                                        between=between)
                    else:
                        peer = peers.solve_collocation(path, N, repeats=repeats,
                                                       between=between)
                    cheb_s = statistics.median(inner for inner, _ in ours)
                    whole_s = statistics.median(outer for _, outer in ours)
                best = cheb if cheb.status == "finished" else flow
                corrected = (best.corrected.errors.final_state_error if best.corrected
                             else float("nan"))
                energy = (best.corrected or best.controls).errors.energy
                energy_d = (diff.corrected or diff.controls).errors.energy
                row = [problem.name, N, f"{cold:.3f}", f"{cached:.3f}", f"{flow_s:.4f}",
                       f"{diff_s:.4f}", f"{cheb_s:.4f}", cheb.spectral.M, f"{whole_s:.4f}",
                       f"{best.controls.errors.final_state_error:.1e}", f"{corrected:.1e}",
                       f"{best.controls.errors.mean_abs.max():.1e}", f"{energy:.4f}",
                       f"{energy_d:.4f}", f"flow {flow.status}, differences {diff.status}, "
                       f"chebyshev {cheb.status}"]
                if peer is not None:
                    row += [f"{peer['time_s']:.4f}", f"{cheb_s / peer['time_s']:.2f}x",
                            f"{diff_s / peer['time_s']:.2f}x",
                            f"{peer['final_state_error']:.1e}", f"{peer['energy']:.4f}",
                            f"{peer['build_s']:.3f}",
                            # the first solve of a new problem: our cold compile, their build
                            f"{(cold + cheb_s) / (peer['build_s'] + peer['time_s']):.2f}x"]
                print("| " + " | ".join(map(str, row)) + " |", flush=True)
    if drifting and args.drift:
        import bench_drift

        print("\n# systems with drift (scripts/bench_drift.py)")
        bench_drift.table([Path(p).stem for p in drifting], None, args.runs)


if __name__ == "__main__":
    main()
