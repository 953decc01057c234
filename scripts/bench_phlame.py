"""Benchmark: robot dynamics on PHLAME's public scenarios (issue 33), msketch beside CasADi +
IPOPT on the same transfer, in one run.

    python scripts/bench_phlame.py --phlame PATH [--pendulums 1 2 3 4 5] [--kinova 1 ... 10]
        [--kinova-obstacles 1 ... 10] [--digit stretch step] [--timeout 30] [--points 200]
        [--peer-nodes 100] [--no-peer] [--descent] [--k K] [--no-velocity-limits]
        [--no-torque-limits] [--json FILE]

PATH is a checkout of roahmlab/PHLAME or its git directory (``Phlame_comparisons/``: the
pendulum chains' ``pen-N.urdf`` and ``scenario_pendulum_swingup_n_links=N.mat``, the Kinova
Gen3's ``kinova.urdf`` with ``kinova_saved_random_worlds/scenario_I_no_obs.mat`` and
``kinova_hard_obstacles/test_easy_I.mat`` (5 spheres of 9 cm), the pinned Digit's URDF and
``scenario_stretch.mat`` / ``scenario_step.mat``).  Each scenario's first and last rows of
``q_traj`` are the start and the goal, with its ``qd_start`` and ``qd_end``, over T = 2 s
(PHLAME's ``t_total``); a goal outside the URDF's joint limits (the Digit's stretch: two
joints) is moved onto them, and said. The Kinova's spheres are kept from its joint
frames but the first (on the fixed base, where PHLAME's fourth world puts a sphere).  The
URDFs' velocity limits hold (msketch refuses a scenario that asks a joint to travel farther
than its limit allows in T, :mod:`backends.pinocchio.speeds`: Kinova 1, 2, 7, 8, 9), unless
``--no-velocity-limits`` lifts them to 1000 rad/s, PHLAME's problem (its planner ignores them);
so do the URDFs' effort limits (the Digit's are its motors', 0.9-12.5 N m before their gears),
unless ``--no-torque-limits`` lifts them to 1e6 N m.

msketch: the problem file ``robot: {urdf, dynamics: true}``, ``horizon: 2``, ``solver:
{method: steady, points}``, solved by ``msketch solve`` in a process of its own, the whole
command timed, stopped by SIGTERM after ``--timeout`` seconds (its result is written then).
Its delivered torques (the ``corrected`` group's knots, else the ``controls`` group's, as
the file says they are interpolated: ``io.store.stored_control``) are replayed here from the
start by Pinocchio's ``aba`` in RK4 steps, sixteen an interval between knots, an integrator
of this script's own: the final-state error reported is that replay's, not the tool's
number; the effort is int |u|^2 dt of the same torques (Simpson's rule on each interval).

CasADi + IPOPT (:mod:`peers_dynamics`: the RNEA in SX from the same URDF, inverse-dynamics
trapezoidal collocation on ``--peer-nodes`` nodes, IPOPT's CPU time capped at the timeout;
the msketch time is the whole command's, the peer's its IPOPT call's): its time, its effort
and its nodes' torques replayed by the same ``aba`` integrator; without obstacles (the peer
has none yet); the ratio of the times where both succeed.

Published on these scenarios (quoted, not measured here; PHLAME, RA-L 2025, a Xeon Platinum
8170M): pendulums of 1-5 links about 0.05-0.08 s; the Kinova 0.210 +- 0.025 s at an effort of
430 without obstacles, 0.297 +- 0.049 s at 902 with the spheres; Crocoddyl's and Aligator's
efforts on the Kinova 121 and 194; the pinned Digit under 5 s.  PHLAME lands to 0.05 only with
PD feedback in simulation.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import peers_dynamics  # noqa: E402 (imports CasADi only in its solve)
from bench_kinova import Source  # noqa: E402

BASE = "Phlame_comparisons"
PENDULUM = (f"{BASE}/urdfs/pendulums/pen-{{}}.urdf",
            f"{BASE}/pendulum_saved_worlds/scenario_pendulum_swingup_n_links={{}}.mat")
KINOVA_URDF = f"{BASE}/urdfs/kinova-gen3/kinova.urdf"
KINOVA = f"{BASE}/kinova_saved_random_worlds/scenario_{{}}_no_obs.mat"
KINOVA_OBSTACLES = f"{BASE}/kinova_hard_obstacles/test_easy_{{}}.mat"
DIGIT = (f"{BASE}/urdfs/digit/old-digit-v3-modified-pinned-fixed-meshes.urdf",
         f"{BASE}/digit_saved_pre_scenarios_and_scenarios/scenario_{{}}.mat")
HORIZON = 2.0
#: The largest robot the CasADi peer takes (joints).
PEER_JOINTS = 22
#: RK4 steps of the replay here an interval of the plan's grid (16: the replay's own error
#: below 1e-10 on these problems, where 4 left 3.9e-8 on the single pendulum).
SUBSTEPS = 16
#: The velocity limit (rad/s) of every joint with --no-velocity-limits.
LIFTED = 1000.0
#: The torque limit (N m) of every joint with --no-torque-limits.
LIFTED_TORQUE = 1e6
PUBLISHED = ("PHLAME: pendulums 1-5 about 0.05-0.08 s; Kinova 0.210 +- 0.025 s, effort 430 "
             "(with its spheres 0.297 +- 0.049 s, 902); Crocoddyl 121 and Aligator 194 on "
             "the Kinova; pinned Digit under 5 s")


@dataclass
class Row:
    case: str
    joints: int = 0
    exit: int | None = None
    status: str = ""
    seconds: float = float("nan")
    effort: float = float("nan")
    landed: float = float("nan")
    peer_seconds: float = float("nan")
    peer_status: str = ""
    peer_effort: float = float("nan")
    peer_landed: float = float("nan")
    note: str = ""


def bare_urdf(text: bytes) -> str:
    """The URDF without its visual and collision elements (the dynamics need neither)."""
    root = ET.fromstring(text)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in list(link.findall(tag)):
                link.remove(element)
    return ET.tostring(root, encoding="unicode")


def scenario(source: Source, name: str, out: Path) -> dict[str, np.ndarray] | None:
    """The .mat file ``name``'s arrays, or None where the checkout lacks it."""
    from scipy.io import loadmat

    data = source.read(name)
    if data is None:
        return None
    path = out / Path(name).name
    path.write_bytes(data)
    return loadmat(path)


