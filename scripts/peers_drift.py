"""Peer benchmark for systems with drift: CasADi + IPOPT, RK4 multiple shooting.

    python scripts/peers_drift.py [names...] [--N 100 200] [--repeats 3]
                                  [--guess consistent|line]

For a state x in R^n, controls u in R^p and a horizon T, the optimal control problem is
motionsketch's own::

    minimise   int_0^T |u(t)|^2 dt
    subject to xdot = f(x, u),  x(0) = start,  x(T) = goal        (no bounds on u)

on a uniform grid t_k = k h, k = 0, ..., N - 1, h = T / (N - 1).  Transcription: RK4
multiple shooting, as in CasADi's own examples -- states X_k at the N nodes, controls
U_k constant on each of the N - 1 intervals, one classical RK4 step per interval::

    k1 = f(X_k, U_k),            k2 = f(X_k + h/2 k1, U_k),
    k3 = f(X_k + h/2 k2, U_k),   k4 = f(X_k + h k3, U_k),
    X_{k+1} = X_k + h/6 (k1 + 2 k2 + 2 k3 + k4),           k = 0, ..., N - 2,
    X_0 = start,  X_{N-1} = goal,
    objective  h sum_k |U_k|^2   (int |u|^2 dt of the piecewise-constant controls, exact).

Written as a CasADi user would write it: the dynamics hard-coded in SX (one CasADi
Function f(x, u), the RK4 step mapped over the grid), ``nlpsol('ipopt')`` with the exact
Hessian (CasADi's AD), MUMPS and IPOPT's default tolerance 1e-8, ``print_level 0``.

Problems (:data:`PROBLEMS`):

* ``double_integrator``: x = (x, v), xdot = v, vdot = u; T = 1, (0, 0) -> (1, 0).  The
  continuous optimum is u = 6 - 12 t, energy 12.  RK4 integrates this linear system with
  constant input exactly, so the NLP is the continuous problem restricted to
  piecewise-constant u, whose optimum is U_k = (6 - 12 t_{k+1/2}) / (1 - h^2), energy
  12 / (1 - h^2) = 12 + 12 h^2 + O(h^4) (:func:`double_integrator_exact`; the self-check).
* ``dynamic_unicycle``: x = (x, y, theta, v, w), xdot = v cos theta, ydot = v sin theta,
  thetadot = w, vdot = u1, wdot = u2; T = 1, 0 -> (0, -1, 0, 0, 0) (a sideways move).
* ``cart_pole`` (Kelly 2017's swing-up): x = (x, th, x_dot, th_dot), th = 0 hanging down,
  cart m1 = 1, point-mass pole m2 = 0.3 at l = 0.5, g = 9.81, u the cart force; from the
  Lagrangian K = 1/2 (m1 + m2) x_dot^2 + m2 l cos(th) x_dot th_dot + 1/2 m2 l^2 th_dot^2,
  V = -m2 g l cos(th)::

      xdd  =  (l m2 sin(th) th_dot^2 + u + m2 g cos(th) sin(th)) / (m1 + m2 sin^2(th))
      thdd = -(l m2 cos(th) sin(th) th_dot^2 + u cos(th) + (m1 + m2) g sin(th))
              / (l m1 + l m2 sin^2(th))

  T = 2, (0, 0, 0, 0) -> (1, pi, 0, 0).
* ``double_pendulum`` (PHLAME's swing-up): two links of length 1, unit point masses at
  mid-link, both joints actuated (u = (tau1, tau2)); q1 the angle of link 1 from the x
  axis, q2 that of link 2 relative to link 1, gravity g = 9.81 along -y.  With
  c1 = 1/2 (cos q1, sin q1), c2 = (cos q1, sin q1) + 1/2 (cos(q1 + q2), sin(q1 + q2)),
  K = 1/2 |c1_dot|^2 + 1/2 |c2_dot|^2 = 1/2 qd^T M(q) qd and V = g (c1_y + c2_y), the
  Euler-Lagrange equations d/dt dK/dqd - dK/dq + dV/dq = tau are, in closed form,
  M(q) qdd = tau - C(q, qd) - grad V(q) with::

      M = [[3/2 + cos q2, 1/4 + 1/2 cos q2], [1/4 + 1/2 cos q2, 1/4]]
      C = 1/2 sin(q2) (-(2 q1_dot q2_dot + q2_dot^2), q1_dot^2)
      grad V = g (3/2 cos q1 + 1/2 cos(q1 + q2), 1/2 cos(q1 + q2))

  solved by Cramer's rule (det M = 5/16 - cos^2(q2) / 4 > 0).  The CLI checks it and the
  cart-pole against CasADi's AD of their Lagrangians, M = d^2 K / dqd^2 and
  M qdd = tau - (d^2 K / dqd dq) qd + dK/dq - dV/dq (:func:`check_dynamics`; they agree
  to ~1e-13).  Hard-coding pays: the AD-built right-hand side has 189 SX instructions
  against 53 and makes IPOPT's Hessian 7x and the solve 4.6x slower (N = 100).
  x = (q1, q2, q1_dot, q2_dot); T = 2, (-pi/2, 0, 0, 0) -> (pi/2, 0, 0, 0).
* ``planar_quadrotor``: x = (x, y, th, x_dot, y_dot, th_dot), thrusts u = (u1, u2), m = 1,
  arm l = 0.25, inertia J = 0.05, g = 9.81: xdd = -(u1 + u2) sin(th) / m,
  ydd = (u1 + u2) cos(th) / m - g, thdd = l (u1 - u2) / J; T = 2, 0 -> (2, 1, 0, 0, 0, 0).

Initial guess (``guess``):

* ``consistent`` (the default; the "sketch"): for the mechanical systems (every problem
  but the unicycle; their states are coordinates q then velocities) the cosine blend
  q(t) = q_0 + (q_T - q_0) (1 - cos(pi t / T)) / 2 and its exact time derivative as the
  velocities; for ``dynamic_unicycle`` the straight line in all states with
  theta = 0.5 sin(pi t / T) added (with theta identically 0 the guess is a stationary
  point: v and the sideways motion decouple).  Controls zero, except the quadrotor's,
  at hover, m g / 2 each.
* ``line``: the straight line start -> goal in the full state, zero controls.

Reported (:func:`solve_drift`): ``time_s``, the median wall time of the ``nlpsol`` call
alone over ``repeats`` solves from the same initial guess (building the SX graph and the
solver excluded; it is ``build_s``); ``energy``, h sum |U_k|^2; ``iterations``;
``status``, IPOPT's return status; ``replay_error``, |x(T) - goal| for the optimal
piecewise-constant controls integrated from the start by scipy's DOP853 at rtol 1e-10,
atol 1e-12, interval by interval (the number comparable to motionsketch's final-state
error; NaN where the integration fails); and the solution ``t`` (N,), ``X`` (N, n),
``U`` (N - 1, p).

Measured (CasADi 3.8.2, ``--repeats 3``; seconds, iterations, energy, replay error)::

    problem            N    consistent guess                   line guess
    double_integrator  100  0.002   1  12.001224  7e-16       the same
                       200  0.003   1  12.000303  1e-15       the same
    dynamic_unicycle   100  0.018   9  558.5384   2.7e-08     Infeasible_Problem_Detected
                       200  0.035   9  558.3093   1.6e-09     (theta = 0: a stationary point)
    cart_pole          100  0.025  11  58.8900    2.5e-04     0.026 11 58.8900 2.5e-04
                       200  0.051  11  58.8280    3.8e-06     0.082 17 57.9696 3.2e-06
    double_pendulum    100  0.145  35  45.5718    1.1e+01     0.095 35 50.0163 3.4e+00
                       200  1.125 117  45.8341    1.3e+00     0.644 85 48.8742 3.7e-01
    planar_quadrotor   100  0.013   4  102.8871   8.5e-07     0.015  8 102.8871 8.5e-07
                       200  0.023   4  102.8820   5.2e-08     0.028  8 102.8820 5.2e-08

(all "Solve_Succeeded" but the unicycle from the line).  The double integrator hits
12 / (1 - h^2) to 1e-14 (12.000075 at N = 400).  The cart-pole and the double pendulum
have several local minima, and which one IPOPT reaches depends on the guess and on N
(the line reproduces the reference optima 57.97 and 48.9-50.0).  The double pendulum's
replay errors are RK4's truncation error, not a spurious optimum: its optima whirl the
links at up to 16 (line) and 27 rad/s (consistent), which h = 0.01-0.02 does not
resolve, and the open-loop swing-up amplifies it; refined by warm starts (interpolated
N = 200 -> 400 -> 800) the consistent guess's optimum converges to energy 45.768 with
replay error 0.12 -> 4.2e-3, the line's to 48.860 with 8.0e-3 -> 9.9e-5.  The
pendulum's iterations are sensitive to round-off: with the AD-built dynamics (equal to
1e-13) N = 200 takes 73 iterations to 45.8135 (consistent) and 79 to 48.8742 (line).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent))
# the driftless peer's availability check, CasADi import and replay tolerances
from peers import (  # noqa: E402, F401
    REPLAY_ATOL,
    REPLAY_RTOL,
    _casadi,
    casadi_available,
    timed_solves,
)

GUESSES = ("consistent", "line")
IPOPT_OPTIONS: dict[str, Any] = {
    "print_time": False,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",  # no banner
    "show_eval_warnings": False,  # an Inf at a rejected trial point, which IPOPT backtracks
}
G = 9.81

#: f(ca, x, u) -> xdot, as CasADi SX expressions in the SX vectors x (n,) and u (p,).
Dynamics = Callable[[Any, Any, Any], Any]


@dataclass(frozen=True)
class DriftProblem:
    """One benchmark problem: xdot = f(x, u) on [0, T], start -> goal."""

    name: str
    states: tuple[str, ...]
    controls: tuple[str, ...]
    T: float
    start: tuple[float, ...]
    goal: tuple[float, ...]
    f: Dynamics
    #: The consistent ("sketch") guess of the states on the grid t (N,): shape (N, n).
    guess: Callable[[np.ndarray], np.ndarray]
    #: The controls' guess, the same on every interval (p,).
    u_guess: tuple[float, ...]

    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def p(self) -> int:
        return len(self.controls)


# --- dynamics ----------------------------------------------------------------------------


def _double_integrator(ca: Any, x: Any, u: Any) -> Any:
    return ca.vertcat(x[1], u[0])


def _dynamic_unicycle(ca: Any, x: Any, u: Any) -> Any:
    theta, v, w = x[2], x[3], x[4]
    return ca.vertcat(v * ca.cos(theta), v * ca.sin(theta), w, u[0], u[1])


def _cart_pole(ca: Any, x: Any, u: Any) -> Any:
    m1, m2, l = 1.0, 0.3, 0.5
    th, xd, thd = x[1], x[2], x[3]
    s, c = ca.sin(th), ca.cos(th)
    xdd = (l * m2 * s * thd**2 + u[0] + m2 * G * c * s) / (m1 + m2 * (1 - c**2))
    thdd = -(l * m2 * c * s * thd**2 + u[0] * c + (m1 + m2) * G * s) / (
        l * m1 + l * m2 * (1 - c**2))
    return ca.vertcat(xd, thd, xdd, thdd)


def _double_pendulum(ca: Any, x: Any, u: Any) -> Any:
    q1, q2, d1, d2 = x[0], x[1], x[2], x[3]
    c2, s2, c1, c12 = ca.cos(q2), ca.sin(q2), ca.cos(q1), ca.cos(q1 + q2)
    a, b, d = 1.5 + c2, 0.25 + 0.5 * c2, 0.25  # M = [[a, b], [b, d]]
    r1 = u[0] + 0.5 * s2 * (2 * d1 * d2 + d2**2) - G * (1.5 * c1 + 0.5 * c12)
    r2 = u[1] - 0.5 * s2 * d1**2 - G * 0.5 * c12
    det = a * d - b * b  # 5/16 - cos^2(q2)/4 > 0
    return ca.vertcat(d1, d2, (d * r1 - b * r2) / det, (a * r2 - b * r1) / det)


def _planar_quadrotor(ca: Any, x: Any, u: Any) -> Any:
    m, l, J = 1.0, 0.25, 0.05
    th = x[2]
    thrust = u[0] + u[1]
    return ca.vertcat(x[3], x[4], x[5], -thrust * ca.sin(th) / m,
                      thrust * ca.cos(th) / m - G, l * (u[0] - u[1]) / J)


# --- initial guesses ---------------------------------------------------------------------


def straight_line(start: Sequence[float], goal: Sequence[float], T: float,
                  t: np.ndarray) -> np.ndarray:
    """start + (goal - start) t / T on ``t``, shape (len(t), n)."""
    a, b = np.asarray(start, float), np.asarray(goal, float)
    return a + np.outer(np.asarray(t, float) / T, b - a)


def cosine_blend(start: Sequence[float], goal: Sequence[float], T: float,
                 t: np.ndarray) -> np.ndarray:
    """Coordinates q(t) = q_0 + (q_T - q_0) (1 - cos(pi t / T)) / 2, velocities q'(t).

    The state is (q, q_dot) with q the first half; shape (len(t), n).
    """
    a, b = np.asarray(start, float), np.asarray(goal, float)
    m = len(a) // 2
    t = np.asarray(t, float)
    s = (1 - np.cos(np.pi * t / T)) / 2
    sd = np.pi / (2 * T) * np.sin(np.pi * t / T)
    dq = b[:m] - a[:m]
    return np.hstack([a[:m] + np.outer(s, dq), np.outer(sd, dq)])


def _mechanical(start: tuple[float, ...], goal: tuple[float, ...],
                T: float) -> Callable[[np.ndarray], np.ndarray]:
    return lambda t: cosine_blend(start, goal, T, t)


def _unicycle_guess(start: tuple[float, ...], goal: tuple[float, ...],
                    T: float) -> Callable[[np.ndarray], np.ndarray]:
    def guess(t: np.ndarray) -> np.ndarray:
        X = straight_line(start, goal, T, t)
        X[:, 2] += 0.5 * np.sin(np.pi * np.asarray(t, float) / T)
        return X

    return guess


def _problem(name: str, states: tuple[str, ...], controls: tuple[str, ...], T: float,
             start: tuple[float, ...], goal: tuple[float, ...], f: Dynamics,
             guess: Callable[[tuple[float, ...], tuple[float, ...], float],
                             Callable[[np.ndarray], np.ndarray]] = _mechanical,
             u_guess: tuple[float, ...] | None = None) -> DriftProblem:
    return DriftProblem(name, states, controls, T, start, goal, f, guess(start, goal, T),
                        u_guess if u_guess is not None else (0.0,) * len(controls))


PROBLEMS: dict[str, DriftProblem] = {
    p.name: p
    for p in (
        _problem("double_integrator", ("x", "v"), ("u",), 1.0, (0.0, 0.0), (1.0, 0.0),
                 _double_integrator),
        _problem("dynamic_unicycle", ("x", "y", "theta", "v", "w"), ("u1", "u2"), 1.0,
                 (0.0,) * 5, (0.0, -1.0, 0.0, 0.0, 0.0), _dynamic_unicycle,
                 guess=_unicycle_guess),
        _problem("cart_pole", ("x", "th", "x_dot", "th_dot"), ("u",), 2.0,
                 (0.0, 0.0, 0.0, 0.0), (1.0, math.pi, 0.0, 0.0), _cart_pole),
        _problem("double_pendulum", ("q1", "q2", "q1_dot", "q2_dot"), ("tau1", "tau2"), 2.0,
                 (-math.pi / 2, 0.0, 0.0, 0.0), (math.pi / 2, 0.0, 0.0, 0.0),
                 _double_pendulum),
        _problem("planar_quadrotor", ("x", "y", "th", "x_dot", "y_dot", "th_dot"),
                 ("u1", "u2"), 2.0, (0.0,) * 6, (2.0, 1.0, 0.0, 0.0, 0.0, 0.0),
                 _planar_quadrotor, u_guess=(G / 2, G / 2)),
    )
}


def double_integrator_exact(N: int) -> tuple[float, np.ndarray]:
    """The NLP's exact optimum for ``double_integrator``: (12 / (1 - h^2), U (N - 1,)).

    RK4 is exact for the double integrator with constant input, so the NLP minimises
    int u^2 over piecewise-constant u subject to int u = 0, int (1 - t) u = 1; the
    minimiser is U_k = (6 - 12 t_{k+1/2}) / (1 - h^2).
    """
    h = 1.0 / (N - 1)
    mid = (np.arange(N - 1) + 0.5) * h
    return 12.0 / (1.0 - h * h), (6.0 - 12.0 * mid) / (1.0 - h * h)


# --- the Lagrangian cross-check ----------------------------------------------------------


def lagrangian_dynamics(ca: Any, q: Any, qd: Any, K: Any, V: Any, tau: Any) -> Any:
    """qdd from d/dt dK/dqd - dK/dq + dV/dq = tau, for K quadratic in the velocities qd.

    M = d^2 K / dqd^2 and M qdd = tau - (d^2 K / dqd dq) qd + dK/dq - dV/dq, by CasADi's
    AD; ``q`` and ``qd`` must be purely symbolic SX (e.g. slices of an ``SX.sym``).
    """
    M = ca.hessian(K, qd)[0]
    rhs = (tau - ca.mtimes(ca.jacobian(ca.gradient(K, qd), q), qd) + ca.gradient(K, q)
           - ca.gradient(V, q))
    return ca.solve(M, rhs)


def _lagrangians(ca: Any, q: Any, qd: Any) -> dict[str, tuple[Any, Any]]:
    """{problem: (K, V)} of the module docstring for the cart-pole and the double pendulum."""
    m1, m2, l = 1.0, 0.3, 0.5
    K_cart = (0.5 * (m1 + m2) * qd[0] ** 2 + m2 * l * ca.cos(q[1]) * qd[0] * qd[1]
              + 0.5 * m2 * l**2 * qd[1] ** 2)
    V_cart = -m2 * G * l * ca.cos(q[1])
    e1 = ca.vertcat(ca.cos(q[0]), ca.sin(q[0]))
    c1, c2 = 0.5 * e1, e1 + 0.5 * ca.vertcat(ca.cos(q[0] + q[1]), ca.sin(q[0] + q[1]))
    K_pend = 0.5 * ca.sumsqr(ca.jtimes(c1, q, qd)) + 0.5 * ca.sumsqr(ca.jtimes(c2, q, qd))
    V_pend = G * (c1[1] + c2[1])
    return {"cart_pole": (K_cart, V_cart), "double_pendulum": (K_pend, V_pend)}


def check_dynamics(samples: int = 20, seed: int = 0) -> dict[str, float]:
    """max |f - f_Lagrange| over random states and controls, per Lagrangian problem.

    The hard-coded cart-pole and double-pendulum accelerations against
    :func:`lagrangian_dynamics` of their Lagrangians (the cart-pole's force acts on x only).
    """
    ca = _casadi()
    rng = np.random.default_rng(seed)
    x = ca.SX.sym("x", 4)
    q, qd = x[0:2], x[2:4]
    out = {}
    for name, (K, V) in _lagrangians(ca, q, qd).items():
        problem = PROBLEMS[name]
        u = ca.SX.sym("u", problem.p)
        tau = u if problem.p == 2 else ca.vertcat(u, 0)
        lagrange = ca.vertcat(qd, lagrangian_dynamics(ca, q, qd, K, V, tau))
        diff = ca.Function("diff", [x, u], [problem.f(ca, x, u) - lagrange])
        out[name] = max(
            float(np.max(np.abs(np.asarray(diff(rng.normal(0, 3, 4),
                                                rng.normal(0, 3, problem.p))))))
            for _ in range(samples))
    return out


# --- the NLP -----------------------------------------------------------------------------


def _get(name: str) -> DriftProblem:
    try:
        return PROBLEMS[name]
    except KeyError:
        raise ValueError(f"unknown problem {name!r}; expected one of "
                         f"{', '.join(PROBLEMS)}") from None


def build_nlp(name: str, N: int, guess: str = "consistent") -> dict[str, Any]:
    """The NLP of the module docstring: solver, bounds, initial guess and the dynamics."""
    if guess not in GUESSES:
        raise ValueError(f"unknown guess {guess!r}; expected one of {', '.join(GUESSES)}")
    if N < 2:
        raise ValueError(f"N must be at least 2, got {N}")
    ca = _casadi()
    problem = _get(name)
    n, p = problem.n, problem.p
    h = problem.T / (N - 1)
    t = np.linspace(0.0, problem.T, N)

    xs, us = ca.SX.sym("x", n), ca.SX.sym("u", p)
    f = ca.Function("f", [xs, us], [problem.f(ca, xs, us)])
    k1 = f(xs, us)
    k2 = f(xs + h / 2 * k1, us)
    k3 = f(xs + h / 2 * k2, us)
    k4 = f(xs + h * k3, us)
    step = ca.Function("rk4", [xs, us], [xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])

    X = ca.SX.sym("X", n, N)
    U = ca.SX.sym("U", p, N - 1)
    defects = X[:, 1:] - step.map(N - 1)(X[:, :-1], U)
    g = ca.vertcat(ca.vec(defects), X[:, 0] - ca.DM(problem.start),
                   X[:, -1] - ca.DM(problem.goal))
    z = ca.vertcat(ca.vec(X), ca.vec(U))
    solver = ca.nlpsol(f"drift_{name}", "ipopt", {"x": z, "f": h * ca.sumsqr(U), "g": g},
                       IPOPT_OPTIONS)

    if guess == "line":
        X0 = straight_line(problem.start, problem.goal, problem.T, t)
        U0 = np.zeros((N - 1, p))
    else:
        X0 = problem.guess(t)
        U0 = np.tile(np.asarray(problem.u_guess, float), (N - 1, 1))
    z0 = np.concatenate([X0.ravel(), U0.ravel()])  # X, U column-major = node by node
    zeros = np.zeros(g.shape[0])
    return {"solver": solver, "z0": z0, "lbg": zeros, "ubg": zeros, "f": f, "h": h,
            "t": t, "problem": problem}


def replay(f: Any, start: Sequence[float], t: np.ndarray, U: np.ndarray) -> np.ndarray:
    """x(T) under the piecewise-constant controls ``U`` from ``start``, interval by interval.

    DOP853 at rtol 1e-10, atol 1e-12 on the CasADi Function ``f(x, u)`` evaluated
    numerically; NaN if an interval's integration fails.
    """
    x = np.asarray(start, float)
    for k in range(len(t) - 1):
        u = np.asarray(U[k], float)

        def xdot(_s: float, y: np.ndarray, u: np.ndarray = u) -> np.ndarray:
            return np.asarray(f(y, u), float).ravel()

        sol = solve_ivp(xdot, (t[k], t[k + 1]), x, method="DOP853", rtol=REPLAY_RTOL,
                        atol=REPLAY_ATOL)
        if not sol.success:
            return np.full_like(x, np.nan)
        x = sol.y[:, -1]
    return x


def solve_drift(name: str, N: int, *, repeats: int = 1,
                guess: str = "consistent") -> dict[str, Any]:
    """Solve the problem ``name`` of :data:`PROBLEMS` on N nodes (see the module docstring).

    Returns ``name``, ``N``, ``T``, ``energy`` (h sum |U_k|^2), ``time_s`` (median nlpsol
    wall time over ``repeats`` solves), ``build_s``, ``iterations``, ``status`` (IPOPT's
    return status), ``success``, ``replay_error`` (|x(T) - goal| of the replayed controls),
    ``guess`` and the solution ``t`` (N,), ``X`` (N, n), ``U`` (N - 1, p).
    """
    N = int(N)
    begin = time.perf_counter()
    nlp = build_nlp(name, N, guess)
    build_s = time.perf_counter() - begin
    solver, problem = nlp["solver"], nlp["problem"]
    z, time_s, stats = timed_solves(solver, nlp["z0"], nlp["lbg"], nlp["ubg"], repeats)
    n, p = problem.n, problem.p
    X = z[: n * N].reshape(N, n)
    U = z[n * N :].reshape(N - 1, p)
    end = replay(nlp["f"], problem.start, nlp["t"], U)
    return {
        "name": name,
        "N": N,
        "T": problem.T,
        "guess": guess,
        "energy": float(nlp["h"] * np.sum(U * U)),
        "time_s": time_s,
        "build_s": build_s,
        "iterations": int(stats["iter_count"]),
        "status": str(stats["return_status"]),
        "success": bool(stats["success"]),
        "replay_error": float(np.linalg.norm(end - np.asarray(problem.goal))),
        "t": nlp["t"],
        "X": X,
        "U": U,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(PROBLEMS), metavar="name",
                        help=f"problems (default all): {', '.join(PROBLEMS)}")
    parser.add_argument("--N", type=int, nargs="+", default=[100, 200])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--guess", choices=GUESSES, default="consistent")
    args = parser.parse_args()
    for name in args.names:
        _get(name)
    if not casadi_available():
        sys.exit("casadi is not installed: pip install 'casadi>=3.6'")
    import casadi

    print(f"# CasADi {casadi.__version__} + IPOPT (MUMPS, exact Hessian), RK4 multiple "
          f"shooting; median IPOPT time of {args.repeats} solves; {args.guess} guess")
    header = ("problem", "N", "CasADi s", "iterations", "status", "energy", "replay error")
    lagrange = ", ".join(f"{k} {v:.1e}" for k, v in check_dynamics().items())
    print(f"# hard-coded dynamics against CasADi's AD of the Lagrangians: {lagrange}")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    checks = []
    for name in args.names:
        for N in args.N:
            r = solve_drift(name, N, repeats=args.repeats, guess=args.guess)
            row = (name, N, f"{r['time_s']:.4f}", r["iterations"], r["status"],
                   f"{r['energy']:.6f}", f"{r['replay_error']:.2e}")
            print("| " + " | ".join(map(str, row)) + " |", flush=True)
            if name == "double_integrator":
                exact, U = double_integrator_exact(N)
                checks.append(f"N = {N}: energy - 12 = {r['energy'] - 12:.3e}, "
                              f"energy - 12/(1 - h^2) = {r['energy'] - exact:.1e}, "
                              f"max |U - U_exact| = {np.max(np.abs(r['U'][:, 0] - U)):.1e}")
    if checks:
        print("\ndouble_integrator self-check (the NLP's optimum is 12 / (1 - h^2)):")
        for line in checks:
            print("  " + line)


if __name__ == "__main__":
    main()
