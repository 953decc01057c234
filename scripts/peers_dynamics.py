"""Peer for robot dynamics from a URDF: CasADi + IPOPT on the same minimum-effort transfer.

    python scripts/peers_dynamics.py (--urdf ROBOT.urdf | --model NAME) --start Q0 --goal Q1
        [--T 2] [--N 100]

The pin wheel has no ``pinocchio.casadi``, so the dynamics are built in CasADi SX as a CasADi
user would without Pinocchio's CasADi bindings: the recursive Newton-Euler algorithm
(Featherstone's, in Pinocchio's conventions: motions (v, w), forces (f, n), each joint's
frame placed in its parent's by its joint placement and its motion) from the model's joint
placements, axes and link inertias.  :func:`check` compares the forward dynamics it gives
(qdd = M^-1 (tau - RNEA(q, v, 0)), M's columns RNEA(q, 0, e_j) - RNEA(q, 0, 0)) with
Pinocchio's ``aba`` at random states (the self-check printed beside the numbers).

The optimal control problem, for the joints q, their velocities v and the torques tau:

    minimise   int_0^T |tau(t)|^2 dt
    subject to tau = RNEA(q, v, qdd),  (q, v)(0) = start,  (q, v)(T) = goal

in the inverse-dynamics form a robot's OCP is written in (no mass matrix inverted): q, v and
a = qdd at N nodes t_k = k h, h = T / (N - 1), trapezoidal collocation (q_k+1 - q_k = h/2
(v_k + v_k+1), v_k+1 - v_k = h/2 (a_k + a_k+1)), tau_k = RNEA(q_k, v_k, a_k) (one SX Function
mapped over the nodes, the NLP in MX), the effort by the trapezoidal rule; exact Hessian,
MUMPS, IPOPT's default tolerance, at most ``seconds`` of IPOPT's CPU time.  (RK4 multiple
shooting on the forward dynamics, :mod:`peers_drift`'s transcription, inverts M symbolically
in every stage: the Kinova's NLP took 16 GB in SX and 2.6 s an iteration in MX.)  The initial
guess is the smooth blend q(t) = q0 + (q1 - q0) (3 s^2 - 2 s^3), s = t / T, with its
derivatives.  Reported: the IPOPT call's wall time, the build's, iterations, status, the
effort, and the final-state error of the nodes' torques, linear between them, replayed by
Pinocchio's ``aba`` (RK4, sixteen steps an interval: not CasADi's own numbers).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from peers_robots import joint_motion, rotation  # noqa: E402


def _inertia_times(ca: Any, inertia: Any, lin: Any, ang: Any) -> tuple[Any, Any]:
    """The force I . (v, w) of a link's spatial inertia (mass m, centre c, rotational inertia
    I_c about it): f = m (v - c x w), n = I_c w + c x f."""
    m, c = float(inertia.mass), ca.SX(np.asarray(inertia.lever, dtype=float))
    F = m * (lin - ca.cross(c, ang))
    return F, ca.mtimes(ca.SX(np.asarray(inertia.inertia, dtype=float)), ang) + ca.cross(c, F)


def rnea(ca: Any, model: Any, q: Any, v: Any, a: Any) -> Any:
    """tau = RNEA(q, v, a) as an SX vector (the module docstring), with gravity."""
    J = model.njoints
    vel: list[Any] = [(ca.SX.zeros(3), ca.SX.zeros(3))]
    acc: list[Any] = [(-ca.SX(np.asarray(model.gravity.linear, dtype=float)), ca.SX.zeros(3))]
    place: list[Any] = [None]
    force: list[Any] = [None]
    for j in range(1, J):
        M = model.jointPlacements[j]
        kind, axis = joint_motion(model.joints[j])
        i = model.joints[j].idx_q
        R, p = ca.SX(M.rotation), ca.SX(M.translation)
        if kind == "revolute":
            R = ca.mtimes(R, rotation(ca, axis, q[i]))
            S = (ca.SX.zeros(3), ca.SX(axis))
        else:
            p = p + ca.mtimes(R, ca.SX(axis)) * q[i]
            S = (ca.SX(axis), ca.SX.zeros(3))
        place.append((R, p))
        # the parent's motion in this joint's frame: M^-1 . (v, w) = (R^T (v - p x w), R^T w)
        vp, wp = vel[model.parents[j]]
        ap, bp = acc[model.parents[j]]
        vi = ca.mtimes(R.T, vp - ca.cross(p, wp)) + S[0] * v[i]
        wi = ca.mtimes(R.T, wp) + S[1] * v[i]
        ai = ca.mtimes(R.T, ap - ca.cross(p, bp)) + S[0] * a[i]
        bi = ca.mtimes(R.T, bp) + S[1] * a[i]
        # + v_i x (S qd): (w x s_v + v x s_w, w x s_w)
        ai = ai + ca.cross(wi, S[0] * v[i]) + ca.cross(vi, S[1] * v[i])
        bi = bi + ca.cross(wi, S[1] * v[i])
        vel.append((vi, wi))
        acc.append((ai, bi))
        Fa, Na = _inertia_times(ca, model.inertias[j], ai, bi)
        Fv, Nv = _inertia_times(ca, model.inertias[j], vi, wi)
        # f = I a + v x* I v: (w x F, w x N + v x F)
        force.append((Fa + ca.cross(wi, Fv), Na + ca.cross(wi, Nv) + ca.cross(vi, Fv)))
    tau = [None] * model.nv
    for j in range(J - 1, 0, -1):
        kind, axis = joint_motion(model.joints[j])
        F, N = force[j]
        i = model.joints[j].idx_q
        tau[i] = ca.dot(ca.SX(axis), N if kind == "revolute" else F)
        parent = model.parents[j]
        if parent > 0:  # M . (f, n) = (R f, R n + p x R f)
            R, p = place[j]
            Fp = ca.mtimes(R, F)
            Pf, Pn = force[parent]
            force[parent] = (Pf + Fp, Pn + ca.mtimes(R, N) + ca.cross(p, Fp))
    return ca.vertcat(*tau)


def forward(ca: Any, model: Any) -> Any:
    """The CasADi Function f(x, u) = (v, M^-1 (u - RNEA(q, v, 0)))."""
    n = model.nv
    x, u = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n)
    q, v = x[:n], x[n:]
    zero = ca.SX.zeros(n)
    bias = rnea(ca, model, q, v, zero)
    gravity = rnea(ca, model, q, zero, zero)
    columns = [rnea(ca, model, q, zero, ca.SX(np.eye(n)[j])) - gravity for j in range(n)]
    M = ca.horzcat(*columns)
    return ca.Function("f", [x, u], [ca.vertcat(v, ca.solve(M, u - bias))])


def check(model: Any, f: Any, samples: int = 10, seed: int = 0) -> float:
    """The largest |f - (v, aba)| at random states and torques (relative to |aba|)."""
    import pinocchio as pin

    data = model.createData()
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(samples):
        q, v, u = (rng.uniform(-1.5, 1.5, model.nv) for _ in range(3))
        mine = np.asarray(f(np.concatenate([q, v]), u)).ravel()[model.nv:]
        theirs = pin.aba(model, data, q, v, u)
        worst = max(worst, float(np.abs(mine - theirs).max() / (1 + np.abs(theirs).max())))
    return worst


def replay(model: Any, x0: np.ndarray, t: np.ndarray, control: Any, substeps: int = 16
           ) -> np.ndarray:
    """The state at t[-1] of the torques ``control(s)`` from ``x0`` at t[0], by Pinocchio's
    ``aba`` in RK4 steps, ``substeps`` an interval of ``t`` (the knots, where the torques may
    bend)."""
    import pinocchio as pin

    data = model.createData()
    n = model.nv

    def xdot(s: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[n:], pin.aba(model, data, x[:n], x[n:], control(s))])

    x = np.asarray(x0, dtype=float)
    for a, b in zip(t[:-1], t[1:], strict=True):
        h = (b - a) / substeps
        for i in range(substeps):
            s = a + i * h
            k1 = xdot(s, x)
            k2 = xdot(s + h / 2, x + h / 2 * k1)
            k3 = xdot(s + h / 2, x + h / 2 * k2)
            k4 = xdot(s + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def solve(model: Any, start: np.ndarray, goal: np.ndarray, T: float = 2.0, N: int = 100,
          seconds: float = 60.0, torque_limits: np.ndarray | None = None) -> dict[str, Any]:
    """CasADi + IPOPT on the transfer from ``start`` to ``goal`` (each (q, v), 2n) of the
    Pinocchio ``model`` over ``T`` on ``N`` nodes (the module docstring); with
    ``torque_limits`` (n,), |tau_i| <= limit_i at every node."""
    import casadi as ca
    import pinocchio as pin

    n = model.nv
    if model.nq != n:
        raise ValueError("the peer takes joints of one coordinate each (nq = nv)")
    begin = time.perf_counter()
    q_, v_, a_ = (ca.SX.sym(name, n) for name in "qva")
    tau = ca.Function("tau", [q_, v_, a_], [rnea(ca, model, q_, v_, a_)])
    h = T / (N - 1)
    Q, V, A = (ca.MX.sym(name, n, N) for name in "QVA")
    torques = tau.map(N)(Q, V, A)  # (n, N)
    weights = np.full(N, h)
    weights[[0, -1]] = h / 2  # the trapezoidal rule of int |tau|^2
    g = ca.vertcat(ca.vec(Q[:, 1:] - Q[:, :-1] - h / 2 * (V[:, 1:] + V[:, :-1])),
                   ca.vec(V[:, 1:] - V[:, :-1] - h / 2 * (A[:, 1:] + A[:, :-1])),
                   Q[:, 0] - start[:n], V[:, 0] - start[n:], Q[:, -1] - goal[:n],
                   V[:, -1] - goal[n:])
    effort = ca.sum2(ca.sum1(torques**2) * ca.DM(weights).T)
    lbg, ubg = np.zeros(g.shape[0]), np.zeros(g.shape[0])
    if torque_limits is not None:
        bound = np.tile(np.asarray(torque_limits, dtype=float), N)
        g = ca.vertcat(g, ca.vec(torques))
        lbg, ubg = np.concatenate([lbg, -bound]), np.concatenate([ubg, bound])
    nlp = {"x": ca.vertcat(ca.vec(Q), ca.vec(V), ca.vec(A)), "f": effort, "g": g}
    solver = ca.nlpsol("peer", "ipopt", nlp, {
        "print_time": False, "show_eval_warnings": False,  # a trial step's NaN: IPOPT's own
        "ipopt": {"print_level": 0, "max_cpu_time": float(seconds), "sb": "yes"}})
    built = time.perf_counter() - begin
    # the guess: the smooth blend, its velocities and accelerations
    s = np.linspace(0.0, 1.0, N)
    blend, rate = 3 * s**2 - 2 * s**3, (6 * s - 6 * s**2) / T
    q = start[:n] + np.outer(blend, goal[:n] - start[:n])
    qd = np.outer(rate, goal[:n] - start[:n])
    qdd = np.outer((6 - 12 * s) / T**2, goal[:n] - start[:n])
    guess = np.concatenate([q.T.ravel(), qd.T.ravel(), qdd.T.ravel()])  # column-major vec
    begin = time.perf_counter()
    out = solver(x0=guess, lbg=lbg, ubg=ubg)
    seconds_taken = time.perf_counter() - begin
    stats = solver.stats()
    w = np.asarray(out["x"]).ravel()
    Qo, Vo, Ao = (w[i * n * N:(i + 1) * n * N].reshape(N, n) for i in range(3))
    data = model.createData()
    taus = np.array([pin.rnea(model, data, Qo[k], Vo[k], Ao[k]) for k in range(N)])
    x0, nodes = np.asarray(start, dtype=float), np.linspace(0.0, T, N)

    def linear(s: float) -> np.ndarray:
        return np.array([np.interp(s, nodes, column) for column in taus.T])

    return {"time_s": seconds_taken, "build_s": built, "iterations": stats.get("iter_count"),
            "status": stats.get("return_status"), "success": bool(stats.get("success")),
            "effort": float(weights @ (taus**2).sum(axis=1)),
            # the torques at the nodes, linear between them, replayed
            "final_state_error": float(np.linalg.norm(replay(model, x0, nodes, linear) - goal)),
            "dynamics_check": check(model, forward(ca, model))}


def load_model(urdf: str | None = None, name: str | None = None) -> Any:
    """The Pinocchio model of a URDF file or of an example-robot-data robot."""
    import pinocchio as pin

    if urdf is not None:
        return pin.buildModelFromUrdf(str(urdf))
    import example_robot_data

    return example_robot_data.load(name).model


ROW = "| time_s | build_s | iterations | status | effort | final_state_error | dynamics_check |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    robot = parser.add_mutually_exclusive_group(required=True)
    robot.add_argument("--urdf", help="a URDF file")
    robot.add_argument("--model", help="an example-robot-data robot (double_pendulum, ...)")
    parser.add_argument("--start", type=float, nargs="+", required=True,
                        help="the joints at the start (at rest)")
    parser.add_argument("--goal", type=float, nargs="+", required=True,
                        help="the joints at the goal (at rest)")
    parser.add_argument("--T", type=float, default=2.0)
    parser.add_argument("--N", type=int, default=100)
    args = parser.parse_args()
    if len(args.start) != len(args.goal):
        raise SystemExit("start and goal differ in size")
    start, goal = (np.concatenate([np.asarray(q, dtype=float), np.zeros(len(q))])
                   for q in (args.start, args.goal))
    found = solve(load_model(args.urdf, args.model), start, goal, args.T, args.N)
    print(ROW)
    print("|" + "---|" * (ROW.count("|") - 1))
    print("| " + " | ".join(f"{found[key]:.4g}" if isinstance(found[key], float)
                            else str(found[key]) for key in ROW.strip("| ").split(" | ")) + " |")
    print(json.dumps(found))


if __name__ == "__main__":
    main()