def problem_text(name: str, urdf: Path, names: list[str], q0: np.ndarray, v0: np.ndarray,
                 q1: np.ndarray, v1: np.ndarray, points: int,
                 obstacles: np.ndarray | None = None, descent: bool = False,
                 k: float | None = None, speed: float | None = None,
                 torque: float | None = None) -> str:
    def state(q: np.ndarray, v: np.ndarray) -> str:
        pairs = [f"{j}: {float(a)!r}" for j, a in zip(names, q, strict=True)]
        pairs += [f"{j}_dot: {float(b)!r}" for j, b in zip(names, v, strict=True)]
        return "{" + ", ".join(pairs) + "}"

    lifted = ("" if speed is None else ", velocity_limits: {"
              + ", ".join(f"{j}: {speed:g}" for j in names) + "}")
    lifted += ("" if torque is None else ", torque_limits: {"
               + ", ".join(f"{j}: {torque:g}" for j in names) + "}")
    lines = [f"name: {name}", f"robot: {{urdf: {urdf.name}, dynamics: true{lifted}}}",
             f"horizon: {HORIZON}", f"start: {state(q0, v0)}", f"goal: {state(q1, v1)}",
             f"solver: {{method: steady, points: {points}"
             + (", descent: true" if descent else "")
             + (f", warm_k: {k:g}" if descent and k else "") + "}"]
    if k:
        lines.append(f"metric: {{k: {k:g}}}")
    if obstacles is not None:
        lines.append("obstacles:")
        lines += [f"  - {{type: sphere, center: {[float(c) for c in w[:3]]}, radius: "
                  f"{float(w[3])}, frames: [{', '.join(names[1:])}]}}" for w in obstacles]
    return "\n".join(lines) + "\n"


def effort(t: np.ndarray, control: Any) -> float:
    """int |u|^2 dt of the torques ``control(s)``, Simpson's rule on each interval of ``t``."""
    total = 0.0
    for a, b in zip(t[:-1], t[1:], strict=True):
        u0, um, u1 = (np.asarray(control(s), dtype=float) for s in (a, (a + b) / 2, b))
        total += (b - a) / 6 * float(u0 @ u0 + 4 * um @ um + u1 @ u1)
    return total


