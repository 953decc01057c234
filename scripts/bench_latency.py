"""Benchmark: the latency a user waits for (issue 34, item 4): ``msketch --help``, the Python
import, and every shipped problem's solve warm and cold, each a whole process, paired in one
run with the whole process of a CasADi user's script.

    python scripts/bench_latency.py [problems/NAME.yaml ...] [--runs 5] [--no-cold]

Every number is the wall time of one OS process (``time.perf_counter`` around
``subprocess.run``: the interpreter's start, the imports, the work, the exit), ``--runs``
times, min and median.  The processes: ``python -m motionsketch_cli --help``; ``python -c``
importing ``load_problem``, ``solve`` and ``write_result`` from ``motionsketch_cli`` and
touching them (the package's names are lazy, PEP 562: the import alone loads nothing);
``python -m motionsketch_cli solve PATH -o TMP/x.h5 -q`` for every problem file given (default:
every ``problems/*.yaml`` but the scenes), warm (the compile cache, ``$MSKETCH_CACHE_DIR``,
a folder of this run's filled by one untimed solve first) and cold (``$MSKETCH_CACHE_DIR`` a
fresh empty folder for every run; ``--no-cold`` skips these).  Exit codes 0 and 1 (solved;
missed the goal) count as ran; any other is reported as a failure (the row's ``exit``, and
a line below the table; the script then exits 1).

The CasADi peer is one problem written out by hand as a CasADi user would write it
(:data:`CASADI_PEER`, a process importing only casadi and numpy): the two-link vertical arm
(``problems/two_link_vertical.yaml``: state (x, y, th1, th2), the one admissible field w1,
N = 250 points), the NLP of ``scripts/peers.py`` with its defaults (multiple shooting, one
RK4 step per interval, controls constant on each; minimise h sum |U_k|^2; X_0 = start and
the goal along the tangent of the constraint set, w1(goal) . (X_{N-1} - goal) = 0; the
straight line and its least-squares controls as the initial guess), SX symbols, ``nlpsol``
IPOPT with ``print_level`` 0, one solve.  Its output, IPOPT's return status, is checked
here (``Solve_Succeeded``).  Without CasADi (the ``peers`` extra) the rows are measured
alone, their ratios ``-``.  Checked by hand against ``python scripts/peers.py
problems/two_link_vertical.yaml`` (CasADi 3.8): both Solve_Succeeded in 4 iterations, energy
2.5857721668412292 here and 2.58577216684123 there (peers.py's table rounds it to 2.5858).

Each row's runs are paired in time with the peer's: every round runs the motionsketch
process, then the peer's (the machine is noisy, two cores), so the ``/ CasADi`` column, the
row's median over the median of the peer's runs of the same rounds, compares numbers taken
side by side.  The peer's own row pools all its runs.  Printed as a markdown table, a row as
soon as it is measured.  The processes keep Python's bytecode caches (``__pycache__``) as an
installed package has them: ``PYTHONDONTWRITEBYTECODE`` is dropped from their environment.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from motionsketch_cli.spec.settings import CACHE_ENV

ROOT = Path(__file__).resolve().parent.parent
#: The exit codes of a solve that ran: solved, and missed the goal.
RAN = (0, 1)
#: The Python import, the names touched (lazy, PEP 562).
IMPORT = ("from motionsketch_cli import load_problem, solve, write_result; "
          "load_problem, solve, write_result")
PEER = "casadi: two_link_vertical (import, build, IPOPT solve)"
PEER_STATUS = "Solve_Succeeded"
#: The CasADi user's script: problems/two_link_vertical.yaml's NLP (scripts/peers.py's rk4,
#: tangent terminal), written out.  Prints IPOPT's return status, its iterations, the energy.
CASADI_PEER = """\
import casadi as ca
import numpy as np

