"""Benchmark: ``msketch view`` on every shipped problem (issue 32's target: under 2 s and
10 MB each), and ``msketch export`` beside it, one run.

    python scripts/bench_view.py [problems/NAME.yaml ...] [--runs 3]

Each problem is solved once (not timed), then the page and the JSON export are written
``--runs`` times in this process and the best wall time kept (the command through the
command line: reading the result, building the page with plotly.js inlined, writing it
atomically), and ``msketch view`` is run ``--runs`` times as its own process (the whole
command a user waits for: the interpreter's start and the imports included; the target's
number).  Printed as a markdown table: problem, page size, view time in this process and as
a whole command, export time.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import subprocess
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
    print("| problem | page MiB | view s (in process) | view s (whole command) | export s |")
    print("|---|---|---|---|---|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as folder:
        for path in files:
            result = Path(folder) / f"{path.stem}.h5"
            if run(["solve", str(path), "-o", str(result), "-q"]) not in (0, 1):
                print(f"| {path.stem} | (not solved) | | | |")
                continue
            times = {"view": [], "export": []}
            for _ in range(args.runs):
                for command, extra in (("view", ["-o", f"{folder}/page.html"]),
                                       ("export", ["--format", "json", "-o",
                                                   f"{folder}/t.json"])):
                    begin = time.perf_counter()
                    with contextlib.redirect_stdout(io.StringIO()):  # its "wrote ..."
                        run([command, str(result), *extra])
                    times[command].append(time.perf_counter() - begin)
            size = Path(f"{folder}/page.html").stat().st_size / 2**20
            whole = []
            for _ in range(args.runs):
                begin = time.perf_counter()
                subprocess.run([sys.executable, "-m", "motionsketch_cli", "view", str(result),
                                "-o", f"{folder}/whole.html"], check=True,
                               stdout=subprocess.DEVNULL)
                whole.append(time.perf_counter() - begin)
            view, export = min(times["view"]), min(times["export"])
            worst = max(worst, min(whole))
            print(f"| {path.stem} | {size:.2f} | {view:.3f} | {min(whole):.3f} | {export:.3f} |",
                  flush=True)
    print(f"\nslowest page, whole command: {worst:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
