"""The memory estimate that guards a solve (limits.solve_memory) against measured solves."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from motionsketch_cli.spec import limits
from motionsketch_cli.spec.settings import CACHE_ENV

from .conftest import PROBLEMS, ROOT

#: The child's own peak: VmHWM of its address space (ru_maxrss would include the parent's
#: resident memory, which Linux carries over an exec).
MEASURE = """
import sys
from motionsketch_cli import load_problem, solve
problem = load_problem(sys.argv[1])
solution = solve(problem, points=int(sys.argv[2]), method=sys.argv[3], s_max=0.02,
                 snapshots=int(sys.argv[4]))
with open("/proc/self/status") as f:
    peak = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmHWM:"))
print(problem.n, peak)
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux's /proc")
@pytest.mark.parametrize(("name", "points", "method", "snapshots"), [
    ("unicycle_parallel_park", 20000, "steady", 2),
    ("two_link_vertical", 20000, "flow", 2),
    ("unicycle_parallel_park", 2000, "flow", 400),
])
@pytest.mark.slow
def test_the_estimate_bounds_the_peak_memory_without_overstating_it(
        name, points, method, snapshots, tmp_path):
    env = {**os.environ, CACHE_ENV: str(tmp_path / "cache")}
    done = subprocess.run([sys.executable, "-c", MEASURE, str(PROBLEMS / f"{name}.yaml"),
                           str(points), method, str(snapshots)], capture_output=True,
                          text=True, env=env, cwd=ROOT, check=True)
    n, peak = map(int, done.stdout.split())
    estimate = limits.solve_memory(n, points, snapshots)
    assert peak <= estimate, (peak, estimate)
    assert estimate <= 4 * peak, (peak, estimate)  # a bound, not a wild guess


def test_a_solve_beyond_the_limit_is_refused_before_it_starts(small_arm):
    from motionsketch_cli import ProblemValueError, load_problem, solve

    problem = load_problem(small_arm)
    with pytest.raises(ProblemValueError, match=r"GiB.*--max-memory") as info:
        solve(problem, points=200_000, max_memory=2**28)
    assert info.value.field == "--points"


def test_ranges_are_checked_for_overrides_and_file_values_alike():
    assert limits.out_of_range("metric.k", 1e300)
    assert limits.out_of_range("metric.k", float("nan"))
    assert limits.out_of_range("metric.k", -1.0) == "expected a positive number, got -1"
    assert limits.out_of_range("solver.points", 10**30)
    assert limits.out_of_range("metric.k", 300) is None
    assert limits.out_of_range("solver.points", 250) is None
