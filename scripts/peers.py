"""Peer benchmark: the motionsketch problems solved by CasADi + IPOPT direct transcription.

    python scripts/peers.py [problems/*.yaml] [--N 100 250 1000] [--repeats 5]
                            [--method rk4 trapezoidal] [--terminal tangent full]

The optimal control problem, for a symbolic problem file with state x in R^n and admissible
fields F_f(x) (n x p, from ``motionsketch_cli.backends.symbolic.geometry.build_geometry``;
robot files are skipped, their peer is ``scripts/peers_robots.py``)::

    minimise   int_0^1 |u(t)|^2 dt
    subject to xdot = F_f(x) u,  x(0) = start,  x(1) = goal,
               |x_c - center|^2 >= (radius + margin)^2             (circles, spheres)
               (1/d) sum_i ((x_i - m_i) / (h_i + margin))^8 >= 1   (boxes)

on a uniform grid t_0 = 0 < ... < t_{N-1} = 1, h = 1 / (N - 1) (default N = the
problem's ``solver.points``).  Written as a CasADi user would write it: SX symbols,
one CasADi Function f(x, u) = F_f(x) u mapped over the grid (for a problem without fields,
in the projector form, F_f = P(x) = I - F_c (F_c^T F_c)^-1 F_c^T and u has n entries, as
motionsketch's own controls there), ``nlpsol('ipopt')`` with
the exact Hessian (CasADi's AD), MUMPS and IPOPT's default tolerance 1e-8.  (Measured
on the two-link arm and the unicycle at N = 250: the same NLP through ``Opti`` (MX) is
6-13x slower per solve without ``expand``, 2.5-4x with it; IPOPT's limited-memory
Hessian needs 14 iterations instead of 4-5 and is 3-4x slower.)

Transcriptions (``method``):

* ``rk4`` (the default; multiple shooting as in CasADi's own examples): states X_k at
  the N nodes, controls U_k constant on each of the N - 1 intervals, one classical RK4
  step per interval, X_{k+1} = RK4(X_k, U_k, h); objective h sum_k |U_k|^2 (exact for
  piecewise-constant controls).  Fourth order.
* ``trapezoidal`` (direct collocation): states and controls at the N nodes, u piecewise
  linear, defects X_{k+1} - X_k - h/2 (f_k + f_{k+1}) = 0 with f_k = F_f(X_k) U_k;
  objective the trapezoidal sum h sum_k w_k |U_k|^2.  Second order.

Boundary conditions: x_0 = start is an equality constraint (as ``opti.subject_to``
makes it).  The goal (``terminal``):

* ``tangent`` (the default): T (x_{N-1} - goal) = 0, with the rows of T spanning the
  tangent space at the goal of the holonomic constraint set {q(x) = 0}; without
  holonomic constraints T = I, i.e. x_{N-1} = goal.  The normal components are implied
  by q(x(1)) = 0, which the exact dynamics keep; demanding them too (``full``) makes
  the NLP degenerate (the discrete dynamics can move normal to {q = 0} only through
  their own O(h^2) / O(h^4) error), the multipliers grow to ~1e3 and IPOPT crawls:
  114 iterations and "Solved_To_Acceptable_Level" for the vertical arm, trapezoidal,
  N = 250, against 4 iterations with ``tangent``.
* ``full``: x_{N-1} = goal, all n components.

The holonomic constraints are *not* imposed at the nodes: they hold automatically up
to the transcription error, and imposing q(X_k) = 0 on top of the n defects per
interval leaves the NLP over-determined or degenerate (measured: IPOPT stops with
"Not_Enough_Degrees_Of_Freedom" on the vertical and circular arms, both methods, and on
the benchmark arm with rk4; trapezoidal on the benchmark arm takes 85-1357 iterations
and ends at "Feasible_Point_Found").  Obstacles are path
constraints at the interior nodes only (between two nodes a path may clip a disc
slightly); boxes use motionsketch's smooth superellipse (it contains the whole
inflated box).

Initial guess: the problem's sketch on the grid (X) and the least-squares controls
U = pinv(F_f(x)) x_t along it (x_t from the sketch's exact t-derivative; at the
interval midpoints for ``rk4``).

Reported (:func:`solve_collocation`): ``time_s``, the median wall time of the IPOPT
call alone over ``repeats`` solves from the same initial guess (building the NLP,
including CasADi's symbolic derivatives, is ``build_s``); ``final_state_error``,
|x(1) - goal| for the optimal controls (with their own interpolant: piecewise constant
for ``rk4``, piecewise linear for ``trapezoidal``) integrated from the start by scipy's
DOP853 at rtol 1e-10, atol 1e-12, interval by interval -- the number comparable to
motionsketch's; ``nlp_final_error``, |X_{N-1} - goal| of the NLP itself; ``energy``,
int |u|^2 dt of that interpolant (exact); ``iterations``; ``status``, IPOPT's return
status.  With ``rk4`` the replayed error bottoms out near IPOPT's tolerance (defects
of ~1e-8 are accepted), not at the discretisation error: Brockett's integrator, which
RK4 integrates exactly, replays to 1.1e-8 at every N.
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import itertools
import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from motionsketch_cli import Problem, load_problem  # noqa: E402
from motionsketch_cli.backends.symbolic.geometry import Geometry, build_geometry  # noqa: E402
from motionsketch_cli.spec import sections  # noqa: E402
from motionsketch_cli.spec.obstacles import BOX_POWER  # noqa: E402
from motionsketch_cli.spec.sketch import Sketch  # noqa: E402
from motionsketch_cli.spec.yaml import Fields, read_yaml  # noqa: E402

METHODS = ("rk4", "trapezoidal")
TERMINALS = ("tangent", "full")
IPOPT_OPTIONS: dict[str, Any] = {
    "print_time": False,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",  # no banner
}
#: Tolerances of the replay of the optimal controls.
REPLAY_RTOL, REPLAY_ATOL = 1e-10, 1e-12


def casadi_available() -> bool:
    """Whether ``import casadi`` would succeed (the ``peers`` extra)."""
    return importlib.util.find_spec("casadi") is not None


def _casadi() -> Any:
    if not casadi_available():
        raise RuntimeError("the CasADi peer needs casadi: pip install 'casadi>=3.6'")
    import casadi

    return casadi


def _casadi_functions(ca: Any) -> dict[str, Callable[..., Any]]:
    """sympy function names -> CasADi, for ``sympy.lambdify``."""
    return {
        "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "cot": lambda a: 1 / ca.tan(a),
        "asin": ca.asin, "acos": ca.acos, "atan": ca.atan, "atan2": ca.atan2,
        "sinh": ca.sinh, "cosh": ca.cosh, "tanh": ca.tanh,
        "exp": ca.exp, "log": ca.log, "sqrt": ca.sqrt, "Abs": ca.fabs, "abs": ca.fabs,
        "sign": ca.sign, "Min": ca.fmin, "Max": ca.fmax,
    }  # fmt: skip


def _to_casadi(ca: Any, x: Sequence[sp.Symbol], M: sp.Matrix, xs: Any) -> Any:
    """The sympy matrix ``M(x)`` as a CasADi SX matrix in the SX vector ``xs``."""
    entries = sp.lambdify(list(x), list(M), modules=[_casadi_functions(ca), "math"])
    values = entries(*[xs[i] for i in range(len(x))])
    out = ca.SX.zeros(*M.shape)
    for index, value in enumerate(values):
        out[index // M.shape[1], index % M.shape[1]] = value
    return out


def _geometry(problem: Problem) -> Geometry:
    """The symbolic geometry of a problem file of the symbolic backend (its sections are the
    problem's ``system``)."""
    if problem.backend != "symbolic":
        raise ValueError(f"{problem.source}: a {problem.backend} problem; this peer takes "
                         "symbolic problem files (a robot's: scripts/peers_robots.py)")
    return build_geometry(problem.system, problem)


def sketch_expressions(problem: Problem) -> tuple[sp.Expr, ...]:
    """The sketch as sympy expressions in t in [0, 1], one per state (perturb applied), for
    its exact t-derivative: the :class:`Problem` keeps only its numpy code
    (:class:`spec.sketch.Sketch`), so the file's ``sketch`` section is read again as the
    symbolic backend reads it, and checked to give that same code."""
    system = problem.system
    data, lines = read_yaml(problem.text, problem.source)
    default = None
    if system.mechanics is not None:  # the backend's default sketch of a mechanical system
        default = sections.consistent_sketch(problem.start, problem.goal,
                                             system.mechanics.n_q, problem.horizon)
    exprs = sections.sketch_expressions(Fields(data, lines, problem.source), system.state,
                                        system.parameters, problem.start, problem.goal,
                                        problem.horizon, default)
    if Sketch.from_expressions(exprs) != problem.sketch:
        raise RuntimeError(f"{problem.source}: the sketch read again differs from the "
                           "problem's")
    return exprs


def _sketch_on(sketch: Sequence[sp.Expr], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sketch (:func:`sketch_expressions`) and its t-derivative on ``t``, each shape
    (len(t), n)."""
    values, rates = [], []
    for expr in sketch:
        ts = [s for s in expr.free_symbols if s.name == "t"]
        tt = ts[0] if ts else sp.Symbol("t", real=True)
        for out, e in ((values, expr), (rates, sp.diff(expr, tt))):
            out.append(np.broadcast_to(np.asarray(sp.lambdify(tt, e, "numpy")(t), float),
                                       t.shape))
    return np.stack(values, axis=-1), np.stack(rates, axis=-1)


def _least_squares_controls(Ff_num: Callable[..., Any], x: np.ndarray,
                            xt: np.ndarray) -> np.ndarray:
    """u = pinv(F_f(x)) x_t at every row of ``x``, shape (len(x), p)."""
    return np.stack([np.linalg.lstsq(np.asarray(Ff_num(*xi), float), xti, rcond=None)[0]
                     for xi, xti in zip(x, xt, strict=True)])


def _obstacle_constraints(ca: Any, problem: Problem, X: Any) -> tuple[list[Any], list[float]]:
    """g(X_k) >= lower at the interior nodes for every obstacle: (expressions, lower bounds)."""
    g, lower = [], []
    N = X.shape[1]
    for o in problem.obstacles:
        Y = X[list(o.coords), 1 : N - 1]
        if o.type == "box":
            mid = (np.asarray(o.lower) + np.asarray(o.upper)) / 2
            half = (np.asarray(o.upper) - np.asarray(o.lower)) / 2 + o.margin
            terms = [((Y[i, :] - mid[i]) / half[i]) ** BOX_POWER for i in range(len(o.coords))]
            g.append((sum(terms[1:], terms[0]) / len(o.coords)).T)
            lower += [1.0] * (N - 2)
        else:
            c = np.asarray(o.center, float)
            d2 = [(Y[i, :] - c[i]) ** 2 for i in range(len(o.coords))]
            g.append(sum(d2[1:], d2[0]).T)
            lower += [(o.radius + o.margin) ** 2] * (N - 2)
    return g, lower


def _replay(Ff_num: Callable[..., Any], start: np.ndarray, t: np.ndarray, U: np.ndarray,
            method: str, samples: int = 4) -> np.ndarray:
    """The state under the controls' own interpolant, integrated interval by interval.

    DOP853 at rtol 1e-10 from ``start``; returns the path at the nodes and at
    ``samples - 1`` points inside each interval, shape ((len(t) - 1) * samples + 1, n),
    ending at x(1) (NaN from where the integration fails).
    """
    x = np.asarray(start, float)
    path = [x[None, :]]
    for k in range(len(t) - 1):
        t0, t1 = t[k], t[k + 1]
        if method == "trapezoidal":
            a, b = U[k], U[k + 1]

            def xdot(s: float, y: np.ndarray, a: np.ndarray = a, b: np.ndarray = b,
                     t0: float = t0, t1: float = t1) -> np.ndarray:
                lam = (s - t0) / (t1 - t0)
                return np.asarray(Ff_num(*y), float) @ ((1 - lam) * a + lam * b)
        else:
            u = U[k]

            def xdot(s: float, y: np.ndarray, u: np.ndarray = u) -> np.ndarray:
                return np.asarray(Ff_num(*y), float) @ u

        inside = np.linspace(t0, t1, samples + 1)[1:]
        sol = solve_ivp(xdot, (t0, t1), x, method="DOP853", t_eval=inside, rtol=REPLAY_RTOL,
                        atol=REPLAY_ATOL)
        if not sol.success or sol.y.shape[1] != samples:
            path.append(np.full(((len(t) - 1 - k) * samples, len(x)), np.nan))
            break
        path.append(sol.y.T)
        x = sol.y[:, -1]
    return np.concatenate(path)


def _energy(U: np.ndarray, h: float, method: str) -> float:
    """int |u|^2 dt of the piecewise linear (trapezoidal) or constant (rk4) controls."""
    if method == "trapezoidal":
        a, b = U[:-1], U[1:]
        return float(h / 3 * np.sum(a * a + a * b + b * b))
    return float(h * np.sum(U * U))


def terminal_basis(x: Sequence[sp.Symbol], q: Sequence[sp.Expr],
                   goal: np.ndarray) -> np.ndarray | None:
    """Rows spanning the tangent space of {q(x) = 0} at ``goal``; None without constraints.

    x(1) - goal is constrained only along these n - rank(dq/dx) directions: the
    others are implied by q(x(1)) = q(goal) = 0, which the dynamics keep.
    """
    if not q:
        return None
    dq = sp.lambdify(list(x), sp.Matrix(list(q)).jacobian(list(x)), "numpy")
    _, s, Vt = np.linalg.svd(np.asarray(dq(*goal), float))
    rank = int(np.sum(s > 1e-10 * max(s[0], 1.0)))
    return Vt[rank:]


def build_nlp(problem: Problem, N: int, method: str = "rk4", *,
              terminal: str = "tangent", sketch: Sequence[sp.Expr] | None = None
              ) -> dict[str, Any]:
    """The NLP of the module docstring: solver, bounds, initial guess and unpacking sizes.
    ``sketch``: the problem's :func:`sketch_expressions`, read here if not given."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    if terminal not in TERMINALS:
        raise ValueError(f"unknown terminal {terminal!r}; expected one of "
                         f"{', '.join(TERMINALS)}")
    if N < 2:
        raise ValueError(f"N must be at least 2, got {N}")
    ca = _casadi()
    geo = _geometry(problem)
    n = len(geo.x)
    h = 1.0 / (N - 1)
    t = np.linspace(0.0, 1.0, N)
    xs = ca.SX.sym("x", n)
    if geo.Ff.shape[1]:
        p = geo.Ff.shape[1]
        Ff = _to_casadi(ca, geo.x, geo.Ff, xs)
        Ff_num = sp.lambdify(list(geo.x), geo.Ff, "numpy")
    else:  # the projector form (no fields): xdot = P(x) u, P = I - F_c (F_c^T F_c)^-1 F_c^T
        p = n
        Fc = _to_casadi(ca, geo.x, geo.Fc, xs)
        Ff = ca.SX.eye(n) - ca.mtimes(Fc, ca.solve(ca.mtimes(Fc.T, Fc), Fc.T))
        Fc_num = sp.lambdify(list(geo.x), geo.Fc, "numpy")

        def Ff_num(*x: float) -> np.ndarray:
            A = np.asarray(Fc_num(*x), float)
            return np.eye(n) - A @ np.linalg.solve(A.T @ A, A.T)
    us = ca.SX.sym("u", p)
    f = ca.Function("f", [xs, us], [ca.mtimes(Ff, us)])

    X = ca.SX.sym("X", n, N)
    M = N if method == "trapezoidal" else N - 1
    U = ca.SX.sym("U", p, M)
    if method == "trapezoidal":
        fX = f.map(N)(X, U)
        defects = X[:, 1:] - X[:, :-1] - h / 2 * (fX[:, 1:] + fX[:, :-1])
        w = np.full(N, h)
        w[[0, -1]] = h / 2
        J = ca.sum2(ca.sum1(U * U) * ca.DM(w).T)
    else:
        xk, uk = ca.SX.sym("xk", n), ca.SX.sym("uk", p)
        k1 = f(xk, uk)
        k2 = f(xk + h / 2 * k1, uk)
        k3 = f(xk + h / 2 * k2, uk)
        k4 = f(xk + h * k3, uk)
        step = ca.Function("rk4", [xk, uk], [xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
        defects = X[:, 1:] - step.map(N - 1)(X[:, :-1], U)
        J = h * ca.sumsqr(U)
    end = X[:, -1] - problem.goal
    T = terminal_basis(geo.x, geo.q, problem.goal) if terminal == "tangent" else None
    if T is not None:
        end = ca.mtimes(ca.DM(T), end)
    g = [ca.vec(defects), X[:, 0] - problem.start, end]
    equalities = n * (N - 1) + n + end.shape[0]
    obstacles, lower = _obstacle_constraints(ca, problem, X)
    g += obstacles
    lbg = [0.0] * equalities + lower
    ubg = [0.0] * equalities + [math.inf] * len(lower)

    z = ca.vertcat(ca.vec(X), ca.vec(U))
    solver = ca.nlpsol("peer", "ipopt", {"x": z, "f": J, "g": ca.vertcat(*g)}, IPOPT_OPTIONS)

    if sketch is None:
        sketch = sketch_expressions(problem)
    x0, xt0 = _sketch_on(sketch, t)
    if method == "trapezoidal":
        u0 = _least_squares_controls(Ff_num, x0, xt0)
    else:
        xm, xtm = _sketch_on(sketch, (t[:-1] + t[1:]) / 2)
        u0 = _least_squares_controls(Ff_num, xm, xtm)
    z0 = np.concatenate([x0.ravel(), u0.ravel()])  # X, U column-major = node by node
    return {"solver": solver, "z0": z0, "lbg": np.array(lbg), "ubg": np.array(ubg),
            "n": n, "p": p, "N": N, "M": M, "h": h, "t": t, "Ff_num": Ff_num}


def timed_solves(solver: Any, z0: Any, lbg: Any, ubg: Any, repeats: int,
                 between: Callable[[], Any] | None = None
                 ) -> tuple[np.ndarray, float, dict[str, Any]]:
    """Run the nlpsol ``solver`` from ``z0`` ``repeats`` times (at least once): the last
    solution's variables, the median wall time of a solve, and IPOPT's stats.  ``between``,
    if given, is called (untimed) before each solve: the benchmark's own solve, so that both
    sides' medians come from the same stretch of the machine's time."""
    times, sol = [], None
    for _ in range(max(1, repeats)):
        if between is not None:
            between()
        begin = time.perf_counter()
        sol = solver(x0=z0, lbg=lbg, ubg=ubg)
        times.append(time.perf_counter() - begin)
    return np.asarray(sol["x"], float).ravel(), statistics.median(times), solver.stats()


def solve_collocation(path: str | Path, N: int | None = None, *, repeats: int = 1,
                      method: str = "rk4", terminal: str = "tangent",
                      between: Callable[[], Any] | None = None) -> dict[str, Any]:
    """Solve the problem file ``path`` with CasADi + IPOPT (see the module docstring).

    Returns a dict with ``time_s`` (median IPOPT wall time over ``repeats`` solves),
    ``final_state_error`` (replayed controls), ``nlp_final_error``, ``energy``,
    ``iterations``, ``status``, ``success``, ``N``, ``method``, ``terminal``, ``build_s``,
    ``min_clearance`` (the least signed distance to an inflated obstacle along the
    replayed path, 4 samples per interval; None without obstacles) and the solution
    ``t``, ``x`` (N, n) and ``u`` (N or N - 1, p).  ``between``: :func:`timed_solves`'.
    """
    problem = load_problem(path)
    N = problem.solver.points if N is None else int(N)
    # read before the build is timed: the file's sketch section parsed again (the Problem
    # keeps the sketch as numpy code), which the build did not pay when the Problem held it
    sketch = sketch_expressions(problem)
    begin = time.perf_counter()
    nlp = build_nlp(problem, N, method, terminal=terminal, sketch=sketch)
    build_s = time.perf_counter() - begin
    solver = nlp["solver"]
    z, time_s, stats = timed_solves(solver, nlp["z0"], nlp["lbg"], nlp["ubg"], repeats,
                                    between)
    n, p = nlp["n"], nlp["p"]
    x = z[: n * N].reshape(N, n)
    u = z[n * N :].reshape(nlp["M"], p)
    followed = _replay(nlp["Ff_num"], problem.start, nlp["t"], u, method)
    clearance = [o.clearance(followed).min() for o in problem.obstacles]
    return {
        "problem": problem.name,
        "method": method,
        "terminal": terminal,
        "N": N,
        "time_s": time_s,
        "build_s": build_s,
        "iterations": int(stats["iter_count"]),
        "status": str(stats["return_status"]),
        "success": bool(stats["success"]),
        "final_state_error": float(np.linalg.norm(followed[-1] - problem.goal)),
        "nlp_final_error": float(np.linalg.norm(x[-1] - problem.goal)),
        "energy": _energy(u, nlp["h"], method),
        "min_clearance": float(min(clearance)) if clearance else None,
        "t": nlp["t"],
        "x": x,
        "u": u,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problems", nargs="*",
                        default=sorted(p for p in glob.glob(str(ROOT / "problems" / "*.yaml"))
                                if not p.endswith(".scene.yaml")))
    parser.add_argument("--N", type=int, nargs="+", default=[100, 250, 1000])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--method", nargs="+", choices=METHODS, default=["rk4"])
    parser.add_argument("--terminal", nargs="+", choices=TERMINALS, default=["tangent"])
    args = parser.parse_args()
    if not casadi_available():
        sys.exit("casadi is not installed: pip install 'casadi>=3.6'")
    import casadi

    print(f"# CasADi {casadi.__version__} + IPOPT (MUMPS, exact Hessian); "
          f"median IPOPT time of {args.repeats} solves")
    header = ("problem", "method", "terminal", "N", "time_s", "iterations",
              "final_state_error", "nlp_final_error", "energy", "status")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for path in args.problems:
        backend = load_problem(path).backend
        if backend != "symbolic":  # a robot's tasks are not symbolic constraints
            print(f"# {Path(path).name}: a {backend} problem, skipped: "
                  "scripts/peers_robots.py solves it", flush=True)
            continue
        for method, terminal, N in itertools.product(args.method, args.terminal, args.N):
            r = solve_collocation(path, N, repeats=args.repeats, method=method,
                                  terminal=terminal)
            row = (r["problem"], method, terminal, N, f"{r['time_s']:.4f}", r["iterations"],
                   f"{r['final_state_error']:.2e}", f"{r['nlp_final_error']:.2e}",
                   f"{r['energy']:.4f}", r["status"])
            print("| " + " | ".join(map(str, row)) + " |", flush=True)


if __name__ == "__main__":
    main()
