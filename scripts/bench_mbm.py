"""Benchmark: the MotionBenchMaker Panda set (issue 31, item 8), msketch against OMPL's
RRT-Connect, side by side in one run.

    python scripts/bench_mbm.py [--problems scripts/data/mbm_panda_problems.tar.bz2]
        [--scenes box cage ...] [--count 100] [--first 1] [--ompl-time 10] [--json FILE]

Each case (a scene's ``requestNNNN.yaml`` and ``sceneNNNN.yaml``) is converted by
``msketch import moveit`` and solved by ``msketch solve`` (in this process, the whole command
timed: reading the file, the planner's sketch where the straight line collides, the solve,
the landing, the checks and the result file; the native libraries built once before the
first case).  A case succeeds where the command exits 0 and, independently of the tool's own
numbers, the delivered path (``corrected/x``, else ``followed/x``, each interval cut in 16)
keeps every sphere of VAMP's spherized Panda (its URDF read here with its own FK) clear of the
scene's exact boxes and cylinders (read here from the scene file), keeps within the URDF's
joint limits, and lands within 1e-8 of the goal.

Beside it OMPL's RRT-Connect with its path simplification (``simplifySolution``, path only:
no timing, no smoothness) on the same states, with the same native collision check per state
(``Checker``, the tool's spheres and shapes), at a state-checking resolution of 0.5 % of the
space: its wall time and joint-space path length.  Columns: success, median and p95 wall time,
median path length (joint space, radians) and the largest jerk |q'''| of the delivered path in
t in [0, 1].  Published on this set (quoted, not measured here): VAMP 144 us mean for a path
(one core of an AMD 7950X), cuRobo 42 ms for a timed minimum-jerk trajectory (RTX 6000 Ada),
100 % success.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tarfile
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
TARBALL = ROOT / "scripts" / "data" / "mbm_panda_problems.tar.bz2"
SPHERIZED = ROOT / "tests" / "data" / "vamp_panda_spherized.urdf"
SCENES = ("bookshelf_small", "bookshelf_tall", "bookshelf_thin", "box", "cage", "table_pick",
          "table_under_pick")
CUT = 16  # each interval of the delivered path cut in this many for the independent check
LANDED = 1e-8
PUBLISHED = ("VAMP: 144 us mean per path (1 core, AMD 7950X); cuRobo: 42 ms per timed "
             "minimum-jerk trajectory (RTX 6000 Ada GPU); both 100 % on this set")


@dataclass
class Case:
    scene: str
    index: int
    request: str
    world: str


@dataclass
class Outcome:
    scene: str
    index: int
    exit: int = -1
    status: str = ""
    seconds: float = float("nan")
    clearance: float = float("nan")  # the independent check's least distance (m)
    limit_excess: float = float("nan")
    final_error: float = float("nan")
    length: float = float("nan")
    jerk: float = float("nan")
    success: bool = False
    note: str = ""
    ompl_seconds: float = float("nan")
    ompl_length: float = float("nan")
    ompl_solved: bool = False


# ---- the data ------------------------------------------------------------------------------
def cases(source: Path, scenes: list[str], first: int, count: int, folder: Path) -> list[Case]:
    """The requests and scenes ``first`` .. ``first + count - 1`` of each scene, from the
    tarball (extracted into ``folder``: its YAML files only) or a folder of ``SCENE_panda/``."""
    if source.is_file():
        pattern = re.compile(r"^problems/[a-z_]+_panda/(request|scene)\d{4}\.yaml$")
        with tarfile.open(source, "r:bz2") as tar:
            members = [m for m in tar.getmembers() if m.isfile() and pattern.match(m.name)]
            tar.extractall(folder, members=members, filter="data")
        source = folder / "problems"
    out = []
    for scene in scenes:
        for i in range(first, first + count):
            request = source / f"{scene}_panda" / f"request{i:04d}.yaml"
            world = source / f"{scene}_panda" / f"scene{i:04d}.yaml"
            if request.is_file() and world.is_file():
                out.append(Case(scene, i, str(request), str(world)))
    return out


# ---- the independent check -------------------------------------------------------------------
class Spherized:
    """VAMP's spherized Panda: its 7 joints' FK (Pinocchio, from the URDF text) and its
    collision spheres (read here from the URDF's <collision> spheres)."""

    def __init__(self, urdf: Path) -> None:
        import pinocchio as pin

        text = urdf.read_text()
        self.pin = pin
        self.model = pin.buildModelFromXML(text)
        self.data = self.model.createData()
        self.lower = np.array(self.model.lowerPositionLimit)
        self.upper = np.array(self.model.upperPositionLimit)
        spheres = []
        for link in ET.fromstring(text).iter("link"):
            for collision in link.iter("collision"):
                sphere = collision.find("geometry/sphere")
                if sphere is None:
                    continue
                origin = collision.find("origin")
                xyz = [0.0, 0.0, 0.0] if origin is None else [
                    float(v) for v in origin.get("xyz", "0 0 0").split()]
                spheres.append((link.get("name"), np.array(xyz), float(sphere.get("radius"))))
        frames = [self.model.frames[self.model.getFrameId(name)] for name, _, _ in spheres]
        # each centre in its parent joint's frame: the joints alone are read per configuration
        self.joint = np.array([int(f.parentJoint) for f in frames])
        self.local = np.array([f.placement.act(c) for f, (_, c, _) in zip(frames, spheres,
                                                                          strict=True)])
        self.radius = np.array([r for _, _, r in spheres])

    def centres(self, q: np.ndarray) -> np.ndarray:
        """The spheres' world centres (S, 3) at joint values q (7,)."""
        self.pin.forwardKinematics(self.model, self.data, q)
        placed = [self.data.oMi[j] for j in range(self.model.njoints)]
        R = np.array([m.rotation for m in placed])[self.joint]
        t = np.array([m.translation for m in placed])[self.joint]
        return np.einsum("sij,sj->si", R, self.local) + t


def vector(v: dict | list, keys: str) -> list[float]:
    """A MoveIt point or quaternion, as a mapping or a list ([x, y, z(, w)])."""
    return [float(v[k]) for k in keys] if isinstance(v, dict) else [float(x) for x in v]


def rotation(q: dict | list) -> np.ndarray:
    x, y, z, w = vector(q, "xyzw")
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def scene_shapes(path: Path) -> list[tuple[str, np.ndarray, np.ndarray, list[float]]]:
    """(kind, centre, R, dimensions) of every box and cylinder of a PlanningScene."""
    data = yaml.safe_load(Path(path).read_text())
    out = []
    for obj in data["world"]["collision_objects"]:
        base_p, base_R = np.zeros(3), np.eye(3)
        if "pose" in obj:
            base_p = np.array(vector(obj["pose"]["position"], "xyz"))
            base_R = rotation(obj["pose"]["orientation"])
        for prim, pose in zip(obj["primitives"], obj["primitive_poses"], strict=True):
            kind = {1: "box", 3: "cylinder"}.get(prim["type"], prim["type"])
            p = np.array(vector(pose["position"], "xyz"))
            out.append((kind, base_p + base_R @ p, base_R @ rotation(pose["orientation"]),
                        [float(v) for v in prim["dimensions"]]))
    return out


def distances(points: np.ndarray, shapes: list) -> np.ndarray:
    """The least signed distance of points (P, 3) to the shapes, shape (P,)."""
    best = np.full(len(points), np.inf)
    for kind, c, R, dims in shapes:
        z = (points - c) @ R  # the shape's own coordinates
        if kind == "box":
            h = np.array(dims) / 2
            q = np.abs(z) - h
            d = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        elif kind == "cylinder":
            height, radius = dims
            a = np.hypot(z[:, 0], z[:, 1]) - radius
            b = np.abs(z[:, 2]) - height / 2
            d = np.hypot(np.maximum(a, 0), np.maximum(b, 0)) + np.minimum(np.maximum(a, b), 0)
        else:
            raise ValueError(f"no {kind} in this set")
        best = np.minimum(best, d)
    return best


def independent(robot: Spherized, shapes: list, path: np.ndarray) -> tuple[float, float]:
    """(the least clearance of the spheres along the path, cut in CUT per interval, the
    largest joint-limit excess)."""
    s = np.linspace(0, 1, CUT + 1)[:-1]
    dense = np.vstack([a + s[:, None] * (b - a) for a, b in zip(path[:-1], path[1:],
                                                                strict=True)] + [path[-1:]])
    centres = np.stack([robot.centres(q) for q in dense])  # (D, S, 3)
    gaps = distances(centres.reshape(-1, 3), shapes).reshape(len(dense), -1) - robot.radius
    least = float(gaps.min())
    excess = float(np.maximum(np.maximum(robot.lower - dense, dense - robot.upper), 0).max())
    return least, excess


def replayed_error(f) -> float:
    """|x(1) - goal| of the delivered controls replayed here: an imported request has no
    tasks, so its controls are the joint velocities (q' = u) and the path's end is the start
    plus the exact integral of the stored control (``corrected/knots_*``, else ``controls/``:
    their cubic spline, or their Chebyshev interpolant), independently of the tool's own
    integration (DOP853 at rtol 1e-10 leaves a few 1e-8 on these paths)."""
    group = f["corrected"] if "corrected/knots_u" in f else f["controls"]
    t, u = group["knots_t"][()], group["knots_u"][()]
    how = str(group["knots_u"].attrs.get("interpolation", "cubic_spline"))
    if how == "chebyshev":
        total = np.array([np.polynomial.Chebyshev.fit(t, u[:, j], len(t) - 1, domain=[0, 1])
                          .integ(lbnd=0)(1.0) for j in range(u.shape[1])])
    else:
        from scipy.interpolate import CubicSpline

        total = CubicSpline(t, u, axis=0).integrate(t[0], t[-1])
    path = f["path"][()]
    return float(np.abs(path[0] + total - path[-1]).max())


# ---- the runs ------------------------------------------------------------------------------
def ours(case: Case, folder: Path, robot: Spherized) -> Outcome:
    import h5py

    from motionsketch_cli.cli.app import run
    from motionsketch_cli.errors import ProblemError
    from motionsketch_cli.io.moveit import import_moveit

    out = Outcome(case.scene, case.index)
    problem = folder / f"{case.scene}_{case.index:04d}.yaml"
    try:
        import_moveit(Path(case.request), Path(case.world), problem)
    except ProblemError as exc:
        out.note = f"import refused: {exc}"
        return out
    result = problem.with_suffix(".h5")
    begin = time.perf_counter()
    out.exit = run(["solve", str(problem), "-o", str(result), "-q"])
    out.seconds = time.perf_counter() - begin
    if not result.exists():
        out.note = "no result"
        return out
    with h5py.File(result, "r") as f:
        out.status = str(f.attrs["status"])
        path = f["corrected/x"][()] if "corrected/x" in f else f["followed/x"][()]
        out.final_error = replayed_error(f)
        planned = f["path"][()]
    out.clearance, out.limit_excess = independent(robot, scene_shapes(Path(case.world)), path)
    out.length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    if len(planned) > 4:
        h = 1.0 / (len(planned) - 1)
        out.jerk = float(np.abs(np.diff(planned, 3, axis=0) / h**3).max())
    out.success = (out.exit == 0 and out.clearance > 0 and out.limit_excess <= 0
                   and out.final_error <= LANDED)
    return out


def ompl_baseline(case: Case, folder: Path, seconds: float, out: Outcome) -> None:
    """RRT-Connect + simplifySolution on the imported problem's states and checker."""
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    from motionsketch_cli import load_problem
    from motionsketch_cli.backends.pinocchio.checker import Checker

    problem = folder / f"{case.scene}_{case.index:04d}.yaml"
    if not problem.exists():
        return
    from motionsketch_cli.errors import ProblemError

    try:
        loaded = load_problem(problem)  # (its own sketch is planned too: a planner's miss)
    except ProblemError:
        return
    kin = loaded.system.kinematics
    checker = Checker(kin, loaded.obstacles, loaded.system.self_pairs)
    n = len(loaded.start)
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(kin.lower[i]))
        bounds.setHigh(i, float(kin.upper[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(
        lambda s: bool(checker.valid(np.array([[s[i] for i in range(n)]]))[0]))
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(0.005)
    ends = space.allocState(), space.allocState()
    for i in range(n):
        ends[0][i], ends[1][i] = float(loaded.start[i]), float(loaded.goal[i])
    setup.setStartAndGoalStates(*ends)
    setup.setPlanner(og.RRTConnect(info))
    begin = time.perf_counter()
    solved = setup.solve(seconds)
    if solved and setup.haveExactSolutionPath():
        setup.simplifySolution(1.0)
        out.ompl_seconds = time.perf_counter() - begin
        path = setup.getSolutionPath()
        q = np.array([[path.getState(k)[i] for i in range(n)]
                      for k in range(path.getStateCount())])
        out.ompl_length = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
        out.ompl_solved = True
    else:
        out.ompl_seconds = time.perf_counter() - begin


def summary(outcomes: list[Outcome], with_ompl: bool) -> str:
    """The markdown table: per scene and over all, msketch's success, median and p95 wall
    time, median path length and largest jerk (of its successes), OMPL's beside it, and the
    median over the requests of msketch's time over OMPL's."""
    nan = float("nan")

    def row(name: str, rows: list[Outcome]) -> str:
        done = [o for o in rows if o.success]
        t = np.array([o.seconds for o in rows if np.isfinite(o.seconds)])
        cells = [name, f"{len(done)}/{len(rows)}",
                 f"{np.median(t):.2f}" if len(t) else "-",
                 f"{np.percentile(t, 95):.2f}" if len(t) else "-",
                 f"{np.median([o.length for o in done]):.2f}" if done else "-",
                 f"{np.median([o.jerk for o in done]):.3g}" if done else "-"]
        if with_ompl:
            solved = [o for o in rows if o.ompl_solved]
            ot = np.array([o.ompl_seconds for o in solved])
            # per request, msketch's time over OMPL's in the same minute: the machine's speed
            # cancels (a slow day slows both)
            ratio = [o.seconds / o.ompl_seconds for o in solved
                     if np.isfinite(o.seconds) and o.ompl_seconds > 0]
            cells += [f"{len(solved)}/{len(rows)}",
                      f"{(np.median(ot) if len(ot) else nan):.3f}",
                      f"{(np.percentile(ot, 95) if len(ot) else nan):.3f}",
                      f"{np.median([o.ompl_length for o in solved]):.2f}" if solved else "-",
                      f"{np.median(ratio):.1f}" if ratio else "-"]
        return "| " + " | ".join(cells) + " |"

    head = ["scene", "msketch", "median s", "p95 s", "length", "max jerk"]
    if with_ompl:
        head += ["OMPL RRT-Connect", "median s", "p95 s", "length", "median msketch / OMPL"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scene in dict.fromkeys(o.scene for o in outcomes):
        lines.append(row(scene, [o for o in outcomes if o.scene == scene]))
    lines.append(row("all", outcomes))
    return "\n".join(lines)


_ROBOT: list = []


def _run(item: tuple[Case, Path, float | None]) -> Outcome:
    """One case: msketch, then OMPL where ``item``'s time is given (in a worker: the
    spherized robot read once per process)."""
    case, folder, ompl_time = item
    if not _ROBOT:
        _ROBOT.append(Spherized(SPHERIZED))
    outcome = ours(case, folder, _ROBOT[0])
    if ompl_time is not None:
        ompl_baseline(case, folder, ompl_time, outcome)
    return outcome


def _report(outcome: Outcome) -> Outcome:
    print(f"{outcome.scene} {outcome.index:04d}: exit {outcome.exit} {outcome.status} "
          f"{outcome.seconds:.2f} s clearance {outcome.clearance:.3g} landed "
          f"{outcome.final_error:.2g} {'ok' if outcome.success else 'FAILED'} "
          f"{outcome.note}", flush=True)
    return outcome


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=Path, default=TARBALL)
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), choices=SCENES)
    parser.add_argument("--first", type=int, default=1)
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--ompl-time", type=float, default=10.0)
    parser.add_argument("--no-ompl", action="store_true")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--jobs", type=int, default=1,
                        help="cases solved at once, each in its own process (the times are "
                             "then measured with that many sharing the cores)")
    args = parser.parse_args(argv)
    import importlib.util

    with_ompl = not args.no_ompl and importlib.util.find_spec("ompl") is not None
    outcomes = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        todo = cases(args.problems, args.scenes, args.first, args.count, folder / "data")
        work = [(case, folder, args.ompl_time if with_ompl else None) for case in todo]
        if args.jobs > 1:  # each case on a core of its own: no native threads beside it
            import multiprocessing
            import os

            os.environ.setdefault("MSKETCH_NATIVE_THREADS", "1")

            with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
                runs = pool.imap(_run, work)
                outcomes = [_report(outcome) for outcome in runs]
        else:
            outcomes = [_report(_run(item)) for item in work]
    print()
    print(summary(outcomes, with_ompl))
    print(f"published: {PUBLISHED}")
    if args.json is not None:
        args.json.write_text(json.dumps([asdict(o) for o in outcomes], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
