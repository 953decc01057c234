"""Benchmark: a swing-up under torque limits (issue 33, item 2), msketch beside CasADi + IPOPT
with the same bounds, in one run.

    python scripts/bench_torque.py [--limits 2.5 2.4 2.3 2.2 2.1] [--points 200]
        [--peer-nodes 400] [--timeout 60] [--no-peer]

The case: PHLAME's single pendulum (one link, 1 kg at 0.5 m from the joint, no rotational
inertia, gravity along -z) from hanging (-pi/2) to upright (pi/2), at rest, in T = 2 s; its
free optimum peaks at 2.92 N m.  Each limit L becomes ``robot.torque_limits`` (|tau| <= L).

msketch: ``msketch solve`` on the problem file in a process of its own, the whole command
timed; its delivered torques (the stored knots, as the file says they are interpolated)
sampled 64 times an interval for their peak, and replayed from the start by Pinocchio's
``aba`` in RK4 steps of this script's own (:func:`peers_dynamics.replay`): the final-state
error is that replay's; the effort int |u|^2 dt (Simpson's rule on each interval).

CasADi + IPOPT (:mod:`peers_dynamics`): inverse-dynamics trapezoidal collocation on
``--peer-nodes`` nodes with |tau| <= L at every node; its IPOPT time, status (infeasibility
detected is the reference's word that no plan exists), effort, and its torques replayed by the
same integrator.  The effort ratio is msketch's over the peer's where both succeed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import bench_phlame  # noqa: E402
import peers_dynamics  # noqa: E402

#: PHLAME's single pendulum (pen-1.urdf's physics), about y, its mass at the link's middle.
URDF = ('<?xml version="1.0"?><robot name="pendulum"><link name="base"/>'
        '<link name="link_1"><inertial><origin xyz="-0.5 0 0"/><mass value="1"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>'
        '<joint name="joint_1" type="revolute"><parent link="base"/><child link="link_1"/>'
        '<axis xyz="0 1 0"/><limit lower="-100" upper="100" effort="1000" velocity="1000"/>'
        '</joint></robot>')
START, GOAL, HORIZON = np.array([-np.pi / 2, 0.0]), np.array([np.pi / 2, 0.0]), 2.0


def problem_text(limit: float, points: int) -> str:
    """The swing-up's problem file under |tau| <= ``limit``."""
    return ("name: limited_swing_up\n"
            "robot: {urdf: pendulum.urdf, dynamics: true, "
            f"torque_limits: {{joint_1: {limit:g}}}}}\n"
            f"horizon: {HORIZON:g}\nstart: {{joint_1: -pi/2, joint_1_dot: 0}}\n"
            "goal: {joint_1: pi/2, joint_1_dot: 0}\n"
            f"solver: {{method: steady, points: {points}}}\n")


def peak(t: np.ndarray, control) -> float:
    """max |u| of the stored control on 64 points an interval of its knots."""
    fine = np.linspace(t[0], t[-1], 64 * (len(t) - 1) + 1)
    return float(np.abs(np.asarray([control(s) for s in fine])).max())


def row(limit: float, folder: Path, model, args: argparse.Namespace) -> list[str]:
    """The table's row of one limit."""
    import h5py

    from motionsketch_cli.io.store import stored_control

    path = folder / f"limit_{limit:g}.yaml"
    path.write_text(problem_text(limit, args.points))
    code, seconds, last = bench_phlame.run_msketch(path, args.timeout)
    cells = [f"{limit:g}", f"exit {code}"]
    result = path.with_suffix(".h5")
    if result.exists():
        with h5py.File(result, "r") as f:
            status = str(f.attrs.get("status", ""))
            group = "corrected" if "corrected/knots_t" in f else "controls"
            control = stored_control(f, group)
            t = f[f"{group}/knots_t"][()]
        end = peers_dynamics.replay(model, START, t, control, bench_phlame.SUBSTEPS)
        ours = bench_phlame.effort(t, control)
        cells += [status, f"{seconds:.2f}", f"{ours:.4f}", f"{peak(t, control):.4f}",
                  f"{np.linalg.norm(end - GOAL):.1e}"]
    else:
        ours = float("nan")
        cells += [last[:60], f"{seconds:.2f}", "-", "-", "-"]
    if args.no_peer:
        return cells + ["not run"] + ["-"] * 4
    try:
        found = peers_dynamics.solve(model, START, GOAL, HORIZON, args.peer_nodes,
                                     seconds=args.timeout, torque_limits=np.array([limit]))
    except ImportError:
        return cells + ["no CasADi"] + ["-"] * 4
    ratio = ours / found["effort"] if found["success"] else float("nan")
    return cells + [str(found["status"]), f"{found['time_s']:.2f}", f"{found['effort']:.4f}",
                    f"{found['final_state_error']:.1e}", f"{ratio:.4f}"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limits", type=float, nargs="+", default=[2.5, 2.4, 2.3, 2.2, 2.1])
    parser.add_argument("--points", type=int, default=200)
    parser.add_argument("--peer-nodes", type=int, default=400)
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--no-peer", action="store_true")
    args = parser.parse_args()
    header = ["limit N m", "msketch", "status", "whole command s", "effort", "peak |tau|",
              "replayed miss", "CasADi", "CasADi s", "CasADi effort", "CasADi replayed miss",
              "effort / CasADi's"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "pendulum.urdf").write_text(URDF)
        model = peers_dynamics.load_model(urdf=str(folder / "pendulum.urdf"))
        for limit in args.limits:
            print("| " + " | ".join(row(limit, folder, model, args)) + " |", flush=True)


if __name__ == "__main__":
    main()
