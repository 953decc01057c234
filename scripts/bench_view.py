"""Benchmark: ``msketch view`` on every shipped problem (issue 32's target: under 2 s and
10 MB each), and ``msketch export`` beside it, one run.

    python scripts/bench_view.py [problems/NAME.yaml ...] [--runs 3]

Each problem is solved once (not timed), then the page and the JSON export are written
``--runs`` times in this process and the best wall time kept (the whole command through
the command line: reading the result, building the page with plotly.js inlined, writing it
atomically).  Printed as a markdown table: problem, page size, view time, export time.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problems", nargs="*", type=Path,
                        help="problem files (default: every shipped one)")
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args(argv)
    from motionsketch_cli.cli.app import run

    files = args.problems or sorted(p for p in (ROOT / "problems").glob("*.yaml")
                                    if not p.name.endswith(".scene.yaml"))
    print("| problem | page MiB | view s | export s |")
    print("|---|---|---|---|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as folder:
        for path in files:
            result = Path(folder) / f"{path.stem}.h5"
            if run(["solve", str(path), "-o", str(result), "-q"]) not in (0, 1):
                print(f"| {path.stem} | (not solved) | | |")
                continue
            times = {"view": [], "export": []}
            for _ in range(args.runs):
                for command, extra in (("view", ["-o", f"{folder}/page.html"]),
                                       ("export", ["--format", "json", "-o",
                                                   f"{folder}/t.json"])):
                    begin = time.perf_counter()
                    run([command, str(result), *extra])
                    times[command].append(time.perf_counter() - begin)
            size = Path(f"{folder}/page.html").stat().st_size / 2**20
            view, export = min(times["view"]), min(times["export"])
            worst = max(worst, view)
            print(f"| {path.stem} | {size:.2f} | {view:.3f} | {export:.3f} |", flush=True)
    print(f"\nslowest page: {worst:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