N = 250
h = 1.0 / (N - 1)
r = np.sqrt(2.0)
start = np.array([r / 2, 1 - r / 2, np.pi / 2, -np.pi / 4])  # x, y, th1, th2
goal = np.array([r / 2, 1 + r / 2, np.pi / 2, np.pi / 4])


def w1(x, m):  # the admissible field, L1 = L2 = 1
    return [0 * x[2], m.sin(x[2] - x[3]), -m.sin(x[3]), m.sin(x[2])]


x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
f = ca.Function("f", [x, u], [ca.vertcat(*w1(x, ca)) * u])
k1 = f(x, u)
k2 = f(x + h / 2 * k1, u)
k3 = f(x + h / 2 * k2, u)
k4 = f(x + h * k3, u)
step = ca.Function("rk4", [x, u], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
X, U = ca.SX.sym("X", 4, N), ca.SX.sym("U", 1, N - 1)
g = ca.vertcat(ca.vec(X[:, 1:] - step.map(N - 1)(X[:, :-1], U)), X[:, 0] - start,
               ca.mtimes(ca.DM(w1(goal, np)).T, X[:, -1] - goal))
nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": h * ca.sumsqr(U), "g": g}
solver = ca.nlpsol("arm", "ipopt", nlp,
                   {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"})

t = np.linspace(0.0, 1.0, N)
X0 = start + np.outer(t, goal - start)  # the straight line (the file's sketch)
m = (t[:-1] + t[1:]) / 2
W = np.stack(w1((start + np.outer(m, goal - start)).T, np), axis=1)
U0 = W @ (goal - start) / np.sum(W * W, axis=1)  # least squares, u = pinv(w1) x_t
sol = solver(x0=np.concatenate([X0.ravel(), U0]), lbg=0, ubg=0)
Uopt = np.asarray(sol["x"], float).ravel()[4 * N:]
stats = solver.stats()
print(stats["return_status"], stats["iter_count"], repr(h * float(Uopt @ Uopt)))
"""


@dataclass
class Row:
    """One row's runs: exit codes and seconds, and the peer's seconds of the same rounds."""

    what: str
    codes: list[int] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    peer: list[float] = field(default_factory=list)
    failure: str = ""


def progress(message: str) -> None:
    if sys.stderr.isatty():
        print(message, file=sys.stderr, flush=True)


def timed(command: list[str], env: dict[str, str]) -> tuple[float, subprocess.CompletedProcess]:
    """Run ``command`` as its own process: its wall time and its outcome (output captured)."""
    begin = time.perf_counter()
    done = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True)
    return time.perf_counter() - begin, done


def last_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else "(no output)"


class Peer:
    """The CasADi peer's process, run once per round; all its runs and its last outcome."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = env
        self.row = Row(PEER)
        self.outcome = ""
        #: CasADi is the ``peers`` extra's: without it the rows have no ratio
        self.available = importlib.util.find_spec("casadi") is not None

    def run(self) -> float:
        if not self.available:
            return math.nan
        seconds, done = timed([sys.executable, "-c", CASADI_PEER], self.env)
        self.row.codes.append(done.returncode)
        self.row.times.append(seconds)
        self.outcome = done.stdout.strip()
        if done.returncode != 0:
            self.row.failure = f"exit {done.returncode}: {last_line(done.stderr)}"
        elif self.outcome.split()[:1] != [PEER_STATUS]:
            self.row.failure = f"IPOPT: {self.outcome or '(nothing printed)'}"
        return seconds


def measure(what: str, command: list[str], env: Callable[[], contextlib.AbstractContextManager],
            runs: int, peer: Peer, ran: tuple[int, ...] = RAN) -> Row:
    """``runs`` rounds of ``command`` (in the environment ``env()`` gives, fresh each run),
    each followed by one run of the peer; an exit code not in ``ran`` is a failure."""
    row = Row(what)
    for index in range(runs):
        progress(f"{what}: run {index + 1} of {runs}")
        with env() as environ:
            seconds, done = timed(command, environ)
        row.codes.append(done.returncode)
        row.times.append(seconds)
        if done.returncode not in ran and not row.failure:
            row.failure = f"exit {done.returncode}: {last_line(done.stderr)}"
        row.peer.append(peer.run())
    return row


def print_row(row: Row, ratio: bool = True) -> None:
    codes = "/".join(str(c) for c in sorted(set(row.codes)))
    if row.failure:
        codes += " (failed)"
    median = statistics.median(row.times)
    against = "1" if not ratio else (
        f"{median / statistics.median(row.peer):.2f}"
        if row.peer and all(math.isfinite(t) for t in row.peer) else "-")
    print(f"| {row.what} | {codes} | {min(row.times):.3f} | {median:.3f} | {against} |",
          flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problems", nargs="*", type=Path,
                        help="problem files (default: every shipped one)")
    parser.add_argument("--runs", type=int, default=5, help="runs of each row (default 5)")
    parser.add_argument("--no-cold", action="store_true", help="skip the cold solves")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    files = [p.resolve() for p in args.problems] or sorted(
        p for p in (ROOT / "problems").glob("*.yaml") if not p.name.endswith(".scene.yaml"))

    msketch = [sys.executable, "-m", "motionsketch_cli"]
    with tempfile.TemporaryDirectory(prefix="bench_latency_") as folder:
        warm_cache = Path(folder) / "cache"
        warm_cache.mkdir()
        # as a user's installation has it: Python's bytecode caches kept (a sandbox or CI
        # that sets PYTHONDONTWRITEBYTECODE compiles the package's 200 modules at every
        # start, 0.25 s more); the first, untimed run writes them
        base = {**{k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"},
                CACHE_ENV: str(warm_cache)}

        @contextlib.contextmanager
        def warm() -> Iterator[dict[str, str]]:
            yield base

        @contextlib.contextmanager
        def cold() -> Iterator[dict[str, str]]:
            with tempfile.TemporaryDirectory(prefix="cold_", dir=folder) as empty:
                yield {**base, CACHE_ENV: empty}

        peer = Peer(base)
        progress("the CasADi peer and the help: one untimed run each")
        peer.run()
        timed([*msketch, "--help"], base)
        peer.row = Row(PEER, failure=peer.row.failure)
        rows = []
        print("| what | exit | min s | median s | / CasADi |")
        print("|---|---|---|---|---|", flush=True)
        for what, command in (("msketch --help", [*msketch, "--help"]),
                              ("python import", [sys.executable, "-c", IMPORT])):
            rows.append(measure(what, command, warm, args.runs, peer, ran=(0,)))
            print_row(rows[-1])
        for path in files:
            name = path.name.removesuffix(".yaml")
            solve = [*msketch, "solve", str(path), "-o", f"{folder}/x.h5", "-q"]
            progress(f"{name}: one untimed solve to fill the cache")
            _, done = timed(solve, base)
            if done.returncode not in RAN:  # the warm rows' premise: reported, then measured
                progress(f"{name}: exit {done.returncode}: {last_line(done.stderr)}")
            for label, env in (("warm", warm), ("cold", cold))[: 1 if args.no_cold else 2]:
                rows.append(measure(f"{label}: {name}", solve, env, args.runs, peer))
                print_row(rows[-1])
        if peer.available:
            rows.append(peer.row)
            print_row(peer.row, ratio=False)
    failures = [f"- {row.what}: {row.failure}" for row in rows if row.failure]
    if peer.available:
        status, iterations, energy = (peer.outcome.split() + ["?"] * 3)[:3]
        print(f"\nCasADi peer: IPOPT {status}, {iterations} iterations, energy {energy}")
    else:
        print("\nCasADi peer: not installed (pip install '.[peers]'), no ratios")
    if failures:
        print("\nfailed:\n" + "\n".join(failures))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
