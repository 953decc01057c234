"""Benchmark of ``msketch sweep``: the same sweep serially and on a local Dask cluster.

    python scripts/bench_sweep.py [--workers 2] [--repeat 3] [--k 100 200 ...] [--points ...]

A 24-run sweep of ``problems/unicycle_parallel_park.yaml`` (k x N: six penalties times four
grids by default), timed as the command line runs it, in one run on one machine:

* serial: ``msketch sweep --serial`` (one process, one run after the other);
* distributed: ``msketch sweep --workers W`` (a LocalCluster of W single-threaded worker
  processes, its start-up included);

and the ratio distributed / serial (the issue's aim: at most 0.65 with 2 workers on 2
cores), each pair run ``--repeat`` times one after the other (this VM's speed drifts by 10-30 %
from one minute to the next: a pair's ratio, their median and the ratio of the fastest of each
are printed).  Then the interruption: the distributed sweep again into a fresh folder,
interrupted by SIGINT once a few result files are there, and resumed with ``--resume``:
it must redo only the missing runs (the script checks the resumed count and that the
finished files were not rewritten).  Each command runs in a fresh interpreter with an
empty compile cache, as a user's first sweep would.
"""

from __future__ import annotations

import argparse
import compileall
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBLEM = ROOT / "problems" / "unicycle_parallel_park.yaml"
MSKETCH = [sys.executable, "-m", "motionsketch_cli"]


def sweep_args(out: Path, k: list[float], points: list[int]) -> list[str]:
    return [*MSKETCH, "sweep", str(PROBLEM), "--set", "metric.k=" + ",".join(map(str, k)),
            "--set", "solver.points=" + ",".join(map(str, points)), "-o", str(out), "-q"]


SPIN = "import time\nb = time.perf_counter()\nx = 0\nfor i in range(10_000_000): x += i\n" \
       "print(time.perf_counter() - b)"


def parallel_slowdown() -> float:
    """How much slower each of two pure-Python loops runs side by side than one alone: the
    machine's own limit on two workers (2 would be none, 1 a perfect doubling)."""
    alone = float(subprocess.run([sys.executable, "-c", SPIN], capture_output=True,
                                 text=True, check=True).stdout)
    pair = [subprocess.Popen([sys.executable, "-c", SPIN], stdout=subprocess.PIPE, text=True)
            for _ in range(2)]
    together = [float(p.communicate()[0]) for p in pair]
    return max(together) / alone


def timed(args: list[str], env: dict) -> float:
    begin = time.perf_counter()
    subprocess.run(args, check=True, env=env, cwd=ROOT)
    return time.perf_counter() - begin


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3, help="Serial/distributed pairs.")
    parser.add_argument("--k", type=float, nargs="+", default=[100, 200, 300, 500, 700, 1000])
    parser.add_argument("--points", type=int, nargs="+", default=[100, 150, 200, 250])
    args = parser.parse_args()
    runs = len(args.k) * len(args.points)
    # as installed: pip byte-compiles a package when it installs it, while a source tree run
    # with PYTHONDONTWRITEBYTECODE set (as on this machine) is compiled anew by every process
    # (0.2 s in each of the command, its worker server or its workers)
    compileall.compile_dir(ROOT / "motionsketch_cli", quiet=1)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)

        def env(name: str) -> dict:
            return {**os.environ, "MSKETCH_CACHE_DIR": str(tmp / f"cache-{name}"), "CI": "1"}

        pairs = []
        for i in range(args.repeat):  # fresh folders and caches each time
            serial = timed(sweep_args(tmp / f"serial{i}", args.k, args.points) + ["--serial"],
                           env(f"serial{i}"))
            distributed = timed(sweep_args(tmp / f"dask{i}", args.k, args.points)
                                + ["--workers", str(args.workers)], env(f"dask{i}"))
            pairs.append((serial, distributed))
        print(f"# msketch sweep: {runs} runs of {PROBLEM.name}, {os.cpu_count()} cores")
        print(f"| pair | serial (--serial) s | LocalCluster, {args.workers} workers s | ratio |")
        print("|---|---|---|---|")
        for i, (serial, distributed) in enumerate(pairs, 1):
            print(f"| {i} | {serial:.2f} | {distributed:.2f} | {distributed / serial:.2f} |")
        ratios = sorted(d / s for s, d in pairs)
        fastest = min(d for _, d in pairs) / min(s for s, _ in pairs)
        print(f"\nratio: median {ratios[len(ratios) // 2]:.2f} of {len(pairs)} pairs, "
              f"{fastest:.2f} between the fastest of each")
        slowdown = parallel_slowdown()
        print(f"\nthis machine: two pure-Python loops side by side run {slowdown:.2f}x slower "
              f"each than one alone, so two workers can reach at best {slowdown / 2:.2f} of "
              "the serial time")

        # interrupted after a few runs, then resumed: only the missing ones are redone
        out = tmp / "interrupted"
        folder = out / PROBLEM.stem
        process = subprocess.Popen(sweep_args(out, args.k, args.points)
                                   + ["--workers", str(args.workers)], env=env("int"),
                                   cwd=ROOT, stderr=subprocess.PIPE, text=True)
        while process.poll() is None and len(list(folder.glob("*.h5"))) < 4:
            time.sleep(0.05)
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=60)
        kept = {p: p.stat().st_mtime_ns for p in folder.glob("*.h5")}
        resumed = subprocess.run([a for a in sweep_args(out, args.k, args.points) if a != "-q"]
                                 + ["--workers", str(args.workers), "--resume"],
                                 env=env("int"), cwd=ROOT, capture_output=True, text=True,
                                 check=True)
        untouched = all(p.stat().st_mtime_ns == t for p, t in kept.items())
        total = len(list(folder.glob("*.h5")))
        print(f"\ninterrupted (exit {process.returncode}: {stderr.strip().splitlines()[-1]}); "
              f"{len(kept)} results kept; resumed: {resumed.stdout.strip().splitlines()[-1]} "
              f"(expected {runs - len(kept)} done); the kept ones "
              f"{'untouched' if untouched else 'REWRITTEN'}; {total} of {runs} results")


if __name__ == "__main__":
    main()
