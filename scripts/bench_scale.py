"""Scaling benchmark: compile and solve times against the number of states n and of points N.

    python scripts/bench_scale.py [--links 2 8] [--runs 3] [--points 100 250 500 1000]
                                  [--urdf-links 2 8 16 32]

Prints the machine and two markdown tables.

(a) The L-link vertical-line arm of ``scripts/arm_chain.py`` with its default unit links
    (L = 2 is ``two_link_vertical`` with derived fields; links of 1/L weaken the seed
    metric's penalty as L grows, see that script) -- n = L + 2 states, 3 holonomic
    constraints, L - 1 derived fields -- for L = 2..8 at the shipped k = 300, N = 250:
    the cold compile time (``compile_problem`` alone, in a fresh ``python -c`` per run,
    imports and parsing excluded), then ``solve`` with method ``steady`` (and
    ``correct=True``) and with ``flow`` (``correct=False``): solve times, Newton
    iterations / flow steps, final-state error of the pure and of the corrected
    controls, status.
    Targets: L = 8 compiles in under 30 s cold and solves in under 1 s.

(b) ``problems/two_link_vertical.yaml`` and ``problems/unicycle_parallel_park.yaml`` at
    N = 100, 250, 500, 1000, methods ``flow`` and ``steady`` (``correct=False``), and the
    ratio time(N=1000) / time(N=250).  Target: at most 5 (linear in N is 4).

(c) The same arm from its URDF through Pinocchio (``arm_chain.py --urdf``, the robots
    extra) for L = 2, 8, 16, 32: loading, the steady solve on Chebyshev nodes, errors.
    Targets (issue 11): L = 16 in under 1 s, L = 32 in under 5 s.

Two times are given for every solve: ``Solution.wall_time_s`` (the flow, the Newton
iterations and the correction: the solver proper) and, in parentheses, the whole
``solve()`` call, which adds the controllability (Chow) check along the sketch, the
controls extraction and the followed-path integration.  Solve times are medians of
``--runs`` runs; compile times too, except that a compile above 10 s is run once.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy
import sympy

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from motionsketch_cli import compile_problem, load_problem, solve  # noqa: E402

#: Targets of table (a) at the largest L, and of table (b).
COMPILE_TARGET_S, SOLVE_TARGET_S, RATIO_TARGET = 30.0, 1.0, 5.0
#: A cold compile slower than this is run once only.
SLOW_COMPILE_S = 10.0
#: A child (one L: compile and solves) taking longer than this is stopped.
CHILD_TIMEOUT_S = 600.0

#: Run in a fresh interpreter: time compile_problem alone; with "solve", also the solves.
CHILD = """
import json, statistics, sys, time
sys.path[:0] = [sys.argv[1], sys.argv[1] + "/scripts"]
import numpy, sympy
from arm_chain import arm_chain_yaml
from motionsketch_cli import compile_problem, problem_from_text, solve
L, runs, with_solves = int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "solve"
problem = problem_from_text(arm_chain_yaml(L), f"arm_chain_{L}.yaml")
begin = time.perf_counter()
model = compile_problem(problem)
out = {"compile_s": time.perf_counter() - begin,
       "cached": model.cached, "n": model.n, "p": model.p}
if with_solves:
    for method, correct in (("steady", True), ("flow", False)):
        solver, call = [], []
        for _ in range(runs):
            begin = time.perf_counter()
            s = solve(problem, model=model, method=method, correct=correct)
            call.append(time.perf_counter() - begin)
            solver.append(s.wall_time_s)
        e = s.controls.errors.final_state_error
        out[method] = {
            "solver_s": statistics.median(solver), "call_s": statistics.median(call),
            "count": s.steady.iterations if method == "steady" else s.flow.steps,
            "pure": float(e), "status": s.status, "message": s.message,
            "corrected": float(s.corrected.errors.final_state_error) if s.corrected else None,
        }