def run_msketch(path: Path, timeout: float) -> tuple[int | None, float, str]:
    """(exit code, wall seconds, its last line of stderr) of ``msketch solve`` on ``path``,
    SIGTERM after ``timeout`` seconds (then a kill 30 s later)."""
    out = path.with_suffix(".h5")
    command = [sys.executable, "-m", "motionsketch_cli", "solve", str(path), "-o", str(out),
               "-q"]
    begin = time.perf_counter()
    child = subprocess.Popen(command, cwd=path.parent, stderr=subprocess.PIPE, text=True,
                             env={**os.environ, "CI": "1"})
    try:
        _, err = child.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        child.send_signal(signal.SIGTERM)
        try:
            _, err = child.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            child.kill()
            _, err = child.communicate()
    seconds = time.perf_counter() - begin
    lines = [line for line in (err or "").splitlines() if line.strip()]
    return child.returncode, seconds, lines[-1] if lines else ""


def measure(row: Row, path: Path, model: Any, start: np.ndarray, goal: np.ndarray,
            spheres: bool, args: argparse.Namespace) -> None:
    """msketch on the problem file ``path`` and the peer on the same transfer (not with
    ``spheres``), into ``row``."""
    import h5py

    from motionsketch_cli.io.store import stored_control

    row.exit, row.seconds, last = run_msketch(path, args.timeout)
    result = path.with_suffix(".h5")
    if result.exists():
        with h5py.File(result, "r") as f:
            row.status = str(f.attrs.get("status", ""))
            group = "corrected" if "corrected/knots_t" in f else "controls"
            control = stored_control(f, group)
            t = f[f"{group}/knots_t"][()] if control is not None else None
        if control is not None:
            row.effort = effort(t, control)
            end = peers_dynamics.replay(model, start, t, control, SUBSTEPS)
            row.landed = float(np.linalg.norm(end - goal))
    else:
        row.note = last[:160]
    if args.no_peer or model.nv > PEER_JOINTS or spheres:
        row.peer_status = ("not run" if args.no_peer else "no obstacles in the peer" if spheres
                           else f"> {PEER_JOINTS} joints")
        return
    try:
        found = peers_dynamics.solve(model, start, goal, HORIZON, args.peer_nodes,
                                     seconds=args.timeout)
    except ImportError:
        row.peer_status = "no CasADi"
        return
    except Exception as exc:  # noqa: BLE001 -- a peer that fails is a row, not the run's end
        row.peer_status = f"failed: {type(exc).__name__}: {str(exc)[:80]}"
        return
    row.peer_seconds, row.peer_effort = found["time_s"], found["effort"]
    row.peer_status = str(found["status"])
    row.peer_landed = found["final_state_error"]


