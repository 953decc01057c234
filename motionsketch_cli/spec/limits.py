"""The documented limits on what a problem file and a solve may ask for.

A problem file is untrusted input: it may come with a paper or from a sweep.
These bounds make every input cost a bounded amount of time and memory before
any work is done; each is listed in the docs (docs/guarantees.md).  The
limits of one expression (length, nesting, terms, powers) are in
:mod:`expressions`.
"""

from __future__ import annotations

import math
import os

from motionsketch_cli.errors import ProblemValueError, shorten

#: Largest problem file read (bytes).
MAX_FILE_BYTES = 128 * 1024
#: Deepest nesting of YAML mappings and lists.
MAX_YAML_DEPTH = 32
#: A YAML document whose aliases expand it beyond this many times its own nodes (plus
#: :data:`YAML_EXPANSION_SLACK`) is refused: the "billion laughs" are a few hundred bytes.
MAX_YAML_EXPANSION = 10
YAML_EXPANSION_SLACK = 1000
#: Most state variables (symbolic compile time grows steeply with n).
MAX_STATES = 40
#: Most obstacles of a problem (and of a result file): each is a term of the symbolic
#: barrier metric, whose compile grows with their number (300 discs took 48 s).
MAX_OBSTACLES = 100
#: Most distinct sphere radii of a robot's collision model: an obstacle kept from the body is
#: one frame obstacle per radius, so a result file holds at most MAX_OBSTACLE_GROUPS.
MAX_SPHERE_RADII = 16
#: Most spheres of the covers of a problem's meshes (:mod:`backends.pinocchio.worldmesh`):
#: each is one more obstacle per sphere radius in the result file.
MAX_COVER_SPHERES = 1024
MAX_OBSTACLE_GROUPS = (MAX_OBSTACLES + MAX_COVER_SPHERES) * MAX_SPHERE_RADII
#: Default wall-time budget of a symbolic compile (seconds); ``--compile-timeout`` overrides.
COMPILE_TIMEOUT = 120.0
#: Most local sweep workers a core (``--workers``): 100,000 processes were started as asked.
WORKERS_PER_CORE = 4
#: Largest |value| of a state in start, goal and sketch: beyond, the flow's divergence test
#: (1e8) and the metric's products lose their meaning.
MAX_STATE_VALUE = 1e6

#: Inclusive ranges of the numbers of the problem file (and of the command line's
#: overrides); every number must be finite besides.  k beyond 1e12 makes G's condition
#: number (k) a tenth of 1/eps and its products overflow long before 1e300.
RANGES: dict[str, tuple[float, float]] = {
    "metric.k": (1e-9, 1e12),
    "solver.points": (5, 1_000_000),
    "solver.snapshots": (2, 100_000),
    "solver.max_steps": (1, 10_000_000),
    "solver.s_max": (1e-12, 1e9),
    "solver.rtol": (1e-12, 1.0),
    "solver.atol": (1e-15, 1e3),
    "solver.warm_s": (1e-12, 1e6),
    "solver.warm_k": (1e-9, 1e12),
    "solver.warm_ds_max": (0.0, 1e6),
    "solver.warm_ds0": (1e-12, 1e6),
    "solver.landing_points": (0, 100_000),
    "solver.nodes": (4, 64),
    "solver.tolerance": (1e-15, 1e9),
    "horizon": (1e-6, 1e6),
}

#: Default ceiling of a solve's estimated memory (bytes); override with ``--max-memory`` or
#: the environment variable :data:`MEMORY_ENV` (in GiB).
DEFAULT_MAX_MEMORY = 4 * 2**30
MEMORY_ENV = "MSKETCH_MAX_MEMORY"
#: The interpreter with numpy, scipy and h5py loaded, before a solve allocates anything.
BASE_MEMORY = 256 * 2**20


def out_of_range(key: str, value: float) -> str | None:
    """Why ``value`` is not acceptable for the field ``key`` (e.g. ``solver.points``), or None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"expected a number, got `{value}`"
    try:
        finite = math.isfinite(value)
    except OverflowError:
        finite = False
    if not finite:
        return f"expected a finite number, got `{value}`"
    low, high = RANGES.get(key, (-math.inf, math.inf))
    if low > 0 and not value > 0:
        return f"expected a positive number, got {value:g}"
    if not low <= value <= high:
        return f"expected a number from {low:g} to {high:g}, got {value:g}"
    return None


def max_memory() -> int:
    """The memory ceiling of a solve: ``$MSKETCH_MAX_MEMORY`` GiB, else the default."""
    raw = os.environ.get(MEMORY_ENV, "").strip()
    if raw:
        try:
            gib = float(raw)
        except ValueError:
            gib = math.nan
        if not (math.isfinite(gib) and gib > 0):  # a limit misread is no limit: say so
            raise ProblemValueError(f"expected a positive number of GiB, got `{shorten(raw)}`",
                                    field=f"${MEMORY_ENV}")
        return int(gib * 2**30)
    return DEFAULT_MAX_MEMORY


def solve_memory(n: int, points: int, snapshots: int) -> int:
    """An upper estimate of a solve's peak memory in bytes, from its sizes alone.

    Per grid point the metric's second jet holds n^4 numbers, the Jacobian's
    blocks and their derivatives some hundred n^2, and each stored snapshot n
    (kept twice: the HDF5 image and its copy for the final write).  Fitted to the
    peak resident memory of solves at N = 10^3 .. 5 10^4 (unicycle n = 3, car
    n = 4, 8-link arm n = 10: 4.0, 6.8 and 81 KiB a point, about 5.3 n^4 +
    270 n^2 + 1200 bytes) with 1.5x headroom; ``tests/test_limits.py`` checks it
    against a measured solve.
    """
    per_point = 8 * n**4 + 400 * n**2 + 1750 + 24 * snapshots * n
    return int(points) * per_point + BASE_MEMORY


def landing_memory(n: int, points: int) -> int:
    """An estimate of a landing's peak memory in bytes on ``points`` points of n states:
    the sparse LU of multiple shooting's saddle point (:mod:`controls.shooting`), whose fill
    grows as points n^2.  Fitted to the peak resident memory of whole solves of PHLAME's
    chains (n = 6: 266 and 526 MB landed on 3200 and 12800 points; n = 10: 1.12 and 3.54 GB
    on 12800 and 51200; 2.89 GB on 51200 since the saddle's pattern is built once a grid),
    about 650 n^2 bytes a point beyond the process's own at most; ``pipeline._landed`` takes
    no finer grid than this allows."""
    return int(points) * 700 * n**2 + BASE_MEMORY