print(json.dumps(out))
"""


def child(L: int, runs: int, with_solves: bool) -> dict:
    """One fresh interpreter: the cold compile of the L-link arm (and its solves)."""
    try:
        done = subprocess.run(
            [sys.executable, "-c", CHILD, str(ROOT), str(L), str(runs),
             "solve" if with_solves else "compile"],
            capture_output=True, text=True, cwd=ROOT, timeout=CHILD_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {CHILD_TIMEOUT_S:g} s"}
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or ["no output"]
        return {"error": tail[0]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def mark(value: float, target: float) -> str:
    """A check or a cross against an upper target."""
    return "ok" if value <= target else "MISS"


def fmt_err(value: float | None) -> str:
    return "-" if value is None else f"{value:.2e}"


def table_links(links: range, runs: int) -> list[str]:
    """Table (a), one row per L; returns the notes (failures, misses) printed after it."""
    header = ("L", "n", "fields", "compile s (runs)", "steady s", "Newton its", "steady pure err",
              "steady corrected err", "steady status", "flow s", "flow steps", "flow err",
              "flow status")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    notes = []
    for L in links:
        first = child(L, runs, with_solves=True)
        if "error" in first:
            print(f"| {L} | {L + 2} | {L - 1} | failed | " + " | ".join(["-"] * 9) + " |")
            notes.append(f"L = {L}: the child failed: {first['error']}")
            continue
        compiles = [first["compile_s"]]
        if first["compile_s"] <= SLOW_COMPILE_S:
            compiles += [child(L, runs, with_solves=False).get("compile_s", float("nan"))
                         for _ in range(runs - 1)]
        compile_s = statistics.median(compiles)
        st, fl = first["steady"], first["flow"]
        cached = ", cached!" if first["cached"] else ""
        row = (L, first["n"], first["p"], f"{compile_s:.2f} ({len(compiles)}{cached})",
               f"{st['solver_s']:.3f} ({st['call_s']:.3f})", st["count"], fmt_err(st["pure"]),
               fmt_err(st["corrected"]), st["status"],
               f"{fl['solver_s']:.3f} ({fl['call_s']:.3f})", fl["count"], fmt_err(fl["pure"]),
               fl["status"])
        print("| " + " | ".join(map(str, row)) + " |", flush=True)
        for method, r in (("steady", st), ("flow", fl)):
            if r["status"] != "finished":
                notes.append(f"L = {L}, {method}: status {r['status']}: {r['message']}")
        if L == links[-1]:
            notes.append(f"target L = {L}: compile {compile_s:.1f} s < {COMPILE_TARGET_S:g} s: "
                         f"{mark(compile_s, COMPILE_TARGET_S)}; steady solve "
                         f"{st['solver_s']:.3f} s ({st['call_s']:.3f} s call) < "
                         f"{SOLVE_TARGET_S:g} s: {mark(st['call_s'], SOLVE_TARGET_S)}; flow solve "
                         f"{fl['solver_s']:.3f} s ({fl['call_s']:.3f} s call): "
                         f"{mark(fl['call_s'], SOLVE_TARGET_S)}")
    return notes


def table_points(paths: list[Path], points: list[int], runs: int) -> list[str]:
    """Table (b), one row per problem and method; returns the notes printed after it."""
    header = ("problem", "method", *[f"N={N} s" for N in points], "ratio 1000/250",
              "its/steps at N=1000", "final err at N=1000", "status at N=1000")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    notes = []
    for path in paths:
        problem = load_problem(path)
        model = compile_problem(problem)
        for method in ("flow", "steady"):
            solver, call, last = {}, {}, None
            for N in points:
                times, walls = [], []
                for _ in range(runs):
                    begin = time.perf_counter()
                    last = solve(problem, model=model, points=N, method=method,
                                 correct=False)
                    walls.append(time.perf_counter() - begin)
                    times.append(last.wall_time_s)
                solver[N], call[N] = statistics.median(times), statistics.median(walls)
                if last.status != "finished":
                    notes.append(f"{problem.name}, {method}, N = {N}: status {last.status}: "
                                 f"{last.message}")
            ratio = solver[1000] / solver[250] if {250, 1000} <= set(points) else float("nan")
            ratio_call = call[1000] / call[250] if {250, 1000} <= set(points) else float("nan")
            count = last.steady.iterations if method == "steady" else last.flow.steps
            row = (problem.name, method,
                   *[f"{solver[N]:.3f} ({call[N]:.3f})" for N in points],
                   f"{ratio:.2f} ({ratio_call:.2f}) {mark(ratio, RATIO_TARGET)}", count,
                   fmt_err(last.controls.errors.final_state_error), last.status)
            print("| " + " | ".join(map(str, row)) + " |", flush=True)
            if not ratio <= RATIO_TARGET:
                notes.append(f"{problem.name}, {method}: time(N=1000)/time(N=250) = {ratio:.2f} "
                             f"> {RATIO_TARGET:g}")
    return notes


def table_urdf(links: list[int], runs: int) -> None:
    """(c) The same arm from its URDF through Pinocchio (``arm_chain.py --urdf``): the joints'
    relative angles as the state, the tip on the plane x = x0, steady on Chebyshev nodes."""
    import tempfile

    from arm_chain import arm_chain_robot_yaml, arm_chain_urdf

    from motionsketch_cli.backends.pinocchio.kinematics import available

    if not available():
        print("(c) skipped: the robots extra is not installed")
        return
    print("| L | n | load s | steady s (whole) | nodes | Newton its | pure err | landed err | "
          "task on followed | status |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        for L in links:
            urdf = Path(folder) / f"arm_chain_{L}.urdf"
            urdf.write_text(arm_chain_urdf(L))
            path = Path(folder) / f"arm_chain_urdf_{L}.yaml"
            path.write_text(arm_chain_robot_yaml(L, urdf.name))
            begin = time.perf_counter()
            problem = load_problem(path)
            model = compile_problem(problem)
            load_s = time.perf_counter() - begin
            inner, outer, s = [], [], None
            for _ in range(runs):
                begin = time.perf_counter()
                s = solve(problem, model=model)
                outer.append(time.perf_counter() - begin)
                inner.append(s.wall_time_s)
            landed = s.corrected.errors if s.corrected else None
            print(f"| {L} | {problem.n} | {load_s:.2f} | {statistics.median(inner):.3f} "
                  f"({statistics.median(outer):.3f}) | {s.spectral.M} | {s.steady.iterations} | "
                  f"{s.controls.errors.final_state_error:.2e} | "
                  f"{landed.final_state_error if landed else float('nan'):.2e} | "
                  f"{landed.max_constraint_followed if landed else float('nan'):.1e} | "
                  f"{s.status} |", flush=True)


def main() -> None:
    """Print the machine, then tables (a), (b) and (c) with their notes."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, nargs=2, default=(2, 8), metavar=("LMIN", "LMAX"))
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--points", type=int, nargs="+", default=[100, 250, 500, 1000])
    parser.add_argument("--urdf-links", type=int, nargs="*", default=[2, 8, 16, 32])
    args = parser.parse_args()
    begin = time.perf_counter()
    print(f"# motionsketch scaling benchmark: {platform.platform()}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"{platform.python_implementation()} {platform.python_version()}, "
          f"numpy {np.__version__}, scipy {scipy.__version__}, sympy {sympy.__version__}; "
          f"load average {os.getloadavg()[0]:.2f}")
    print()
    print(f"## (a) L-link vertical-line arm (scripts/arm_chain.py, unit links), k = 300, "
          f"N = 250; solve times: median of {args.runs}, solver (whole solve call)")
    print()
    notes_a = table_links(range(args.links[0], args.links[1] + 1), args.runs)
    print()
    for note in notes_a:
        print(f"- {note}")
    print()
    print(f"## (b) solve time against N (correct=False), median of {args.runs}: solver "
          "(whole solve call)")
    print()
    paths = [ROOT / "problems" / "two_link_vertical.yaml",
             ROOT / "problems" / "unicycle_parallel_park.yaml"]
    notes_b = table_points(paths, args.points, args.runs)
    print()
    for note in notes_b:
        print(f"- {note}")
    print()
    print(f"## (c) the L-link arm from its URDF (Pinocchio), k = 300, N = 250; median of "
          f"{args.runs}")
    print()
    table_urdf(args.urdf_links, args.runs)
    print(f"\ntotal {time.perf_counter() - begin:.0f} s; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