def cases(args: argparse.Namespace) -> list[tuple[str, str, str, bool]]:
    """(case, URDF name in the checkout, scenario name, whether its spheres are obstacles)
    of the run."""
    return [*((f"pendulum {n}", PENDULUM[0].format(n), PENDULUM[1].format(n), False)
              for n in args.pendulums),
            *((f"kinova {i}", KINOVA_URDF, KINOVA.format(i), False) for i in args.kinova),
            *((f"kinova obstacles {i}", KINOVA_URDF, KINOVA_OBSTACLES.format(i), True)
              for i in args.kinova_obstacles),
            *((f"digit {name}", DIGIT[0], DIGIT[1].format(name), False)
              for name in args.digit)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phlame", type=Path, required=True,
                        help="a checkout of roahmlab/PHLAME, or its git directory")
    parser.add_argument("--pendulums", type=int, nargs="*", default=[1, 2, 3, 4, 5])
    parser.add_argument("--kinova", type=int, nargs="*", default=list(range(1, 11)))
    parser.add_argument("--kinova-obstacles", type=int, nargs="*", default=list(range(1, 11)))
    parser.add_argument("--digit", nargs="*", default=["stretch", "step"])
    parser.add_argument("--timeout", type=float, default=30.0)
    parser.add_argument("--points", type=int, default=200)
    parser.add_argument("--peer-nodes", type=int, default=100)
    parser.add_argument("--no-peer", action="store_true")
    parser.add_argument("--descent", action="store_true",
                        help="msketch's steady solve by the descent on the action's squares "
                             "(solver.descent), at k = --k (warm_k too)")
    parser.add_argument("--k", type=float, default=None,
                        help="the penalty k of msketch's problem files (default: the tool's)")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--no-velocity-limits", action="store_true",
                        help="lift the URDFs' velocity limits (robot.velocity_limits of "
                             "1000 each): PHLAME's problem, whose planner does not know them")
    parser.add_argument("--no-torque-limits", action="store_true",
                        help="lift the URDFs' effort limits (robot.torque_limits of 1e6 "
                             "each): PHLAME's problem, whose planner does not know them")
    args = parser.parse_args(argv)
    import pinocchio as pin

    source = Source(args.phlame)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for case, urdf_name, mat_name, spheres in cases(args):
            row = Row(case)
            rows.append(row)
            text = source.read(urdf_name)
            mat = scenario(source, mat_name, out) if text is not None else None
            if mat is None:
                row.note = "not in the checkout"
                continue
            stem = case.replace(" ", "_")
            urdf = out / f"{stem}.urdf"
            urdf.write_text(bare_urdf(text))
            model = pin.buildModelFromUrdf(str(urdf))
            names = [model.names[j] for j in range(1, model.njoints)]
            row.joints = model.nv
            q = np.asarray(mat["q_traj"], dtype=float)
            zero = np.zeros(model.nv)
            v0 = np.asarray(mat.get("qd_start", zero), dtype=float).ravel()
            v1 = np.asarray(mat.get("qd_end", zero), dtype=float).ravel()
            q1 = np.clip(q[-1], model.lowerPositionLimit, model.upperPositionLimit)
            if not np.array_equal(q1, q[-1]):
                row.note = f"goal moved onto the limits of {int((q1 != q[-1]).sum())} joints"
            obstacles = np.asarray(mat["obs_mat_values"], dtype=float).T if spheres else None
            path = out / f"{stem}.yaml"
            path.write_text(problem_text(stem, urdf, names, q[0], v0, q1, v1, args.points,
                                         obstacles, args.descent, args.k,
                                         LIFTED if args.no_velocity_limits else None,
                                         LIFTED_TORQUE if args.no_torque_limits else None))
            start, goal = np.concatenate([q[0], v0]), np.concatenate([q1, v1])
            measure(row, path, model, start, goal, spheres, args)
            print(f"{case}: exit {row.exit} {row.status} {row.seconds:.2f} s, effort "
                  f"{row.effort:.4g}, landed {row.landed:.2g}; CasADi {row.peer_status} "
                  f"{row.peer_seconds:.3g} s, effort {row.peer_effort:.4g}, landed "
                  f"{row.peer_landed:.2g} {row.note}", flush=True)
    print()
    print("| case | joints | exit | status | msketch s | effort | landed | CasADi s | "
          "CasADi status | CasADi effort | CasADi landed | msketch/CasADi | note |")
    print("|---|---:|---:|---|---:|---:|---:|---:|---|---:|---:|---:|---|")
    for r in rows:
        both = r.exit == 0 and r.peer_status == "Solve_Succeeded"
        ratio = r.seconds / r.peer_seconds if both else float("nan")
        print(f"| {r.case} | {r.joints} | {r.exit} | {r.status} | {r.seconds:.3g} | "
              f"{r.effort:.4g} | {r.landed:.2g} | {r.peer_seconds:.3g} | {r.peer_status} | "
              f"{r.peer_effort:.4g} | {r.peer_landed:.2g} | {ratio:.3g} | {r.note} |")
    if not rows:
        print("| none | 0 | | | nan | nan | nan | nan | | nan | nan | nan | no case |")
    done = [r for r in rows if r.exit == 0 and r.landed <= 1e-8]
    print(f"\nexit 0 and landed within 1e-8 by the replay here: {len(done)} of {len(rows)}")
    print(f"published: {PUBLISHED}")
    if args.json is not None:
        args.json.write_text(json.dumps([asdict(r) for r in rows], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
