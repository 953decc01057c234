"""Benchmark: the steady solve of the basis-free projector form against the seed form.

    python scripts/bench_forms.py [--runs 21] [--N 250] [problems/two_link_*.yaml ...]

For each problem, the same file is solved with ``metric: form: seed`` (its derived or
given basis, G = F D F^T) and with ``form: projector`` (G = k Q + P, no basis), by
``method: steady`` with the exact landing, at the file's k.  The runs of the two forms are
interleaved, so that the machine's load falls on both alike; the table gives the medians
of ``Solution.wall_time_s`` (warm-up, Newton and landing: no compile, no I/O), the Newton
iterations, the ratio projector / seed, and both forms' errors (pure GHF controls and
landed) and energies.  Where the seed form fails (three_link_rail) its row says so.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from motionsketch_cli import compile_problem, problem_from_text, solve  # noqa: E402

DEFAULT = ["two_link_vertical", "two_link_circular", "two_link_benchmark", "three_link_rail"]


def with_form(path: Path, form: str):
    """The problem at ``path`` with ``metric: form: FORM``."""
    data = yaml.safe_load(path.read_text())
    data.setdefault("metric", {})["form"] = form
    return problem_from_text(yaml.safe_dump(data, sort_keys=False), str(path))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problems", nargs="*",
                        default=[str(ROOT / "problems" / f"{n}.yaml") for n in DEFAULT])
    parser.add_argument("--runs", type=int, default=21)
    parser.add_argument("--N", type=int, default=250)
    args = parser.parse_args()
    print(f"# steady solve, projector form against seed form: {platform.machine()}, "
          f"{os.cpu_count()} cores, CPython {platform.python_version()}, numpy "
          f"{np.__version__}; medians of {args.runs} interleaved runs, N = {args.N}")
    header = ["problem", "seed s", "projector s", "projector/seed", "Newton its seed/proj",
              "final err pure seed/proj", "landed seed/proj", "energy seed/proj",
              "status seed/proj"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for path in map(Path, args.problems):
        cases = {form: with_form(path, form) for form in ("seed", "projector")}
        models = {form: compile_problem(p) for form, p in cases.items()}
        times: dict[str, list[float]] = {form: [] for form in cases}
        last = {}
        for _ in range(args.runs):
            for form, problem in cases.items():
                last[form] = solve(problem, model=models[form], points=args.N,
                                   method="steady")
                times[form].append(last[form].wall_time_s)
        t = {form: statistics.median(v) for form, v in times.items()}
        s, p = last["seed"], last["projector"]

        def pair(f, s=s, p=p):
            return f"{f(s)} / {f(p)}"

        ok = s.status == "finished"
        row = [path.stem, f"{t['seed']:.4f}", f"{t['projector']:.4f}",
               f"{t['projector'] / t['seed']:.2f}x" if ok else "(seed fails)",
               pair(lambda x: x.steady.iterations),
               pair(lambda x: f"{x.controls.errors.final_state_error:.2e}"),
               pair(lambda x: f"{x.corrected.errors.final_state_error:.1e}"
                    if x.corrected else "-"),
               pair(lambda x: f"{(x.corrected or x.controls).errors.energy:.4f}"),
               pair(lambda x: x.status)]
        print("| " + " | ".join(map(str, row)) + " |", flush=True)


if __name__ == "__main__":
    main()
