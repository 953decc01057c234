"""Benchmark: PHLAME's Kinova Gen3 worlds, kinematic (issue 31's Kinova target), one run.

    python scripts/bench_kinova.py --phlame PATH [--cases 1 2 ...] [--json FILE]

PATH is a checkout of roahmlab/PHLAME (or its git directory: files are then read with
``git show``); not shipped here, as that repository states no licence.  Each case is
``Phlame_comparisons/kinova_hard_obstacles/test_easy_N.mat``: start and goal the first and
last rows of ``q_traj`` (rest to rest), the spheres of ``obs_mat_values`` (x, y, z, r: 5 of
9 cm), on ``Phlame_comparisons/urdfs/kinova-gen3/kinova.urdf``.  The conversion, written
out so that anyone can repeat it: the URDF's collision meshes found in its ``meshes/`` folder
by name regardless of case (the URDF says ``.STL``, the folder holds ``.stl``), a collision
element whose mesh is absent or holds no surface dropped (the end effector's OBJ), the
problem in joint space with the link spheres fitted to the meshes (``robot.collision``'s
default), ``self_collision: false`` (the URDF ships no SRDF, and its fitted base and first
arm link overlap at one goal), and every obstacle's ``allowed_links: [base_link]``: the base
is fixed to the world and PHLAME's worlds put a sphere into it (case 4, 5 cm deep), which no
motion changes; every moving link is kept clear.

Each problem is solved by ``msketch solve`` in this process (the native libraries built
once before the first case; the whole command timed: reading, the planner's sketch where the
straight line collides, the solve, the landing, the checks, the file).  A case succeeds where
the command exits 0 and, independently of the tool's numbers, the delivered path's link
spheres (placed here by Pinocchio from the stored spheres' frames, at 16 points an interval)
keep clear of the world spheres, and the path lands within 1e-8.  PHLAME's own figures
(RA-L 2025, dynamic, Xeon Platinum 8170M) are quoted beside: 0.297 +- 0.049 s with the 5
spheres, the joint frames kept from them.
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

CASES = "Phlame_comparisons/kinova_hard_obstacles/test_easy_{}.mat"
URDF = "Phlame_comparisons/urdfs/kinova-gen3/kinova.urdf"
CUT = 16
LANDED = 1e-8
PUBLISHED = "PHLAME (dynamic, joint frames kept from the spheres): 0.297 +- 0.049 s"


@dataclass
class Outcome:
    case: int
    exit: int = -1
    status: str = ""
    seconds: float = float("nan")
    clearance: float = float("nan")
    final_error: float = float("nan")
    success: bool = False
    note: str = ""


class Source:
    """The PHLAME files, from a checkout or a git directory."""

    def __init__(self, path: Path) -> None:
        self.path, self.git = path, not (path / "Phlame_comparisons").is_dir()

    def read(self, name: str) -> bytes | None:
        if not self.git:
            file = self.path / name
            return file.read_bytes() if file.is_file() else None
        done = subprocess.run(["git", "--git-dir", str(self.path), "show", f"HEAD:{name}"],
                              capture_output=True, check=False)
        return done.stdout if done.returncode == 0 else None

    def names(self, folder: str) -> list[str]:
        if not self.git:
            return [p.name for p in (self.path / folder).iterdir()]
        done = subprocess.run(["git", "--git-dir", str(self.path), "ls-tree", "--name-only",
                               f"HEAD:{folder}"], capture_output=True, text=True, check=False)
        return done.stdout.split()


def robot(source: Source, out: Path) -> list[str]:
    """The URDF and its collision meshes written to ``out``; what was dropped."""
    import trimesh

    root = ET.fromstring(source.read(URDF))
    folder = URDF.rsplit("/", 1)[0]
    known = {name.lower(): name for name in source.names(f"{folder}/meshes")}
    (out / "meshes").mkdir(exist_ok=True)
    dropped = []
    for link in root.iter("link"):
        for element in list(link.iter("collision")):
            mesh = element.find("geometry/mesh")
            if mesh is None:
                continue
            name = mesh.get("filename", "").split("/")[-1]
            found = known.get(name.lower())
            data = source.read(f"{folder}/meshes/{found}") if found else None
            try:
                loaded = trimesh.load(io.BytesIO(data), file_type=found.rsplit(".", 1)[-1],
                                      force="mesh") if data else None
                empty = loaded is None or len(loaded.vertices) < 4
            except Exception:  # noqa: BLE001 -- trimesh's errors for bad files vary
                empty = True
            if empty:
                link.remove(element)
                dropped.append(f"{link.get('name')} ({name})")
                continue
            (out / "meshes" / found).write_bytes(data)
            mesh.set("filename", f"meshes/{found}")
    ET.ElementTree(root).write(out / "kinova.urdf")
    return dropped


def problem(source: Source, case: int, out: Path) -> tuple[Path, np.ndarray] | None:
    """The problem file of case ``case`` (and its world spheres), or None without it."""
    from scipy.io import loadmat

    data = source.read(CASES.format(case))
    if data is None:
        return None
    mat = out / f"easy_{case}.mat"
    mat.write_bytes(data)
    found = loadmat(mat)
    q, world = found["q_traj"], np.asarray(found["obs_mat_values"], dtype=float).T
    lines = [f"name: kinova_easy_{case}", "robot: {urdf: kinova.urdf, self_collision: false}",
             f"start: {[float(v) for v in q[0]]}", f"goal: {[float(v) for v in q[-1]]}",
             "obstacles:"]
    lines += [f"  - {{type: sphere, center: {[float(v) for v in w[:3]]}, radius: {w[3]}, "
              "allowed_links: [base_link]}" for w in world]
    path = out / f"easy_{case}.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path, world


def independent(result: Path, problem_file: Path, urdf: Path, world: np.ndarray
                ) -> tuple[float, float]:
    """(the least clearance of the delivered path's link spheres to the world spheres,
    its end's distance to the goal): the spheres of the problem's collision model (its links,
    centres and radii) placed by Pinocchio from a model of its own, the path cut in CUT
    between its points; the base's spheres left out (allowed)."""
    import h5py
    import pinocchio as pin
    from scipy.interpolate import CubicSpline

    from motionsketch_cli import load_problem

    loaded = load_problem(problem_file)
    with h5py.File(result, "r") as f:
        x = f["corrected/x"][()] if "corrected/x" in f else f["followed/x"][()]
        t = f["t"][()]
    spheres = [s for s in loaded.system.body.spheres if s.link != "base_link"]
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    ids = [model.getFrameId(s.link, pin.BODY) for s in spheres]
    local = np.array([s.center for s in spheres])
    radii = np.array([s.radius for s in spheres])
    dense = CubicSpline(t, x, axis=0)(np.linspace(0.0, 1.0, CUT * (len(t) - 1) + 1))
    least = np.inf
    for q in dense:
        pin.framesForwardKinematics(model, data, q)
        points = np.array([data.oMf[f].act(c) for f, c in zip(ids, local, strict=True)])
        d = np.linalg.norm(points[:, None] - world[None, :, :3], axis=2)
        least = min(least, float((d - radii[:, None] - world[None, :, 3]).min()))
    return least, float(np.linalg.norm(x[-1] - loaded.goal))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phlame", type=Path, required=True,
                        help="a checkout of roahmlab/PHLAME, or its git directory")
    parser.add_argument("--cases", type=int, nargs="+", default=list(range(1, 11)))
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    from motionsketch_cli.cli.app import run

    source = Source(args.phlame)
    found = source.read(URDF) is not None
    if not found:
        print(f"no PHLAME files under {args.phlame} ({URDF}): no case to run")
    outcomes = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        if found:
            dropped = robot(source, out)
            print(f"collision elements dropped (no surface): {', '.join(dropped) or 'none'}")
        for i, case in enumerate(args.cases if found else []):
            made = problem(source, case, out)
            outcome = Outcome(case)
            if made is None:
                outcome.note = "no such case"
                outcomes.append(outcome)
                continue
            path, world = made
            result = path.with_suffix(".h5")
            if i == 0:  # the native libraries and the fitted spheres, built once
                run(["solve", str(path), "-o", str(out / "warm.h5"), "-q"])
            begin = time.perf_counter()
            outcome.exit = run(["solve", str(path), "-o", str(result), "-q"])
            outcome.seconds = time.perf_counter() - begin
            if result.exists():
                import h5py

                with h5py.File(result, "r") as f:
                    outcome.status = str(f.attrs["status"])
                outcome.clearance, outcome.final_error = independent(
                    result, path, out / "kinova.urdf", world)
            outcome.success = (outcome.exit == 0 and outcome.clearance > 0
                               and outcome.final_error <= LANDED)
            print(f"easy {case}: exit {outcome.exit} {outcome.status} {outcome.seconds:.2f} s "
                  f"clearance {outcome.clearance:.3g} landed {outcome.final_error:.2g} "
                  f"{'ok' if outcome.success else 'FAILED'}", flush=True)
            outcomes.append(outcome)
    seconds = np.array([o.seconds for o in outcomes if np.isfinite(o.seconds)])
    done = [o for o in outcomes if o.success]
    print()
    print("| cases | succeed | median s | max s | least clearance m |")
    print("|---|---:|---:|---:|---:|")
    print(f"| {len(outcomes)} | {len(done)} | "
          f"{np.median(seconds) if len(seconds) else float('nan'):.3f} | "
          f"{seconds.max() if len(seconds) else float('nan'):.3f} | "
          f"{min((o.clearance for o in done), default=float('nan')):.3g} |")
    print(f"published: {PUBLISHED}")
    if args.json is not None:
        args.json.write_text(json.dumps([asdict(o) for o in outcomes], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
